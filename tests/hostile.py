#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Hostile clients against the real server (CPU backend), one case of issue 19 each: what one
client could do to the process or to the others. Each case was seen to end, starve or leak from
the server at b064a11; each must now get a clear refusal (or a close) while the server stays up
and a victim session opened first keeps being served.
Usage: hostile.py SERVER. Exit 77 (skip) without python3-websockets unless CUTAWAY_REQUIRE_DATA
is set."""
import asyncio
import json
import os
import shutil
import signal
import socket
import struct
import sys
import tempfile
import time

from cutaway_fixture import Checks, http_get, http_status, import_or_skip, start_server, stop_server, ws_handshake_status

websockets = import_or_skip("websockets", "python3-websockets", "hostile-client test")

SERVER = sys.argv[1]
check = Checks()


def metric(port, name, token=None):
    _, m = http_get(port, "/metrics" + (f"?token={token}" if token else ""))
    for line in m.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    return None


def vm_kib(pid, key):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return 0


def ws_send(s, data):
    """One masked text frame."""
    data = data.encode() if isinstance(data, str) else data
    n = len(data)
    hdr = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0xFE]) + struct.pack(">H", n) if n < 65536
                           else bytes([0xFF]) + struct.pack(">Q", n))
    mask = b"\x01\x02\x03\x04"
    body = bytes(b ^ mask[i % 4] for i, b in enumerate(data)) if n < 65536 else \
        (int.from_bytes(data, "big") ^ int.from_bytes((mask * (n // 4 + 1))[:n], "big")).to_bytes(n, "big")
    s.sendall(hdr + mask + body)


async def request(ws, msg, timeout=30):
    """Sends msg and returns its reply (events and frames skipped; frames acknowledged)."""
    await ws.send(msg if isinstance(msg, str) else json.dumps(msg))
    want = None if isinstance(msg, str) else msg.get("id")
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m = await asyncio.wait_for(ws.recv(), timeout)
        if isinstance(m, bytes):
            frame = struct.unpack_from("<Q", m, 8)[0]
            await ws.send(json.dumps({"id": 0, "type": "ack_frame", "frame": frame}))
            continue
        j = json.loads(m)  # every text must be valid UTF-8 JSON: websockets refuses it otherwise
        if j.get("type") == "event" or (j.get("type") == "ack" and j.get("id") == 0):
            continue
        if want is None or j.get("id") == want or j.get("id") is None:
            return j
    raise TimeoutError("no reply")


class Victim:
    """A session that orbits and takes frames: the time between its frames."""
    def __init__(self):
        self.gaps, self.stop, self.frames = [], False, 0


VICTIM = Victim()


def make_data(d, outside):
    mha = lambda data: (b"ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\n"
                        b"ElementDataFile = LOCAL\n" + data)
    open(os.path.join(d.encode(), b"caf\xe9.mha"), "wb").write(mha(bytes(range(64))))  # a Latin-1 name
    open(os.path.join(d, "bad_encoding.nrrd"), "wb").write(
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: \xff\xfe\n\n" + bytes(8))
    open(os.path.join(d, "huge_spacing.mha"), "wb").write(mha(bytes(64)).replace(b"NDims = 3\n", b"NDims = 3\nElementSpacing = 1e38 1e38 1e38\n"))
    open(os.path.join(d, "tiny_spacing.mha"), "wb").write(mha(bytes(64)).replace(b"NDims = 3\n", b"NDims = 3\nElementSpacing = 1e-38 1e-38 1e-38\n"))
    open(os.path.join(outside, "secret.mha"), "wb").write(mha(bytes(64)))
    # A DICOM folder (pydicom's test series): listing it starts the DICOM reader.
    pydicom = "/usr/lib/python3/dist-packages/pydicom/data/test_files/dicomdirtests/77654033"
    if os.path.isdir(pydicom):
        shutil.copytree(pydicom, os.path.join(d, "dicom"))
    os.symlink(os.path.join(outside, "secret.mha"), os.path.join(d, "link.mha"))


class Server:
    """The server under test, started again where a case ended it (so that every case is judged,
    also against a build that dies of the first)."""
    def __init__(self, d):
        self.d, self.p, self.port, self.starts, self.open, self.extra = d, None, None, 0, [], []
        self.log = d + ".log"

    @staticmethod
    def env():
        """Under AddressSanitizer a small quarantine, so that resident memory measures what the
        server holds, not what ASan keeps of what it freed (256 MiB by default)."""
        env = dict(os.environ)
        if "ASAN_OPTIONS" in env:
            env["ASAN_OPTIONS"] += ":quarantine_size_mb=4:thread_local_quarantine_size_kb=64"
        return env

    def up(self):
        if self.p is not None and self.p.poll() is None:
            if http_status(self.port, "/healthz") == 200:
                return True
            self.p.kill()  # alive but not answering (dying of an abort, say)
            self.p.wait(30)
        self.starts += 1
        self.p, self.port = start_server(SERVER, ["--backend", "cpu", "--data", self.d, "--max-sessions", "6",
                                                  "--idle-timeout-s", "30", "--token", "t0k", "--gpu-memory-budget-mib", "256",
                                                  "--drain-timeout-s", "1", *self.extra], self.log + str(self.starts),
                                         env=self.env())
        return self.port is not None

    def url(self):
        return f"ws://127.0.0.1:{self.port}/ws?token=t0k"

    async def ws(self):
        """A session, closed when its case ends."""
        c = await websockets.connect(self.url(), max_size=None)
        self.open.append(c)
        return c

    async def close_all(self):
        for c in self.open:
            try:
                await asyncio.wait_for(c.close(), 5)
            except Exception:
                pass
        self.open = []


async def case_utf8_cut(srv):
    ws = await srv.ws()
    r = await request(ws, '{"id":1,"type":"' + "a" * 63 + '\u00e9"}')
    check(r.get("type") == "error" and r.get("field") == "type", "an unknown type cut inside a character: an error reply")


async def case_nesting(srv):
    ws = await srv.ws()
    for key in ("camera", "transfer_function"):
        r = await request(ws, '{"id":2,"type":"%s","%s":{"x":' % (key, key) + "[" * 150000 + "]" * 150000 + "}}")
        check(r.get("type") == "error" and "nested deeper" in r.get("message", ""), f"150,000 levels under {key}: refused")


async def case_names(srv):
    ws = await srv.ws()
    r = await request(ws, {"id": 3, "type": "list_volumes"})
    names = [v["name"] for v in r.get("result", {}).get("volumes", [])]
    check("caf\u00e9.mha" in names, f"a Latin-1 file name is listed as UTF-8 ({names})")
    check(not any("secret" in n or "link" in n for n in names), "a link out of the data directory is not listed")
    r = await request(ws, {"id": 4, "type": "open_volume", "name": "caf\u00e9.mha"})
    check(r.get("type") == "ack", "and opens by its listed name")


async def case_file_texts(srv):
    ws = await srv.ws()
    r = await request(ws, {"id": 5, "type": "open_volume", "name": "bad_encoding.nrrd"})
    check(r.get("type") == "error" and r.get("code") == "volume", "a NRRD whose encoding holds 0xFF: a volume error")


async def case_spacing(srv):
    ws = await srv.ws()
    for f in ("huge_spacing.mha", "tiny_spacing.mha"):
        r = await request(ws, {"id": 6, "type": "open_volume", "name": f})
        check(r.get("type") == "error" and "spacing" in r.get("message", ""), f"{f}: refused ({r.get('message')})")


async def case_paths(srv):
    ws = await srv.ws()
    for name in (".", "sub/.."):
        r = await request(ws, {"id": 7, "type": "open_volume", "name": name})
        text = json.dumps(r)
        check(r.get("type") == "error" and srv.d not in text and os.path.realpath(srv.d) not in text,
              f"open_volume {name!r}: refused without the data directory's path ({r.get('message')})")


async def case_cost(srv):
    ws = await srv.ws()
    hello = await request(ws, {"id": 1, "type": "hello", "version": 1})
    limits = hello.get("result", {}).get("limits", {})
    check(all(k in limits for k in ("max_frame_samples", "max_message_bytes", "max_nesting", "max_queued_bytes",
                                    "max_requests_per_s")), f"hello tells the limits ({sorted(limits)})")
    await request(ws, {"id": 8, "type": "open_volume", "name": "phantom:128"})
    r = await request(ws, {"id": 9, "type": "quality", "still": {"preset": "reference", "step_voxels": 0.01}})
    r2 = await request(ws, {"id": 10, "type": "size", "width": 2048, "height": 2048})
    check(r.get("type") == "error" or r2.get("type") == "error", "reference at step 0.01 and 2048 x 2048: refused")
    check("limit" in (r.get("message", "") + r2.get("message", "")), "naming the limit")


async def case_cut(srv):
    ws = await srv.ws()
    await request(ws, {"id": 8, "type": "open_volume", "name": "phantom:64"})
    planes = [{"point": [1e6, 0, 0], "normal": [1, 0, 0]}] * 12
    t0 = time.monotonic()
    r = await request(ws, {"id": 11, "type": "cut", "cut": {"slabs": {"axis": "z", "count": 256}, "planes": planes}})
    took = time.monotonic() - t0
    check(r.get("type") == "error" and took < 1.5, f"256 slabs x 12 planes: refused at once ({took:.2f} s)")


async def case_listing_flood(srv):
    """600 listings of a data directory holding a DICOM folder at 250 a second (within the rate
    limit): b064a11 ran each on a network thread (a reader process each), starving the victim;
    now they are off the network threads and one walk serves those within 2 s."""
    if not os.path.isdir(os.path.join(srv.d, "dicom")):
        check(False, "pydicom's test series is missing (python3-pydicom)")
        return
    ws = await srv.ws()
    frames0, t0 = None, time.monotonic()
    frames0 = VICTIM.frames
    answered, errors = 0, 0

    async def read():
        nonlocal answered, errors
        while answered < 600:
            m = await asyncio.wait_for(ws.recv(), 60)
            if isinstance(m, str) and json.loads(m).get("type") in ("ack", "error"):
                answered += 1
                errors += json.loads(m).get("type") == "error"
    reader = asyncio.ensure_future(read())
    for i in range(600):
        await ws.send(json.dumps({"id": 100 + i, "type": "list_volumes"}))
        await asyncio.sleep(0.004)
    await reader
    took = time.monotonic() - t0
    check(took < 20 and errors < 60, f"600 listings answered in {took:.1f} s ({errors} errors)")
    check(VICTIM.frames - frames0 >= max(2, took * 2), f"the victim got frames meanwhile ({VICTIM.frames - frames0} in {took:.1f} s)")


async def case_slow_reader(srv):
    """Two clients that send requests whose errors are large and never read: closed after a
    bounded backlog, their slots freed (the server holds six)."""
    rss0 = vm_kib(srv.p.pid, "VmRSS")
    slow = []
    for _ in range(2):
        s = socket.create_connection(("127.0.0.1", srv.port), timeout=10)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.sendall((f"GET /ws?token=t0k HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                   "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += s.recv(1)
        slow.append(s)
    big = json.dumps({"id": 1, "type": "hello", "version": 1, "x" * 900000: 1})
    for s in slow:
        s.settimeout(5)
        try:
            for _ in range(80):
                ws_send(s, big)
        except OSError:
            pass
    time.sleep(1)
    rss1 = vm_kib(srv.p.pid, "VmRSS")
    check((metric(srv.port, "cutaway_slow_consumers_total", "t0k") or 0) >= 2, "clients that do not read are closed")
    check(rss1 - rss0 < 64 * 1024, f"the server's memory stays bounded ({rss0 // 1024} -> {rss1 // 1024} MiB)")
    ws = await srv.ws()
    r = await request(ws, {"id": 1, "type": "hello", "version": 1})
    check(r.get("type") == "ack", "their slots are free again")
    for s in slow:
        s.close()


async def case_memory(srv):
    """Four concurrent phantom reads (32 MiB each, 160 MiB at their peak) under a 256 MiB budget:
    the peak is counted, not only the result (b064a11 let all four run at once)."""
    hwm0 = vm_kib(srv.p.pid, "VmHWM")
    conns = [await srv.ws() for _ in range(4)]
    rs = await asyncio.gather(*[request(c, {"id": 1, "type": "open_volume", "name": f"phantom:{256 + i}"}, timeout=120)
                                for i, c in enumerate(conns)])
    hwm1 = vm_kib(srv.p.pid, "VmHWM")
    check(any(r.get("type") == "error" for r in rs), "concurrent reads past the budget are refused")
    check(hwm1 - hwm0 < 400 * 1024, f"the peak stays within the budget and a margin ({hwm0 // 1024} -> {hwm1 // 1024} MiB)")
    for c in conns:
        await c.close()


async def case_defaults(srv):
    port = srv.port
    check(ws_handshake_status(port, "/ws?token=t0k", {"Origin": "http://evil.example"}) == 403, "a foreign Origin is refused")
    check(ws_handshake_status(port, "/ws?token=t0k", {"Origin": "http://evil.example:%d" % port, "Host": "evil.example:%d" % port}) in (403, None),
          "a rebound name (Host and Origin of another site) is refused on loopback")
    check(ws_handshake_status(port, "/ws?token=t0k", {"Origin": f"http://127.0.0.1:{port}"}) == 101, "the server's own page is let in")
    check(ws_handshake_status(port, "/ws?token=t0k") == 101, "a script (no Origin) is let in")
    check(http_status(port, "/metrics") == 401, "/metrics without the token: 401")


async def case_idle_connections(srv):
    idle = [socket.create_connection(("127.0.0.1", srv.port)) for _ in range(70)]
    check(http_status(srv.port, "/healthz") == 200, "70 idle connections: /healthz still answers")
    for s in idle:
        s.close()


async def case_sigterm(d):
    """SIGTERM while a frame of minutes renders (a server whose frame bound an operator raised):
    the frame is given up and the process is gone within the drain time."""
    srv = Server(d)
    srv.extra = ["--max-frame-samples", "1e12"]
    if not check(srv.up(), "a server with --max-frame-samples 1e12 starts"):
        return
    ws = await srv.ws()
    await request(ws, {"id": 1, "type": "open_volume", "name": "phantom:128"})
    await request(ws, {"id": 2, "type": "quality", "interactive": {"preset": "reference"}, "still": {"preset": "reference"}})
    await request(ws, {"id": 3, "type": "size", "width": 1024, "height": 1024})
    await asyncio.sleep(1)
    t0 = time.monotonic()
    srv.p.send_signal(signal.SIGTERM)
    try:
        srv.p.wait(10)
    except Exception:
        pass
    took = time.monotonic() - t0
    check(srv.p.poll() is not None and took < 5 and srv.p.returncode == 0,
          f"SIGTERM: exited in {took:.1f} s with status {srv.p.returncode} (--drain-timeout-s 1)")
    stop_server(srv.p)
    text = open(srv.log + str(srv.starts), errors="replace").read()
    check("opened from 127.0.0.1" in text and "stopping: 1 session(s) open" in text, "the session and the stop are logged")
    check("t0k" not in text, "the token is never logged")


async def main():
    d, outside = tempfile.mkdtemp(prefix="cutaway-hostile-"), tempfile.mkdtemp(prefix="cutaway-outside-")
    make_data(d, outside)
    srv = Server(d)
    if not check(srv.up(), "the server starts"):
        return
    victim = VICTIM

    async def vrun():
        """Orbits and takes frames for as long as the cases run (on the first server)."""
        ws = await srv.ws()
        await request(ws, {"id": 1, "type": "size", "width": 64, "height": 64})
        await request(ws, {"id": 2, "type": "open_volume", "name": "phantom:64"})
        last, n = time.monotonic(), 3
        while not victim.stop:
            await ws.send(json.dumps({"id": n, "type": "orbit", "azimuth": 3}))
            n += 1
            try:
                while True:
                    m = await asyncio.wait_for(ws.recv(), 30)
                    if isinstance(m, bytes):
                        now = time.monotonic()
                        victim.gaps.append(now - last)
                        last = now
                        victim.frames += 1
                        await ws.send(json.dumps({"id": 0, "type": "ack_frame", "frame": struct.unpack_from("<Q", m, 8)[0]}))
                        break
            except asyncio.TimeoutError:
                victim.gaps.append(30)
            await asyncio.sleep(0.02)
        await ws.close()

    vtask = asyncio.ensure_future(vrun())
    await asyncio.sleep(1)
    srv.open = []  # the victim's session stays open across the cases
    for case in (case_utf8_cut, case_nesting, case_names, case_file_texts, case_spacing, case_paths, case_cost, case_cut,
                 case_listing_flood, case_slow_reader, case_memory, case_defaults, case_idle_connections):
        if not srv.up():
            check(False, f"{case.__name__}: the server does not start again")
            continue
        try:
            await asyncio.wait_for(case(srv), 120)
        except Exception as e:  # the connection dropped: the server ended, or closed this client
            check(False, f"{case.__name__}: {type(e).__name__} {e}")
        await srv.close_all()
        time.sleep(0.2)  # an abort takes a moment
        check(srv.p.poll() is None and http_status(srv.port, "/healthz") == 200, f"{case.__name__}: the server is still up")
    victim.stop = True
    try:
        await asyncio.wait_for(vtask, 60)
        worst = max(victim.gaps) if victim.gaps else 99
        check(srv.starts == 1 and victim.frames > 20 and worst < 30,
              f"the victim was served throughout ({victim.frames} frames, worst gap {worst:.1f} s, {srv.starts} server start(s))")
    except Exception as e:
        check(False, f"the victim's session ended: {type(e).__name__} {e}")
    text = open(srv.log + str(srv.starts), errors="replace").read()
    check("opened from 127.0.0.1" in text and "refused" in text and "closed" in text, "sessions, refusals and closes are logged")
    check("t0k" not in text, "the token is never logged")
    stop_server(srv.p)
    await case_sigterm(d)
    shutil.rmtree(d, ignore_errors=True)
    shutil.rmtree(outside, ignore_errors=True)


asyncio.run(main())
check.finish("hostile")
