#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 The Cutaway Authors
"""Warp-level instructions executed per CUDA source line, from Nsight Compute's source page
(ncu --section SourceCounters --page source --print-source cuda,sass --csv; the sass stage of
scripts/device-deploy.sh), the top N lines and the count per opcode. An inlined instruction that
ncu attributes to several source lines counts in each.
    ncu-lines.py FILE.csv[.gz] [N]"""
import collections
import csv
import gzip
import sys


def main():
    path = sys.argv[1]
    top = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        rows = list(csv.reader(f))
    per_line, text, per_op = collections.Counter(), {}, collections.Counter()
    file, line = None, None
    for r in rows:
        if len(r) < 8:
            if len(r) >= 2 and r[0] == "File Path":
                file = r[1].rsplit("/", 1)[-1]
            continue
        if r[0] in ("Function Name", "Line No"):
            continue
        if r[0]:  # a CUDA source line: the SASS rows under it follow
            line = (file, r[0])
            text[line] = r[1]
            continue
        if r[2] in ("", "...") or not r[7].isdigit():
            continue
        n = int(r[7])
        per_line[line] += n
        op = r[3].strip()
        if op.startswith("@"):
            op = op.split(None, 1)[1]
        per_op[op.split()[0].split(".")[0]] += n
    print(f"warp instructions, summed over source lines: {sum(per_line.values())}")
    for (f, l), n in per_line.most_common(top):
        print(f"{n / 1e6:8.2f} M  {f}:{l}  {text.get((f, l), '')[:110]}")
    print("per opcode:", ", ".join(f"{op} {n / 1e6:.1f} M" for op, n in per_op.most_common(24)))


if __name__ == "__main__":
    main()
