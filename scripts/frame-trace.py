#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 The Cutaway Authors
"""Reads a server's CUTAWAY_FRAME_TRACE file (server/scheduler/scheduler.hpp: one line per frame
rendered and encoded on the device) and prints, per window of --window seconds: frames, sessions,
each render thread's busy share (pick to hand-off), the mean wait for a pick, render and encode
(wall, microseconds), how many frames were on the device at once on average, and the frames that
waited over 1 ms for a pick while some render thread was idle.

    scripts/frame-trace.py trace.txt[.gz] [--window 1]
"""
import argparse
import gzip
import sys
from collections import defaultdict


def read(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        for line in f:
            p = line.split()
            if len(p) != 10:
                continue
            thread, slot, frame, flags = int(p[0]), p[1], int(p[2]), int(p[3])
            rec, pick, start, rend, enc, done = (int(x) for x in p[4:])
            yield dict(thread=thread, slot=slot, frame=frame, flags=flags, received=rec, pick=pick, start=start,
                       render_end=rend, encode_end=enc, done=done)


def overlap_mean(intervals, lo, hi):
    """Mean number of intervals covering a point of [lo, hi)."""
    covered = sum(max(0, min(b, hi) - max(a, lo)) for a, b in intervals)
    return covered / max(1, hi - lo)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("trace")
    ap.add_argument("--window", type=float, default=1.0)
    a = ap.parse_args()
    frames = sorted(read(a.trace), key=lambda f: f["pick"])
    if not frames:
        sys.exit("no frames in " + a.trace)
    threads = sorted({f["thread"] for f in frames})
    w = int(a.window * 1e6)
    t0 = frames[0]["pick"]
    windows = defaultdict(list)
    for f in frames:
        windows[(f["pick"] - t0) // w].append(f)
    print("%6s %6s %5s %s %8s %8s %8s %6s %8s" % ("t s", "frames", "sess", " ".join("busy%d" % t for t in threads),
                                                 "pick us", "render", "encode", "on dev", "late pk"))
    for k in sorted(windows):
        fs = windows[k]
        lo, hi = t0 + k * w, t0 + (k + 1) * w
        busy = []
        for t in threads:
            busy.append(sum(max(0, min(f["done"], hi) - max(f["pick"], lo)) for f in fs if f["thread"] == t) / w)
        interactive = [f for f in fs if not (f["flags"] & (1 | 4 | 16))]
        n = max(1, len(interactive))
        pick = sum(f["pick"] - f["received"] for f in interactive) / n
        render = sum(f["render_end"] - f["start"] for f in fs) / len(fs)
        encode = sum(f["encode_end"] - f["render_end"] for f in fs) / len(fs)
        on_device = overlap_mean([(f["start"], f["encode_end"]) for f in fs], lo, hi)
        # Busy intervals per thread, to ask whether some thread was idle when a late frame arrived.
        spans = defaultdict(list)
        for f in fs:
            spans[f["thread"]].append((f["pick"], f["done"]))
        late = 0
        for f in interactive:
            if f["pick"] - f["received"] <= 1000:
                continue
            r = f["received"]
            if any(not any(a <= r < b for a, b in spans[t]) for t in threads):
                late += 1
        print("%6.1f %6d %5d %s %8.0f %8.0f %8.0f %6.2f %8d" % (k * a.window, len(fs), len({f["slot"] for f in fs}),
                                                            " ".join("%5.2f" % b for b in busy), pick, render, encode,
                                                            on_device, late))


if __name__ == "__main__":
    main()
