#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Soak: cutaway-load against one cutaway-server for a long time, in rounds (each round opens its
sessions, drives them, closes them), sampling the server's resident memory, open descriptors,
threads, GPU memory (where /metrics has it) and latency after every round. After the first
quarter of the rounds (warm-up: allocator pools, caches, the volume's load), each figure must
stay within TOLERANCE of its value then: no growth, no leak of sessions, descriptors or threads.
Usage: soak.py SERVER LOAD [--seconds 120] [--sessions 2] [--backend cpu] [--size 64x64]
[--quality interactive] [--volume phantom:48] [--json FILE] [--chaos SEED]. With --chaos the chaos
driver (tests/chaos.py: four misbehaving sessions and a victim) runs against the same server for
the whole soak, and must pass; its sessions are the only ones left between rounds."""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

from cutaway_fixture import Checks, http_get, start_server, stop_server

ap = argparse.ArgumentParser()
ap.add_argument("server")
ap.add_argument("load")
ap.add_argument("--seconds", type=float, default=120)
ap.add_argument("--round", type=float, default=10, help="seconds per round")
ap.add_argument("--sessions", type=int, default=2)
ap.add_argument("--backend", default="cpu")
ap.add_argument("--size", default="64x64")
ap.add_argument("--quality", default="interactive")
ap.add_argument("--volume", default="phantom:48")
ap.add_argument("--data", default="")
ap.add_argument("--tolerance", type=float, default=0.05)
ap.add_argument("--json", default="")
ap.add_argument("--chaos", type=int, default=None, help="run tests/chaos.py with this seed beside the rounds")
a = ap.parse_args()
check = Checks()
TOL = a.tolerance


def sample(pid, port):
    st = open(f"/proc/{pid}/status").read()
    rss = int(re.search(r"VmRSS:\s+(\d+)", st).group(1)) * 1024
    threads = int(re.search(r"Threads:\s+(\d+)", st).group(1))
    fds = len(os.listdir(f"/proc/{pid}/fd"))
    _, m = http_get(port, "/metrics")
    metric = lambda name: float(re.search(rf"^{name} (\S+)$", m, re.M).group(1)) if re.search(rf"^{name} ", m, re.M) else None
    return {"rss": rss, "fds": fds, "threads": threads, "sessions": metric("cutaway_sessions"),
            "connections": metric("cutaway_connections"), "gpu_used": metric("cutaway_gpu_memory_used_bytes"),
            "heap_in_use": metric("cutaway_heap_in_use_bytes"), "heap_free": metric("cutaway_heap_free_bytes")}


tmp = tempfile.mkdtemp(prefix="cutaway-soak-")
args = ["--backend", a.backend, "--max-connections-per-ip", "0", "--max-sessions", str(max(16, 2 * a.sessions + 8))]
CHAOS_SESSIONS = 0
if a.chaos is not None:
    # The chaos driver's frame bound (a 2-core machine stays responsive whatever it asks for).
    args += ["--render-threads", "2", "--max-frame-samples", "3e7", "--gpu-memory-budget-mib", "512"]
    CHAOS_SESSIONS = 5  # four chaos sessions (one key each) and the victim
if a.data:
    args += ["--data", a.data]
proc, port = start_server(a.server, args, os.path.join(tmp, "server.log"))
rounds = []
chaos = None
try:
    if port is not None and a.chaos is not None:
        env = dict(os.environ, CUTAWAY_CHAOS_PORT=str(port), CUTAWAY_CHAOS_PID=str(proc.pid))
        chaos_log = open(os.path.join(tmp, "chaos.txt"), "w")
        chaos = subprocess.Popen([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "chaos.py"), a.server,
                                  str(a.seconds), str(a.chaos)], env=env, stdout=chaos_log, stderr=subprocess.STDOUT)
    if check(port is not None, "the server starts"):
        n = max(4, int(a.seconds / a.round))
        for i in range(n):
            out = os.path.join(tmp, f"round{i}.json")
            r = subprocess.run([a.load, "--url", f"127.0.0.1:{port}", "--sessions", str(a.sessions), "--ramp", "0.2",
                                "--warmup", "0.5", "--duration", str(a.round), "--rate", "30", "--size", a.size, "--quality",
                                a.quality, "--volume", a.volume, "--script", "mixed", "--json", out],
                               capture_output=True, text=True, timeout=a.round * 4 + 60)
            o = json.load(open(out))["overall"] if os.path.exists(out) else {}
            s = sample(proc.pid, port)
            s.update({"round": i, "errors": o.get("errors", -1), "p50_ms": o.get("latency_ms", {}).get("p50", 0),
                      "p99_ms": o.get("latency_ms", {}).get("p99", 0), "fps": o.get("fps", 0), "load_rc": r.returncode})
            rounds.append(s)
            heap = f" (heap {s['heap_in_use'] / 2**20:.1f} in use, {s['heap_free'] / 2**20:.1f} free)" if s["heap_in_use"] is not None else ""
            print(f"round {i}: rss {s['rss'] / 2**20:.1f} MiB{heap}, fds {s['fds']}, threads {s['threads']}, sessions {s['sessions']}, "
                  f"p50/p99 {s['p50_ms']:.2f}/{s['p99_ms']:.2f} ms, fps {s['fps']:.0f}, errors {s['errors']}", flush=True)
        base = rounds[max(1, n // 4) - 1]
        last = rounds[-1]
        check(all(r["errors"] == 0 for r in rounds), "no round saw an error")
        check(all(r["sessions"] <= CHAOS_SESSIONS for r in rounds),
              f"every round's sessions are gone after it (none leaks; at most {CHAOS_SESSIONS} chaos sessions remain)")
        # Flat: the last quarter's peak within TOL of the second quarter's (a peak, not one sample:
        # a frame's buffers and, beside the chaos driver, its sessions' come and go; a leak grows
        # every peak).
        q = max(1, n // 4)
        # Resident memory is what an operator's limit counts; the heap in use (where the allocator
        # reports it) is what a leak would grow, apart from the pages the allocator keeps.
        keys = [("rss", "resident memory"), ("fds", "open descriptors"), ("threads", "threads")]
        if all(r["heap_in_use"] is not None for r in rounds):
            keys.append(("heap_in_use", "heap in use"))
        for key, what in keys:
            early, late = max(r[key] for r in rounds[q:2 * q]), max(r[key] for r in rounds[-q:])
            check(late <= early * (1 + TOL) + (2 if key in ("fds", "threads") else 0),
                  f"{what} flat within {TOL:.0%} after warm-up (peak {early} in the second quarter, {late} in the last; last {last[key]})")
        if base["gpu_used"]:
            check(last["gpu_used"] <= base["gpu_used"] * (1 + TOL), f"GPU memory flat ({base['gpu_used']:.0f} -> {last['gpu_used']:.0f})")
        p50s = sorted(r["p50_ms"] for r in rounds[n // 4:])
        med = p50s[len(p50s) // 2]
        # Latency on a shared machine wanders; the check is on the trend: the last quarter's median
        # against the second quarter's.
        early = sorted(r["p50_ms"] for r in rounds[q:2 * q])[len(rounds[q:2 * q]) // 2]
        late = sorted(r["p50_ms"] for r in rounds[-q:])[len(rounds[-q:]) // 2]
        check(late <= early * 1.25 + 1.0, f"latency does not grow (median p50 {early:.2f} ms early, {late:.2f} ms late; all {med:.2f})")
        if a.json:
            json.dump({"seconds": a.seconds, "sessions": a.sessions, "chaos_seed": a.chaos, "backend": a.backend, "size": a.size, "quality": a.quality,
                       "volume": a.volume, "rounds": rounds}, open(a.json, "w"), indent=1)
        if chaos:
            rc = chaos.wait(timeout=a.seconds + 120)
            chaos_log.close()
            text = open(os.path.join(tmp, "chaos.txt")).read()
            print("chaos driver:\n" + "\n".join("  " + l for l in text.strip().splitlines()[-12:]), flush=True)
            check(rc == 0, f"the chaos driver beside the soak passes (exit {rc})")
finally:
    if chaos and chaos.poll() is None:
        chaos.kill()
    if port:
        stop_server(proc)
    shutil.rmtree(tmp, ignore_errors=True)
check.finish("soak")
