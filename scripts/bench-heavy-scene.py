#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""The heavy scene's frame rate: ch2.nii.gz with its 116 AAL regions exploded, dragged as a
radiologist drags it (an orbit request every 1/60 s), against a cutaway-server it starts.

    scripts/bench-heavy-scene.py build/tools/cutaway-server [--backend cpu] [--seconds 10]
        [--size 950x800] [--target-fps 0 12] [--json docs/perf/heavy-scene.json]

One run per --target-fps value (0: the interactive preset's fixed resolution scale, 0.5; N: the
interactive quality's target_fps, the server choosing the scale). Each run measures, over the
drag after its first second: frames delivered per second, the latency from an orbit's send to
the first frame showing it, the resolution scale and the render time the frame headers report;
then the time from the last orbit to the preview (a still predicted over 2 s is preceded by one
at the standard preset) and to the still frame (the web client's qualities: interactive while
moving, `high` for the still, idle 0.3 s). Prints a table; --json writes the figures.
"""
import argparse
import asyncio
import json
import os
import platform
import statistics
import struct
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from cutaway_fixture import start_server, stop_server  # noqa: E402

try:
    import websockets
except ImportError:
    print("bench-heavy-scene: needs python3-websockets (apt-get install python3-websockets)")
    sys.exit(2)

DATA = "/usr/share/mricron/templates"


def pct(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


async def run(port, size, target_fps, seconds, still_quality):
    w, h = size
    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        next_id = [0]
        acks = {}

        async def request(type_, **fields):
            next_id[0] += 1
            rid = next_id[0]
            fut = asyncio.get_running_loop().create_future()
            acks[rid] = fut
            await ws.send(json.dumps({"id": rid, "type": type_, **fields}))
            return rid, fut

        sent_at = {}   # orbit id -> send time
        frames = []    # (arrival, header fields)
        still_seen = asyncio.Event()

        async def reader():
            async for m in ws:
                now = time.monotonic()
                if isinstance(m, bytes):
                    (magic, _v, flags, frame, last, _rx, r0, r1, _e, _s, fw, fh, _q, res) = struct.unpack_from(
                        "<4sHHQqQIIIIHHBB", m, 0)
                    frames.append((now, {"frame": frame, "still": bool(flags & 1), "preview": bool(flags & 16), "last": last,
                                         "render_ms": (r1 - r0) / 1000, "res": res, "w": fw, "h": fh}))
                    if flags & 1:
                        still_seen.set()
                    await ws.send(json.dumps({"id": 0, "type": "ack_frame", "frame": frame}))
                    continue
                msg = json.loads(m)
                rid = msg.get("id")
                if rid in acks and not acks[rid].done():
                    if msg.get("type") == "error":
                        acks[rid].set_exception(RuntimeError(f"{msg.get('field')}: {msg.get('message')}"))
                    else:
                        acks[rid].set_result(msg.get("result"))

        task = asyncio.create_task(reader())
        interactive = {"preset": "interactive"}
        if target_fps:
            interactive["target_fps"] = target_fps
        for t, f in [("hello", {"version": 1, "client": "bench-heavy-scene"}), ("size", {"width": w, "height": h}),
                     ("quality", {"interactive": interactive, "still": {"preset": still_quality}, "idle_s": 0.3}),
                     ("open_volume", {"name": "ch2.nii.gz", "labels": "aal.nii.gz"}),
                     ("cut", {"cut": {"labels": True}}), ("layout", {"layout": {"progress": 1}, "animation_s": 0})]:
            _, fut = await request(t, **f)
            await asyncio.wait_for(fut, 120)
        await asyncio.wait_for(still_seen.wait(), 120)
        # The drag: 60 orbits a second, 1.5 degrees each (a slow drag across the view).
        start = time.monotonic()
        last_orbit = None
        while time.monotonic() - start < seconds:
            rid, _ = await request("orbit", azimuth=1.5)
            sent_at[rid] = time.monotonic()
            last_orbit = rid
            await asyncio.sleep(1 / 60)
        end = time.monotonic()
        still_seen.clear()
        await asyncio.wait_for(still_seen.wait(), 60)
        still_at, still = next((t, f) for t, f in frames if f["still"] and f["last"] == last_orbit)
        preview = next(((t, f) for t, f in frames if f["preview"] and f["last"] == last_orbit), None)
        task.cancel()

    window = [(t, f) for t, f in frames if start + 1 <= t <= end and not f["still"] and not f["preview"]]
    latency = []
    shown = set()
    for t, f in frames:
        if f["last"] in sent_at and f["last"] not in shown and start + 1 <= t <= end:
            shown.add(f["last"])
            latency.append((t - sent_at[f["last"]]) * 1000)
    return {
        "target_fps": target_fps,
        "fps": len(window) / max(1e-9, end - start - 1),
        "latency_ms_p50": pct(latency, 0.5),
        "latency_ms_p95": pct(latency, 0.95),
        "resolution_percent_p50": pct([f["res"] for _, f in window], 0.5),
        "resolution_percent_min": min((f["res"] for _, f in window), default=0),
        "render_ms_p50": pct([f["render_ms"] for _, f in window], 0.5),
        "still_after_s": still_at - end,
        "still_render_ms": still["render_ms"],
        "preview_after_s": preview[0] - end if preview else None,
        "frames": len(window),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("server")
    p.add_argument("--backend", default="cpu")
    p.add_argument("--seconds", type=float, default=10)
    p.add_argument("--size", default="950x800")
    p.add_argument("--target-fps", type=float, nargs="+", default=[0, 12])
    p.add_argument("--still", default="high", help="the still's quality preset (the web client's default: high)")
    p.add_argument("--json")
    a = p.parse_args()
    if not os.path.exists(os.path.join(DATA, "aal.nii.gz")):
        print(f"bench-heavy-scene: needs {DATA}/ch2.nii.gz and aal.nii.gz (apt-get install mricron-data)")
        return 2
    size = tuple(int(v) for v in a.size.lower().split("x"))
    proc, port = start_server(a.server, ["--backend", a.backend, "--data", DATA, "--bind", "127.0.0.1"],
                              "/tmp/bench-heavy-scene-server.log")
    if not port:
        print("bench-heavy-scene: the server did not start (/tmp/bench-heavy-scene-server.log)")
        return 1
    try:
        results = [asyncio.run(run(port, size, t, a.seconds, a.still)) for t in a.target_fps]
    finally:
        stop_server(proc)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"heavy scene: ch2.nii.gz + 116 AAL regions exploded, {a.size}, backend {a.backend}, "
          f"{os.cpu_count()} cores, commit {commit}, drag {a.seconds:g} s at 60 orbits/s, still {a.still}")
    print("| target fps | fps | latency p50 ms | latency p95 ms | scale p50 % | scale min % | render p50 ms | preview after s | still after s | still render ms |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results:
        preview = "-" if r["preview_after_s"] is None else f"{r['preview_after_s']:.2f}"
        print(f"| {r['target_fps'] or 'off'} | {r['fps']:.1f} | {r['latency_ms_p50']:.0f} | {r['latency_ms_p95']:.0f} | "
              f"{r['resolution_percent_p50']} | {r['resolution_percent_min']} | {r['render_ms_p50']:.1f} | {preview} | {r['still_after_s']:.2f} | {r['still_render_ms']:.0f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"date": time.strftime("%Y-%m-%d"), "machine": platform.node(), "cores": os.cpu_count(),
                       "backend": a.backend, "size": a.size, "still": a.still, "commit": commit, "seconds": a.seconds,
                       "runs": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
