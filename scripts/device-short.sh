#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The shortest useful GPU check (for a lease with little time left): build (device-check.sh, which
# also lays out the data), GPU tests, the standard-quality orbit benchmark with each kernel.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
bash scripts/device-check.sh build >/dev/null 2>&1 || { tail -20 "$OUT/build.log"; exit 1; }
head -2 "$OUT/gpu.txt" | tail -1
for k in per-pixel persistent; do
  echo "== $k"
  CUTAWAY_KERNEL=$k timeout 60 ./build-gpu/tests/cutaway_tests --gtest_brief=1 --gtest_filter='*Cuda*' 2>&1 | tail -2
  CUTAWAY_KERNEL=$k timeout 60 ./build-gpu/tools/cutaway-bench --backend cuda --size 1024x1024 --views 16 \
    --volume /usr/share/mricron/templates/ch2better.nii.gz --quality standard,interactive --repeat 10 \
    --json "$OUT/bench-$k.json" --plot "$OUT/tradeoff-$k.svg" 2>&1 | grep -E "cuda|texture"
done
