#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The chaos test (issue 20): a seeded random driver over the real protocol against the real
server (CPU backend). Several chaos sessions send every request type with valid and invalid
bodies at random times, send garbage, drop their connection mid-frame and come back with their
session key, acknowledge frames or not; a victim session, measured alone first, orbits and
measures its own command-to-frame latency. It asserts that the server stays up, every text
message it sends is valid JSON that the protocol's schema accepts (an ack's result that of its
request's type), no session hears more than
a few unsolicited errors of one cause, no frame fails (the CPU backend loses no device: a failed
frame had a cause its request could have been refused for), the victim's p99 latency stays
within 2x of its p99 alone (or of 10 ms, where that is larger: below it the OS's jitter rules),
and the server's resident memory stays bounded.

Usage: chaos.py SERVER [SECONDS [SEED...]]   (default 120 s, seed 20 and the kept regressions)
Exit 77 (skip) without python3-websockets or python3-jsonschema unless CUTAWAY_REQUIRE_DATA is set.
A failing seed is printed; keep it in tests/chaos_seeds.txt (replayed for 20 s each)."""
import asyncio
import json
import os
import random
import string
import struct
import sys
import time
from collections import Counter

from cutaway_fixture import Checks, http_status, import_or_skip, start_server, stop_server

websockets = import_or_skip("websockets", "python3-websockets", "chaos test")
jsonschema = import_or_skip("jsonschema", "python3-jsonschema", "chaos test")

HERE = os.path.dirname(os.path.abspath(__file__))
SERVER = sys.argv[1]
SECONDS = float(sys.argv[2]) if len(sys.argv) > 2 else 120.0
SCHEMA = json.load(open(os.path.join(HERE, "..", "protocol", "cutaway-protocol.schema.json")))
# The envelope (an ack's result only as an object: it is checked against its request's below,
# not against every result in turn; the driver shares the server's two cores).
_ENVELOPE = json.loads(json.dumps(SCHEMA))
_ENVELOPE["$defs"]["ack"]["properties"]["result"] = {"type": "object"}
REPLY = jsonschema.Draft202012Validator({**_ENVELOPE, "oneOf": [{"$ref": "#/$defs/reply"}]})
# An ack's result against the result schema of the request it answers (its type, by id).
RESULT = {k[len("result_"):]: jsonschema.Draft202012Validator({"$defs": SCHEMA["$defs"], "$ref": f"#/$defs/{k}"})
          for k in SCHEMA["$defs"] if k.startswith("result_")}
CAUSE_LIMIT = 3  # unsolicited errors of one cause one session may hear
check = Checks()

VOLUMES = ["phantom:32", "phantom:48", "phantom:64", "phantom:16x24x40"]
PRESETS = ["CT-Bone", "CT-AAA", "MR-Default", "MIP", "MinIP", "CT-Muscle"]
QUALITIES = ["interactive", "standard", "high", "reference"]


def valid_request(rng, i):
    """A request of a random type with a body the document allows (it may still be refused: no
    volume open yet, no cut, a cost over the limit)."""
    r = rng.random
    t = rng.choice(["hello", "list_volumes", "open_volume", "camera", "orbit", "orbit", "orbit", "pan", "zoom",
                    "transfer_function", "window", "cut", "cut", "parts", "layout", "layout", "quality", "size",
                    "render_still", "get_scene", "set_scene", "ack_frame", "pick", "search_pacs"])
    m = {"id": i, "type": t}
    if t == "hello":
        m.update(version=1, client="chaos", scene_events=r() < 0.5)  # the pushed scene too
    elif t == "open_volume":
        m["name"] = rng.choice(VOLUMES)
    elif t == "camera":
        m["camera"] = rng.choice([{"orbit": {"azimuth": r() * 360 - 180, "elevation": r() * 170 - 85}},
                                  {"position": [r() * 400 - 200, r() * 400 - 200, r() * 400 - 200],
                                   "focal_point": [0, 0, 0], "view_up": [0, 0, 1]},
                                  {"orbit": {"azimuth": 10, "elevation": 0}, "projection": "orthographic"}])
    elif t == "orbit":
        m.update(azimuth=r() * 40 - 20, elevation=r() * 20 - 10)
    elif t == "pan":
        m.update(dx=r() * 0.2 - 0.1, dy=r() * 0.2 - 0.1)
    elif t == "zoom":
        m["factor"] = rng.choice([0.5, 0.9, 1.1, 2.0, 10.0, 0.01])
    elif t == "transfer_function":
        m["transfer_function"] = {"preset": rng.choice(PRESETS)}
    elif t == "window":
        m.update(width=r() * 2000 + 1, level=r() * 1000 - 500)
    elif t == "cut":
        m["cut"] = rng.choice([None, {"slabs": {"axis": rng.choice("xyz"), "count": rng.randint(1, 12)}},
                               {"planes": [{"point": [0, 0, 0], "normal": [r() - 0.5, r() - 0.5, 1]}]},
                               {"boxes": [{"min": [-10, -10, -10], "max": [10, 10, 10]}]}])
    elif t == "parts":
        looks = []
        for k in range(rng.randint(0, 10)):
            look = {"part": k, "visible": r() < 0.8, "opacity": r()}
            if r() < 0.6:
                look["transfer_function"] = {"preset": rng.choice(PRESETS), "window": {"width": rng.randint(1, 900), "level": 7}}
            looks.append(look)
        m["parts"] = looks
        if r() < 0.3:
            m["context"] = {"opacity": r()}
    elif t == "layout":
        m["layout"] = {"distance": r() * 2, "progress": r()}
        if r() < 0.3:
            m["layout"]["select"] = {"part": rng.randint(0, 5)}
        m["animation_s"] = rng.choice([0, 0.2, 1.0, 3.0])
    elif t == "quality":
        if r() < 0.7:
            m["interactive"] = {"preset": rng.choice(QUALITIES[:2])}
        if r() < 0.7:
            m["still"] = {"preset": rng.choice(QUALITIES)}
        if r() < 0.5:
            m["idle_s"] = rng.choice([0, 0.1, 0.3, 2200, 3600])
    elif t == "size":
        m.update(width=rng.choice([16, 64, 128, 200, 512, 2048]), height=rng.choice([16, 64, 128, 300, 512]))
        if r() < 0.3:
            m["device_pixel_ratio"] = rng.choice([0.5, 1, 2])
    elif t == "set_scene":
        m["scene"] = {"volume": rng.choice(VOLUMES), "size": [rng.choice([64, 96, 128]), 96],
                      "transfer_function": {"preset": rng.choice(PRESETS)}}
        if r() < 0.5:
            m["scene"]["cut"] = {"slabs": {"axis": "z", "count": rng.randint(1, 9)}}
    elif t == "ack_frame":
        m["frame"] = rng.randint(0, 50)
    elif t == "pick":
        m.update(x=r(), y=r())
    elif t == "search_pacs":
        m["level"] = "studies"
    return m


def invalid_text(rng, i):
    """Something the server must refuse: a valid request mutated, or not a request at all; and the
    type it was meant to have (its ack, where one comes, is checked against that type's result)."""
    m = valid_request(rng, i)
    k = rng.randrange(12)
    if k == 0:
        m["type"] = rng.choice(["warp", "", "ORBIT", "a" * 63 + "é", "orbit\u0000"])
    elif k == 1:
        m[rng.choice(["speed", "colour", "x" * 200])] = 1
    elif k == 2:
        for key in list(m):
            if key not in ("id", "type"):
                m[key] = rng.choice([None, "left", 1e308, -1e308, 2.5, [], {}, True, 10 ** 20])
                break
        else:
            m["id"] = rng.choice([-1, 2.5, "7", 2 ** 60])
    elif k == 3:
        return json.dumps(m)[: rng.randint(0, 30)], m["type"]  # cut short
    elif k == 4:
        return "[" * rng.choice([33, 200, 5000]) + "]" * 3, None
    elif k == 5:
        return json.dumps({"id": i, "type": "camera", "camera": {"x": json.loads("[" * 30 + "]" * 30)}}), "camera"
    elif k == 6:
        return "".join(rng.choice(string.printable) for _ in range(rng.randint(0, 200))), None
    elif k == 7:
        m = {"id": i, "type": "parts", "parts": [{"part": j, "transfer_function": {"preset": "MIP", "window": {"width": 10 + j, "level": 5}}} for j in range(9)]}
    elif k == 8:
        m = {"id": i, "type": "size", "width": 8192, "height": 8192, "device_pixel_ratio": 1}
    elif k == 9:
        m = {"id": i, "type": "quality", "interactive": {"preset": "reference", "step_voxels": 0.01}}
    elif k == 10:
        m = {"id": i, "type": "open_volume", "name": rng.choice(["../../etc/passwd", "/etc/hosts", "phantom:0", "phantom:2048", "nothere.nii", "pacs:1/2"])}
    else:
        m = {"id": i, "type": "layout", "layout": {"select": {"part": 1, "label": 2}}}
    return json.dumps(m), m["type"]


class Tally:
    def __init__(self):
        self.texts = self.frames = self.invalid = self.conns = self.drops = 0
        self.causes = Counter()  # (session, code, field, message) of unsolicited errors
        self.frame_errors = Counter()  # (code, message) of frames that failed
        self.bad = []


TALLY = Tally()


# Replies to check against the schema, as (text, the type of the request an ack answers): checked
# after the run, not while it runs (the driver shares the server's two cores, and a check costs
# more than the reply took to make); each distinct one once.
# At most PENDING_MAX distinct replies are kept (a soak's hour makes more); those past it are
# counted as unchecked, not checked while the run goes on (that would stall the sessions).
PENDING = set()
PENDING_MAX = 400000
UNCHECKED = [0]


def check_replies():
    """Checks the pending replies; returns how many failed (each failure noted in TALLY.bad)."""
    failed = 0
    for text, t in PENDING:
        j = json.loads(text)
        errs = [e.message for e in REPLY.iter_errors(j)]
        if not errs and j.get("type") == "ack":
            v = RESULT.get(t)
            errs = [e.message for e in v.iter_errors(j["result"])] if v else [f"an ack of id {j['id']}, which no request of a known type had"]
        if errs:
            failed += 1
            TALLY.bad.append((str(errs[0])[:200], text[:200]))
    PENDING.clear()
    return failed



def take_text(session, text, types):
    TALLY.texts += 1
    try:
        j = json.loads(text)
    except ValueError:
        TALLY.invalid += 1
        TALLY.bad.append(("not JSON", text[:200]))
        return None
    if len(PENDING) < PENDING_MAX:
        PENDING.add((text, types.get(j.get("id")) if j.get("type") == "ack" else None))
    else:
        UNCHECKED[0] += 1
    if j.get("type") == "error" and j.get("id") is None and j.get("field") not in ("message", "id", "type"):
        # Errors of no request's (a frame's failure, say): one cause told a few times at most.
        TALLY.causes[(session, j.get("code"), j.get("field"), j.get("message"))] += 1
    if j.get("type") == "error" and j.get("field") == "frame" and j.get("id") is None:
        TALLY.frame_errors[(j.get("code"), j.get("message"))] += 1
    return j


async def chaos_session(n, rng, url, stop_at):
    """One chaotic client: connects with a session key, misbehaves, drops, comes back."""
    key = f"chaos{n}-{rng.randrange(10 ** 9)}"
    i = 100  # past the fixed ids below
    types = {0: "ack_frame"}
    while time.monotonic() < stop_at:
        TALLY.conns += 1
        try:
            async with websockets.connect(f"{url}?session={key}", max_size=None, open_timeout=10,
                                          close_timeout=1, ping_interval=None) as ws:
                ack_p = rng.choice([0.0, 0.5, 1.0])

                async def reader():
                    async for m in ws:
                        if isinstance(m, bytes):
                            TALLY.frames += 1
                            if rng.random() < ack_p:
                                await ws.send(json.dumps({"id": 0, "type": "ack_frame", "frame": struct.unpack_from("<Q", m, 8)[0]}))
                        else:
                            take_text(key, m, types)

                rt = asyncio.ensure_future(reader())
                for m in ({"id": 1, "type": "hello", "version": 1}, {"id": 2, "type": "size", "width": 64, "height": 64},
                          {"id": 3, "type": "open_volume", "name": rng.choice(VOLUMES)}):
                    types[m["id"]] = m["type"]
                    await ws.send(json.dumps(m))
                life = time.monotonic() + rng.uniform(0.5, 15)
                while time.monotonic() < min(life, stop_at) and not rt.done():
                    i += 1
                    burst = rng.random() < 0.05
                    for _ in range(rng.randint(20, 120) if burst else 1):
                        i += 1
                        if rng.random() < 0.3:
                            text, types[i] = invalid_text(rng, i)
                        else:
                            m = valid_request(rng, i)
                            text, types[i] = json.dumps(m), m["type"]
                        await ws.send(text)
                    await asyncio.sleep(rng.choice([0, 0.001, 0.01, 0.05, 0.2]))
                if rng.random() < 0.5:
                    TALLY.drops += 1
                    ws.transport.abort()  # gone mid-frame, no close
                rt.cancel()
        except (OSError, asyncio.TimeoutError, websockets.exceptions.WebSocketException):
            pass
        await asyncio.sleep(rng.uniform(0, 0.3))


async def victim(url, seconds, lat):
    """Orbits every 50 ms at 128x128 and times each command to the first frame that shows it."""
    async with websockets.connect(url, max_size=None, ping_interval=None) as ws:
        await ws.send(json.dumps({"id": 1, "type": "hello", "version": 1}))
        await ws.send(json.dumps({"id": 2, "type": "size", "width": 128, "height": 128}))
        await ws.send(json.dumps({"id": 3, "type": "open_volume", "name": "phantom:64"}))
        sent = {}
        i = 10
        types = {0: "ack_frame", 1: "hello", 2: "size", 3: "open_volume"}

        async def reader():
            async for m in ws:
                if isinstance(m, bytes):
                    last = struct.unpack_from("<q", m, 16)[0]
                    await ws.send(json.dumps({"id": 0, "type": "ack_frame", "frame": struct.unpack_from("<Q", m, 8)[0]}))
                    now = time.monotonic()
                    for k in [k for k in sent if k <= last]:
                        if k == last:
                            lat.append(now - sent[k])
                        del sent[k]
                else:
                    take_text("victim", m, types)

        rt = asyncio.ensure_future(reader())
        await asyncio.sleep(1.0)
        end = time.monotonic() + seconds
        while time.monotonic() < end and not rt.done():
            i += 1
            sent[i] = time.monotonic()
            types[i] = "orbit"
            await ws.send(json.dumps({"id": i, "type": "orbit", "azimuth": 2, "elevation": 0}))
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.5)
        rt.cancel()


def p99(xs):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(0.99 * len(xs)))] if xs else float("inf")


def rss_kib(pid):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


VICTIM_LOST = []  # how the victim's connection ended early, if it did


async def victim_kept(url, seconds, lat):
    try:
        await victim(url, seconds, lat)
    except (OSError, asyncio.TimeoutError, websockets.exceptions.WebSocketException) as e:
        VICTIM_LOST.append(f"{type(e).__name__}: {e}")


async def run(port, pid, seed, seconds, sessions=4):
    url = f"ws://127.0.0.1:{port}/ws"
    alone = []
    await victim_kept(url, min(10.0, seconds / 4), alone)
    rng = random.Random(seed)
    stop_at = time.monotonic() + seconds
    rss = []

    async def sample():
        while time.monotonic() < stop_at:
            rss.append(rss_kib(pid))
            await asyncio.sleep(1)

    together = []
    tasks = [asyncio.ensure_future(chaos_session(n, random.Random(rng.randrange(2 ** 32)), url, stop_at)) for n in range(sessions)]
    tasks.append(asyncio.ensure_future(sample()))
    await asyncio.sleep(2)  # the chaos under way
    await victim_kept(url, seconds - 4, together)
    await asyncio.gather(*tasks, return_exceptions=True)
    # Settled: the chaos's last requests finish (a `set_scene {}` reads the default phantom:256,
    # whose generation holds 160 MiB for a second) before the end is read; a leak stays.
    settled = []
    for _ in range(12):
        await asyncio.sleep(0.25)
        settled.append(rss_kib(pid))
    return alone, together, rss, min(settled)


# Frames bounded so a 2-core machine serves five sessions (--max-frame-samples): the victim's
# frames cost ~4e6 samples, a chaos frame at most 3e7. tests/soak.py starts its server so too.
SERVER_ARGS = ["--backend", "cpu", "--render-threads", "2", "--max-frame-samples", "3e7",
               "--max-sessions", "16", "--gpu-memory-budget-mib", "512", "--drain-timeout-s", "1"]
# CUTAWAY_CHAOS_PORT (and _PID): drive that server instead of starting one (the soak's).
EXTERNAL = os.environ.get("CUTAWAY_CHAOS_PORT")


def one_seed(seed, seconds):
    print(f"== seed {seed}, {seconds:.0f} s", flush=True)
    log = f"/tmp/cutaway-chaos-{os.getpid()}-{seed}.log"
    env = dict(os.environ)
    if "ASAN_OPTIONS" in env:  # resident memory then measures the server, not ASan's quarantine
        env["ASAN_OPTIONS"] += ":quarantine_size_mb=4:thread_local_quarantine_size_kb=64"
    if EXTERNAL:  # the soak's server, beside its sessions: their figures are the soak's to judge
        p, port, pid = None, int(EXTERNAL), int(os.environ["CUTAWAY_CHAOS_PID"])
    else:
        p, port = start_server(SERVER, SERVER_ARGS, log, env=env)
        if not check(port is not None, "the server starts"):
            return
        pid = p.pid
    before = dict(texts=TALLY.texts, invalid=TALLY.invalid)
    TALLY.causes.clear()
    TALLY.frame_errors.clear()
    alone, together, rss, end = asyncio.run(run(port, pid, seed, seconds))
    TALLY.invalid += check_replies()
    check((p is None or p.poll() is None) and http_status(port, "/healthz") == 200, "the server is up and healthy after the chaos")
    check(TALLY.texts > before["texts"] and TALLY.invalid == before["invalid"],
          f"every text message is JSON the schema accepts, every ack's result its request's ({TALLY.texts - before['texts']} messages, "
          f"{TALLY.invalid - before['invalid']} not" + (f"; {UNCHECKED[0]} past the first {PENDING_MAX} distinct not checked" if UNCHECKED[0] else "") + ")" + (": " + str(TALLY.bad[-1]) if TALLY.bad else ""))
    worst = TALLY.causes.most_common(1)
    check(not worst or worst[0][1] <= CAUSE_LIMIT,
          f"no session hears one unsolicited error more than {CAUSE_LIMIT} times "
          f"(most: {worst[0][1]} x {worst[0][0][1:]})" if worst else
          f"no session hears one unsolicited error more than {CAUSE_LIMIT} times (none heard)")
    check(not VICTIM_LOST, "the victim's connection lasts" + (f" (ended: {VICTIM_LOST[0]})" if VICTIM_LOST else ""))
    VICTIM_LOST.clear()
    check(TALLY.conns > 5 and TALLY.frames > 100, "the chaos ran: sessions came and went and took frames")
    # The CPU backend has no device to lose and the memory is ample: a frame that fails failed for
    # a cause its request could have been refused for at receipt.
    check(not TALLY.frame_errors, "no frame fails: everything knowable is refused at receipt"
          + (f" (failed: {dict(TALLY.frame_errors.most_common(3))})" if TALLY.frame_errors else ""))
    # Below 10 ms the scheduler's and the OS's jitter, not the others, sets a p99: the bound is 2x
    # the victim's p99 alone or 20 ms, whichever is larger.
    a, t = p99(alone), p99(together)
    timed = os.environ.get("CUTAWAY_CHAOS_TIMING", "1") != "0" and not EXTERNAL  # 0 under the sanitizers: a slowed server
    check(len(alone) > 20 and len(together) > 30 and (t <= 2 * max(a, 0.010) or not timed),
          f"the victim's p99 command-to-frame latency stays within 2x of alone: {1000 * a:.1f} ms alone "
          f"({len(alone)} frames), {1000 * t:.1f} ms beside the chaos ({len(together)} frames)"
          + ("" if timed else " (not judged: CUTAWAY_CHAOS_TIMING=0)"))
    # No growth (a leak) from a quarter in to the end once settled (the least of 3 s after the
    # chaos), and no peak past 512 MiB (a frame's buffers, a volume's read and the allocator's
    # per-thread arenas come and go: a last sample taken mid-read failed CI of 96fa583).
    check(EXTERNAL or (rss and end <= 1.5 * rss[len(rss) // 4] + 64 * 1024 and max(rss + [end]) < 512 * 1024),
          f"resident memory bounded: {rss[len(rss) // 4] // 1024 if rss else 0} MiB at a quarter, "
          f"{max(rss + [end]) // 1024 if rss else 0} MiB at most, {end // 1024} MiB at the end, settled")
    print(f"     {TALLY.conns} connections, {TALLY.drops} dropped mid-stream, {TALLY.frames} chaos frames", flush=True)
    if p:
        stop_server(p)
    if check.failures:
        print(f"chaos: seed {seed} failed; keep it in tests/chaos_seeds.txt once fixed" + ("" if EXTERNAL else f" (log: {log})"))
    elif not EXTERNAL:
        os.unlink(log)


seeds = [int(s) for s in sys.argv[3:]] or [20]
kept = os.path.join(HERE, "chaos_seeds.txt")
regressions = [int(l.split()[0]) for l in open(kept) if l.strip() and not l.startswith("#")] if os.path.exists(kept) else []
for s in seeds:
    one_seed(s, SECONDS)
for s in regressions if len(sys.argv) <= 3 and not EXTERNAL else []:
    one_seed(s, 20)
check.finish("chaos")
