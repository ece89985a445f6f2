#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Faults against the real server (CPU backend), each while a victim session is being served
(it must keep getting acks for its camera moves and frames): 1000 connections at once; clients
that vanish mid-load and mid-frame (the TCP connection reset, no close handshake); a client that
sends and never reads; a file that shrinks, and one that is removed, while it loads; SIGTERM while
a volume loads. Afterwards the server's sessions, connections
and descriptors are back where they were. Usage: faults.py SERVER. Exit 77 (skip) without
python3-websockets unless CUTAWAY_REQUIRE_DATA is set."""
import asyncio
import json
import os
import re
import resource
import shutil
import signal
import socket
import struct
import sys
import tempfile
import time

from cutaway_fixture import Checks, http_get, import_or_skip, start_server, stop_server

websockets = import_or_skip("websockets", "python3-websockets", "fault test")

SERVER = sys.argv[1]
DATA = "/usr/share/mricron/templates"
check = Checks()
# Room for a thousand connections in this process and the server it starts.
soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, 8192), hard))


def metric(port, name):
    _, m = http_get(port, "/metrics")
    g = re.search(rf"^{name} (\S+)$", m, re.M)
    return float(g.group(1)) if g else None


def fds(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


def reset(sock):
    """Closes a socket with a TCP reset (SO_LINGER 0): the peer sees no close handshake."""
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    sock.close()


def raw_ws(port, target="/ws"):
    """A WebSocket opened by hand (so that it can be reset or left unread); returns the socket."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall((f"GET {target} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head[:40]
    return s


def ws_send(s, text):
    """One masked text frame (clients must mask)."""
    data = text.encode()
    hdr = bytes([0x81])
    n = len(data)
    hdr += bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
    mask = b"\x01\x02\x03\x04"
    s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


class Victim:
    """A session that keeps moving its camera and taking frames; counts what it got."""

    def __init__(self, port):
        self.port, self.acks, self.frames, self.errors, self.stop = port, 0, 0, [], False

    async def run(self):
        try:
            async with websockets.connect(f"ws://127.0.0.1:{self.port}/ws", max_size=None) as ws:
                for r in ({"id": 1, "type": "hello", "version": 1}, {"id": 2, "type": "size", "width": 48, "height": 48},
                          {"id": 3, "type": "open_volume", "name": "phantom:32"}):
                    await ws.send(json.dumps(r))
                rid = 10
                while not self.stop:
                    rid += 1
                    await ws.send(json.dumps({"id": rid, "type": "orbit", "azimuth": 2, "elevation": 0}))
                    deadline = time.monotonic() + 10
                    while time.monotonic() < deadline:
                        m = await asyncio.wait_for(ws.recv(), 10)
                        if isinstance(m, bytes):
                            self.frames += 1
                            frame = struct.unpack_from("<Q", m, 8)[0]
                            await ws.send(json.dumps({"id": rid * 1000, "type": "ack_frame", "frame": frame}))
                            continue
                        j = json.loads(m)
                        if j.get("id") == rid:
                            if j.get("type") == "ack":
                                self.acks += 1
                            else:
                                self.errors.append(j)
                            break
                    await asyncio.sleep(0.03)
        except Exception as e:  # noqa: BLE001 - the finding
            self.errors.append(f"{type(e).__name__}: {e}")


async def with_victim(port, fault, what):
    v = Victim(port)
    task = asyncio.create_task(v.run())
    await asyncio.sleep(1.0)
    before = (v.acks, v.frames)
    detail = await fault(port)
    await asyncio.sleep(1.0)
    during = (v.acks - before[0], v.frames - before[1])
    v.stop = True
    await asyncio.wait_for(task, 20)
    check(not v.errors and during[0] >= 5 and during[1] >= 1,
          f"{what}: {detail}; the victim went on ({during[0]} acks, {during[1]} frames meanwhile{', errors ' + str(v.errors[:2]) if v.errors else ''})")


async def thousand(port):
    async def one(i):
        try:
            async with websockets.connect(f"ws://127.0.0.1:{port}/ws", open_timeout=30, close_timeout=5) as ws:
                await ws.send(json.dumps({"id": 1, "type": "hello", "version": 1}))
                j = json.loads(await asyncio.wait_for(ws.recv(), 30))
                return j.get("code") or j.get("type")
        except websockets.ConnectionClosed as e:
            return f"closed {e.code}"
        except Exception as e:  # noqa: BLE001
            return type(e).__name__
    t0 = time.monotonic()
    got = await asyncio.gather(*(one(i) for i in range(1000)))
    counts = {k: got.count(k) for k in set(got)}
    # Refused: the 'unavailable' error, then close 1013 (which a client may see first if its hello
    # was still on the way).
    ok = set(counts) <= {"ack", "unavailable", "closed 1013"} and 1 <= counts.get("ack", 0) <= 16
    check(ok, f"1000 connections at once: at most 16 served, the rest refused with 'unavailable' / 1013 ({counts}, "
              f"{time.monotonic() - t0:.1f} s)")
    return f"{counts.get('ack', 0)} served, {counts.get('unavailable', 0) + counts.get('closed 1013', 0)} refused"


async def vanish_mid_load(port):
    for _ in range(5):
        s = raw_ws(port)
        ws_send(s, json.dumps({"id": 1, "type": "open_volume", "name": "ch2better.nii.gz"}))
        await asyncio.sleep(0.05)
        reset(s)
    return "5 clients reset their connection while ch2better.nii.gz loaded"


async def vanish_mid_frame(port):
    for _ in range(5):
        s = raw_ws(port)
        for r in ({"id": 1, "type": "size", "width": 1024, "height": 1024}, {"id": 2, "type": "open_volume", "name": "phantom:64"},
                  {"id": 3, "type": "orbit", "azimuth": 5, "elevation": 0}):
            ws_send(s, json.dumps(r))
        await asyncio.sleep(0.15)
        reset(s)
    return "5 clients reset their connection while a 1024x1024 frame rendered"


def big_nifti(path, nz):
    """A 1024 x 1024 x nz u8 NIfTI-1 (sparse: made at once, read as fast as memory)."""
    hdr = bytearray(352)
    struct.pack_into("<i", hdr, 0, 348)
    struct.pack_into("<8h", hdr, 40, 3, 1024, 1024, nz, 1, 1, 1, 1)
    struct.pack_into("<hh", hdr, 70, 2, 8)
    struct.pack_into("<8f", hdr, 76, 1, 1, 1, 1, 1, 1, 1, 1)
    struct.pack_into("<fff", hdr, 108, 352, 1, 0)
    hdr[344:348] = b"n+1\0"
    with open(path, "wb") as f:
        f.write(hdr)
        f.truncate(352 + 1024 * 1024 * nz)


async def load_and_change(port, name, change):
    """Opens `name`, applies `change` to its file at the first progress event; returns the reply."""
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        await ws.send(json.dumps({"id": 1, "type": "open_volume", "name": name}))
        changed = False
        while True:
            m = await asyncio.wait_for(ws.recv(), 60)
            if isinstance(m, bytes):
                continue
            j = json.loads(m)
            if j.get("type") == "event" and j.get("event") == "progress" and not changed:
                change(os.path.join(data, name))
                changed = j["body"]["fraction"]
            elif j.get("id") == 1:
                again = None
                if j.get("type") == "ack":
                    await ws.send(json.dumps({"id": 2, "type": "open_volume", "name": name}))
                    while again is None or again.get("id") != 2:
                        m = await asyncio.wait_for(ws.recv(), 60)
                        again = {} if isinstance(m, bytes) else json.loads(m)
                return j, changed, again


async def shrinks_mid_load(port):
    big_nifti(os.path.join(data, "shrinks.nii"), 512)
    j, at, _ = await load_and_change(port, "shrinks.nii", lambda p: os.truncate(p, 64 << 20))
    text = j.get("message", "")
    check(at is not False and j.get("type") == "error" and j.get("code") == "volume" and "shrinks.nii" in text
          and "shrank while it was read" in text,
          f"a file that shrinks while it loads: a 'volume' error naming it (cut at {at}: {j})")
    return f"a 512 MiB file cut to 64 MiB at {at:.0%} of its load"


async def removed_mid_load(port):
    big_nifti(os.path.join(data, "removed.nii"), 256)
    j, at, again = await load_and_change(port, "removed.nii", os.unlink)
    check(at is not False and j.get("type") == "ack" and again and again.get("code") == "volume"
          and "file not found" in again.get("message", ""),
          f"a file removed while it loads: read whole (the open descriptor keeps it), then not found ({j}, {again})")
    return f"a 256 MiB file removed at {at:.0%} of its load"


slow = []


async def never_reads(port):
    s = raw_ws(port)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    for i in range(300):
        ws_send(s, json.dumps({"id": i + 1, "type": "orbit", "azimuth": 1, "elevation": 0}))
        await asyncio.sleep(0.005)
    slow.append(s)
    return "a client sent 300 camera moves and read nothing"


tmp = tempfile.mkdtemp(prefix="cutaway-faults-")
data = os.path.join(tmp, "data")  # a copy, so that files can change under the server
os.makedirs(data)
shutil.copy(os.path.join(DATA, "ch2better.nii.gz"), data)
proc, port = start_server(SERVER, ["--backend", "cpu", "--data", data, "--max-sessions", "16", "--max-connections-per-ip", "0",
                                   "--drain-timeout-s", "3", "--idle-timeout-s", "60"], os.path.join(tmp, "server.log"))
try:
    if check(port is not None, "the server starts"):
        base_fds = fds(proc.pid)
        for fault, what in ((thousand, "1000 connections"), (vanish_mid_load, "vanishing mid-load"),
                            (vanish_mid_frame, "vanishing mid-frame"), (shrinks_mid_load, "a file shrinking while it loads"),
                            (removed_mid_load, "a file removed while it loads"), (never_reads, "a client that never reads")):
            asyncio.run(with_victim(port, fault, what))
        for s in slow:
            reset(s)
        # The server notices the resets and ends the sessions on its own threads: given up to 15 s
        # (a loaded 2-core machine took more than 1.5 s).
        deadline = time.monotonic() + 15
        while True:
            sessions, conns = metric(port, "cutaway_sessions"), metric(port, "cutaway_connections")
            if (sessions == 0 and conns is not None and conns <= 1 and fds(proc.pid) <= base_fds + 2) or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        check(sessions == 0 and conns is not None and conns <= 1, f"afterwards no session or connection is left ({sessions}, {conns})")
        check(fds(proc.pid) <= base_fds + 2, f"descriptors back where they were ({base_fds} -> {fds(proc.pid)})")
        check(http_get(port, "/healthz")[0] == 200, "the server still answers")
        # SIGTERM while a volume loads: the loading session is told to move, the server exits 0
        # within the drain time.
        s = raw_ws(port)
        ws_send(s, json.dumps({"id": 1, "type": "open_volume", "name": "ch2better.nii.gz"}))
        time.sleep(0.05)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        s.settimeout(10)
        got = b""
        try:
            while b"draining" not in got:
                chunk = s.recv(65536)
                if not chunk:
                    break
                got += chunk
        except socket.timeout:
            pass
        code = proc.wait(15)
        took = time.monotonic() - t0
        check(b"draining" in got, "SIGTERM while a volume loads: the loading session is told to move")
        check(code == 0 and took < 3 + 3, f"the server exits 0 within its drain time ({code}, {took:.1f} s of 3)")
        s.close()
    log = open(os.path.join(tmp, "server.log")).read()
    bad = [ln for ln in log.splitlines() if re.search(r"\[(error|critical)\]|Sanitizer|terminate|Aborted", ln)]
    check(not bad, f"no error in the server's log ({bad[:3]})")
finally:
    if proc.poll() is None:
        stop_server(proc)
    shutil.rmtree(tmp, ignore_errors=True)
check.finish("faults")
