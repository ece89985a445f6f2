# SPDX-License-Identifier: Apache-2.0
"""A Python client of the Cutaway API (protocol/PROTOCOL.md), for scripts.

Runs on Debian's /usr/bin/python3 with python3-websockets (no PyPI packages). The API is
synchronous; a private asyncio loop on a thread of its own talks to the server.

    from cutaway_client import Client
    with Client("ws://127.0.0.1:8080", token=None) as c:
        c.open_volume("ch2better.nii.gz")
        c.size(512, 512)
        c.transfer_function(preset="MR-Default")
        c.orbit(azimuth=30)
        c.still().save("view.jpg")

Errors the server sends come back as CutawayError (code, field, message).

Behind a gateway with several servers, a session key in the URL (?session=, random unless given)
brings reconnects back to the same server; with reconnect=True the client moves its session when
its server drains (the `draining` event) or goes away: it reconnects with the same key and
restores the size, the qualities and the last scene (fetched after every change).
"""

import asyncio
import json
import queue
import random
import secrets
import struct
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Any, Dict, Iterator, List, Optional

import websockets

__all__ = ["Client", "CutawayError", "Frame", "FrameHeader", "PROTOCOL_VERSION"]

PROTOCOL_VERSION = 1
SESSION_PARAM = "session"  # the query parameter of the session key (gateways hash on it)
HEADER_BYTES = 64
_HEADER = struct.Struct("<4sHHQqQIIIIHHBBB9x")


class CutawayError(Exception):
    """An error reply of the server: `code` (invalid, volume, unavailable, rate_limited, ...),
    `field` (the offending field's path) and `message` (what is wrong, with the allowed range)."""

    def __init__(self, reply: Dict[str, Any]):
        self.reply = reply
        self.code = reply.get("code", "")
        self.field = reply.get("field", "")
        self.message = reply.get("message", "")
        super().__init__(f"{self.field}: {self.message} ({self.code})")


@dataclass
class FrameHeader:
    version: int
    still: bool
    applied: bool
    frame: int
    last_command: int
    received_us: int
    render_start_us: int
    render_end_us: int
    encode_end_us: int
    send_us: int
    width: int
    height: int
    jpeg_quality: int
    resolution_percent: int
    exported: bool = False  # an export (`render_still` with a size or format): not the view's frame
    png: bool = False       # its payload is a PNG
    preview: bool = False   # a preview of a slow still (the still follows)
    refined: bool = False   # a progressive still's refinement: the mean of `passes` passes
    passes: int = 0         # the still's passes averaged in this frame (1: the still; 0: not a still)

    @staticmethod
    def parse(data: bytes) -> "FrameHeader":
        if len(data) < HEADER_BYTES:
            raise ValueError(f"frame of {len(data)} bytes is shorter than its header")
        (magic, version, flags, frame, last, recv, rs, re, ee, se, w, h, q, res, passes) = _HEADER.unpack_from(data)
        if magic != b"CAWF":
            raise ValueError("not a Cutaway frame (bad magic)")
        if version != PROTOCOL_VERSION:
            raise ValueError(f"frame version {version}, expected {PROTOCOL_VERSION}")
        return FrameHeader(version, bool(flags & 1), bool(flags & 2), frame, last, recv, rs, re, ee, se, w, h, q, res,
                           bool(flags & 4), bool(flags & 8), bool(flags & 16), bool(flags & 32), passes)


@dataclass
class Frame:
    header: FrameHeader
    jpeg: bytes

    def save(self, path: str) -> None:
        """Writes the image as it came (a JPEG; a PNG for a PNG export)."""
        with open(path, "wb") as f:
            f.write(self.jpeg)

    def array(self):
        """The image as a numpy array (height x width x 3, uint8); needs numpy and a JPEG decoder
        (python3-pil)."""
        import io

        import numpy as np
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(self.jpeg)).convert("RGB"))


class Client:
    """One session. `url`: ws://host:port (the /ws path is added when missing).

    session_key: kept across reconnects (default: a random one). reconnect: move the session when
    the server drains or the connection drops (see the module's doc); `reconnects` counts the moves
    and `instance` names the server now serving the session."""

    # Requests that change nothing a restore must bring back.
    _READ_ONLY = ("hello", "list_volumes", "get_scene", "ack_frame", "pick", "close", "render_still", "search_pacs")

    def __init__(self, url: str, token: Optional[str] = None, timeout: float = 60.0, client: str = "cutaway_client",
                 session_key: Optional[str] = None, reconnect: bool = False):
        if not url.startswith(("ws://", "wss://")):
            url = "ws://" + url
        if not url.rstrip("/").endswith("/ws") and "/ws?" not in url:
            url = url.rstrip("/") + "/ws"
        if token:
            url += ("&" if "?" in url else "?") + "token=" + token
        self.session_key = session_key or secrets.token_urlsafe(16)
        url += ("&" if "?" in url else "?") + SESSION_PARAM + "=" + self.session_key
        self.url = url
        self.timeout = timeout
        self.client_name = client
        self.reconnect = reconnect
        self.reconnects = 0
        self.instance = ""
        self.events: List[Dict[str, Any]] = []
        self._frames: "queue.Queue[tuple]" = queue.Queue()  # (connection number, Frame)
        self._connection = 0
        self._pending: Dict[int, "asyncio.Future[Any]"] = {}
        self._next_id = 1
        self._last_change = -1
        self._closed = False
        self._ws = None
        self._drain_at: Optional[float] = None  # when a draining event said to move
        self._scene: Optional[Dict[str, Any]] = None  # restored on a reconnect
        self._restore: Dict[str, Dict[str, Any]] = {}  # size and quality requests, replayed first
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        try:
            self._open(retry=reconnect)
        except Exception:
            self._stop_loop()
            raise

    # -- plumbing ------------------------------------------------------------------------------

    @staticmethod
    async def _connect(url: str):
        return await websockets.connect(url, max_size=None, compression=None)

    def _run(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(self.timeout)

    def _open(self, retry: bool) -> None:
        """Connects and says hello; with retry, a refused or full server is tried again (with a
        growing pause) until the timeout."""
        deadline = time.monotonic() + self.timeout
        pause = 0.1
        while True:
            try:
                self._ws = self._run(self._connect(self.url))
                self._connection += 1
                asyncio.run_coroutine_threadsafe(self._read(self._ws, self._connection), self._loop)
                self.server = self._request("hello", version=PROTOCOL_VERSION, client=self.client_name)
                self.instance = self.server.get("instance", "")
                return
            except (OSError, ConnectionError, asyncio.TimeoutError, websockets.WebSocketException, CutawayError) as e:
                if isinstance(e, CutawayError) and e.code != "unavailable":
                    raise
                if not retry or time.monotonic() + pause > deadline:
                    raise
                self._drop()
                time.sleep(pause * (0.5 + random.random()))
                pause = min(2.0, pause * 2)

    def _drop(self) -> None:
        ws, self._ws = self._ws, None
        if ws is not None:
            try:
                self._run(ws.close())
            except Exception:
                pass

    def _move(self) -> None:
        """Moves the session: the scene (fetched now where the server still answers), a new
        connection with the same key, then the size, the qualities and the scene put back."""
        if self._ws is not None and self._drain_at is not None:
            try:
                self._scene = self._request("get_scene")["scene"]
            except (CutawayError, ConnectionError, TimeoutError, asyncio.TimeoutError):
                pass  # the last scene fetched will do
        self._drop()
        self._drain_at = None
        while not self._frames.empty():  # frames of the old session: their numbers mean nothing now
            self._frames.get_nowait()
        self._open(retry=True)
        for type, fields in self._restore.items():
            self._request(type, **fields)
        if self._scene is not None:
            self._request("set_scene", scene=self._scene)
        self.reconnects += 1

    def _due_to_move(self) -> bool:
        if not self.reconnect or self._closed:
            return False
        if self._ws is None or getattr(self._ws, "closed", False) or self._ws.close_code is not None:
            return True
        return self._drain_at is not None and time.monotonic() >= self._drain_at

    async def _read(self, ws, connection: int) -> None:
        try:
            async for msg in ws:
                if isinstance(msg, bytes):
                    self._frames.put((connection, Frame(FrameHeader.parse(msg), msg[HEADER_BYTES:])))
                    continue
                r = json.loads(msg)
                if r.get("type") == "event":
                    self.events.append(r)
                    if r.get("event") == "draining" and self._drain_at is None:
                        # Move soon, not at once: the gateway needs a moment to see the server is
                        # not ready; spread over the first quarter of the time given (at most 2 s).
                        seconds = float(r.get("body", {}).get("seconds", 0))
                        self._drain_at = time.monotonic() + random.uniform(0.2, max(0.2, min(2.0, seconds / 4)))
                    continue
                fut = self._pending.pop(r.get("id"), None) if isinstance(r.get("id"), int) else None
                if fut is None:
                    if r.get("type") == "error":
                        self.events.append(r)  # an error of no request of ours (the start scene's)
                    continue
                if r.get("deprecated"):  # old names the request used, on an ack or an error (PROTOCOL.md)
                    warnings.warn("cutaway: " + "; ".join(map(str, r["deprecated"])), FutureWarning)
                if r.get("type") == "ack":
                    fut.set_result(r.get("result", {}))
                else:
                    fut.set_exception(CutawayError(r))
        except websockets.ConnectionClosed:
            pass
        finally:
            if ws is self._ws or self._ws is None:
                for fut in self._pending.values():
                    if not fut.done():
                        fut.set_exception(ConnectionError("the connection closed"))
                self._pending.clear()

    async def _send(self, ws, rid: int, text: str) -> "asyncio.Future[Any]":
        fut = self._loop.create_future()
        # A request whose caller gave up waiting (a timeout, a move) may still fail later: its
        # exception is taken here, so asyncio does not report it as never retrieved.
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())
        self._pending[rid] = fut
        await ws.send(text)
        return fut

    def _request(self, type: str, **fields: Any) -> Any:
        rid = self._next_id
        self._next_id += 1
        msg = json.dumps({"id": rid, "type": type, **fields})
        ws = self._ws
        if ws is None:
            raise ConnectionError("not connected")
        try:
            fut = self._run(self._send(ws, rid, msg))
        except websockets.ConnectionClosed as e:
            raise ConnectionError("the connection closed") from e
        result = asyncio.run_coroutine_threadsafe(asyncio.wait_for(fut, self.timeout), self._loop).result(self.timeout + 1)
        if type not in self._READ_ONLY:
            self._last_change = rid
        return result

    def request(self, type: str, **fields: Any) -> Any:
        """Sends one request and returns the ack's result; raises CutawayError for an error.
        With reconnect=True a session due to move moves first, and a request cut off by a lost
        connection is sent again once the session is restored (it was never acknowledged)."""
        for attempt in range(3):
            if self._due_to_move():
                self._move()
            try:
                result = self._request(type, **fields)
            except ConnectionError:
                if not self.reconnect or self._closed or attempt == 2:
                    raise
                continue
            if self.reconnect and type not in self._READ_ONLY:
                if type in ("size", "quality"):
                    self._restore[type] = fields
                else:
                    self._scene = self._request("get_scene")["scene"]
            return result
        raise ConnectionError("unreachable")

    # -- requests (PROTOCOL.md) -----------------------------------------------------------------

    def list_volumes(self) -> List[Dict[str, Any]]:
        return self.request("list_volumes")["volumes"]

    def open_volume(self, name: str, labels: Optional[str] = None) -> Dict[str, Any]:
        return self.request("open_volume", name=name, **({"labels": labels} if labels else {}))

    def search_studies(self, patient_id: str = "", date: str = "", modality: str = "") -> List[Dict[str, Any]]:
        """Studies in the server's PACS: [{"uid", "date", "description", "modalities", "series"}].
        date is YYYYMMDD or YYYYMMDD-YYYYMMDD; empty filters match anything."""
        q = {k: v for k, v in (("patient_id", patient_id), ("date", date), ("modality", modality)) if v}
        return self.request("search_pacs", level="studies", **q)["studies"]

    def search_series(self, study: str) -> List[Dict[str, Any]]:
        """A study's series: [{"uid", "modality", "description", "instances", "name"}]; open_volume(name)
        fetches one (cached by the server) and shows it."""
        return self.request("search_pacs", level="series", study=study)["series"]

    def camera(self, **camera: Any) -> None:
        """Absolute camera: camera(orbit={"azimuth": 30, "elevation": 10}) or position=, focal_point=, ..."""
        self.request("camera", camera=camera)

    def orbit(self, azimuth: float = 0, elevation: float = 0) -> None:
        self.request("orbit", azimuth=azimuth, elevation=elevation)

    def pan(self, dx: float = 0, dy: float = 0) -> None:
        self.request("pan", dx=dx, dy=dy)

    def zoom(self, factor: float) -> None:
        self.request("zoom", factor=factor)

    def transfer_function(self, definition: Optional[Dict[str, Any]] = None, **fields: Any) -> None:
        """transfer_function(preset="CT-Bone") or a full definition (TRANSFER_FUNCTION.md)."""
        self.request("transfer_function", transfer_function={**(definition or {}), **fields})

    def window(self, width: float, level: float) -> None:
        self.request("window", width=width, level=level)

    def cut(self, cut: Optional[Dict[str, Any]]) -> int:
        """cut({"slabs": {"axis": "z", "count": 4}}), cut({"labels": True}), cut(None); returns the part count."""
        r = self.request("cut", cut=cut)
        return int(r.get("parts", 0))

    def layout(self, animation_s: Optional[float] = None, animation: Optional[float] = None, **layout: Any) -> None:
        """layout(progress=1, distance=0.5, select={"part": 2}, animation_s=0.4). `animation` is the
        old name of animation_s (deprecated)."""
        if animation is not None:
            warnings.warn("layout(animation=...) is deprecated: use animation_s", DeprecationWarning, stacklevel=2)
            animation_s = animation if animation_s is None else animation_s
        self.request("layout", layout=layout, **({"animation_s": animation_s} if animation_s is not None else {}))

    def parts(self, parts: Optional[List[Dict[str, Any]]] = None, context_opacity: Optional[float] = None,
              colors: Optional[str] = None) -> None:
        """The look of parts: parts=[{"label": 37, "visible": False}, {"part": 2, "color": [1, 0, 0]}];
        colors="table" gives every part its label table's colour (a palette colour where it has none),
        colors="none" takes the colours away."""
        fields: Dict[str, Any] = {}
        if parts is not None:
            fields["parts"] = parts
        if context_opacity is not None:
            fields["context"] = {"opacity": context_opacity}
        if colors is not None:
            fields["colors"] = colors
        self.request("parts", **fields)

    def quality(self, interactive: Optional[str] = None, still: Optional[str] = None, idle_s: Optional[float] = None,
                idle: Optional[float] = None) -> None:
        """Presets by name (interactive, standard, high) or quality objects; idle_s: seconds without
        input before the still. `idle` is the old name of idle_s (deprecated)."""
        if idle is not None:
            warnings.warn("quality(idle=...) is deprecated: use idle_s", DeprecationWarning, stacklevel=2)
            idle_s = idle if idle_s is None else idle_s
        fields: Dict[str, Any] = {}
        for k, v in (("interactive", interactive), ("still", still)):
            if v is not None:
                fields[k] = {"preset": v} if isinstance(v, str) else v
        if idle_s is not None:
            fields["idle_s"] = idle_s
        self.request("quality", **fields)

    def size(self, width: int, height: int, device_pixel_ratio: float = 1.0) -> None:
        self.request("size", width=width, height=height, device_pixel_ratio=device_pixel_ratio)

    def pick(self, x: float, y: float) -> Dict[str, Any]:
        return self.request("pick", x=x, y=y)

    def get_scene(self) -> Dict[str, Any]:
        return self.request("get_scene")["scene"]

    def set_scene(self, scene: Dict[str, Any]) -> Dict[str, Any]:
        return self.request("set_scene", scene=scene)

    # -- frames --------------------------------------------------------------------------------

    def frames(self, timeout: Optional[float] = None) -> Iterator[Frame]:
        """Streamed frames in arrival order, each acknowledged as it is handed out (flow control)."""
        while True:
            try:
                connection, f = self._frames.get(timeout=timeout if timeout is not None else self.timeout)
            except queue.Empty:
                return
            self._ack(connection, f.header.frame)
            yield f

    def _ack(self, connection: int, frame: int) -> None:
        """Acknowledges a frame on the connection it came by, never on another: a frame of a
        connection since replaced needs no ack, and its number means nothing to the next server
        (request() would move first and send it there). A move that is due happens here instead
        of the ack (a draining server sends no more frames unacknowledged)."""
        if connection != self._connection:
            return
        if self._due_to_move():
            self._move()
            return
        try:
            self._request("ack_frame", frame=frame)
        except ConnectionError:
            pass  # its connection went: so did the need

    def still(self) -> Frame:
        """Asks for a full-quality frame and returns the first still frame that shows every request
        sent so far (interactive frames on the way are acknowledged and dropped). Its refinements
        (a progressive still's passes, `header.refined`) follow as frames; `export()` returns the
        converged image in one frame."""
        self.request("render_still")
        want = self._last_change
        for f in self.frames():
            if f.header.still and not f.header.exported and f.header.last_command >= want:
                return f
        raise TimeoutError(f"no still frame within {self.timeout} s")

    def export(self, width: Optional[int] = None, height: Optional[int] = None, format: str = "png") -> Frame:
        """The scene as it is, rendered at the still quality at width x height (the view's size
        without them) as a PNG (or "jpeg"): an export, not the view's frame. `frame.jpeg` holds
        the file's bytes; `frame.save("view.png")` writes them."""
        fields: Dict[str, Any] = {"format": format}
        if width is not None or height is not None:
            fields.update(width=width, height=height)
        self.request("render_still", **fields)
        for f in self.frames():
            if f.header.exported:
                return f
        raise TimeoutError(f"no export within {self.timeout} s")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self._ws is not None:
                self._request("close")
        except Exception:
            pass
        self._drop()
        self._stop_loop()

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
