#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 The Cutaway Authors
"""cutaway-render's flags as docs/ARCHITECTURE.md's names table gives them (issue 24): each new
flag does what the scene document's field of that name does (--print-scene shows the scene
rendered), each old spelling still works with a warning and gives the same scene, and a value the
flag cannot mean is an error."""
import json
import subprocess
import sys
import tempfile
import os

render = sys.argv[1]
failures = []


def run(*args):
    out = os.path.join(tempfile.mkdtemp(), "f.png")
    p = subprocess.run([render, "--phantom", "32", "--size", "48x32", "--backend", "cpu", "--quality", "interactive",
                        "--out", out, *args], capture_output=True, text=True, timeout=120)
    return p


def scene(*args):
    p = run("--print-scene", *args)
    if p.returncode != 0:
        failures.append(f"{args}: exit {p.returncode}: {p.stderr.strip()}")
        return None, p.stderr
    start = p.stdout.find("{")
    return json.loads(p.stdout[start:]), p.stderr


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


new, err = scene("--slabs", "z:3", "--progress", "0.75", "--select-part", "1", "--context-opacity", "0.2", "--shading", "true",
                 "--step-voxels", "0.75")
rest, _ = scene("--slabs", "z:3", "--progress", "0", "--select-part", "1", "--context-opacity", "0.2", "--shading", "true")
other, _ = scene("--slabs", "z:3", "--progress", "0.75", "--select-part", "0", "--context-opacity", "0.2", "--shading", "true")
if new and rest and other:
    offsets = lambda s: [p["offset"] for p in s["parts"]]
    check(any(any(abs(c) > 1 for c in o) for o in offsets(new)) and all(o == [0, 0, 0] for o in offsets(rest)),
          "--progress 0.75 moves the parts, --progress 0 leaves them at rest")
    check(offsets(other) != offsets(new), "--select-part picks the part the others move away from")
    check(new["context"]["opacity"] == 0.2, "--context-opacity sets context.opacity")
    check(new["quality"]["shading"] is True, "--shading true sets quality.shading")
    check(new["quality"]["step_voxels"] == 0.75 and "step" not in new["quality"], "--step-voxels sets quality.step_voxels")
    check("deprecated" not in err, "the new names warn of nothing")
old, err = scene("--slabs", "z:3", "--explode", "0.75", "--select", "1", "--context", "0.2", "--shading", "on", "--step", "0.75")
if new and old:
    check(old == new, "the old spellings give the same scene")
    for flag in ("--explode", "--context", "--select", "--step"):
        check(flag + " is deprecated" in err, f"{flag} warns that it is deprecated")
bad = run("--shading", "maybe")
check(bad.returncode != 0 and "--shading must be on or off" in bad.stderr, "--shading maybe is an error naming the flag")
bad = run("--select-label", "3")
check(bad.returncode != 0 and "--select-label needs a cut by label" in bad.stderr, "--select-label without --labels is an error")
bad = run("--slabs", "z:3", "--select-part", "1", "--select-label", "2")
check(bad.returncode != 0 and "one of --select-part and --select-label" in bad.stderr, "both selections at once are an error")
sys.exit(1 if failures else 0)
