#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# GPU check on the device machine: build for sm_90, the GPU tests with each kernel, the 1024^2
# orbit benchmark with each kernel, and (PROFILE=1) one Nsight Compute profile. Output in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
bash scripts/device-check.sh build >/dev/null 2>&1 || { tail -20 "$OUT/build.log"; exit 1; }
head -2 "$OUT/gpu.txt" | tail -1
for k in per-pixel persistent; do
  echo "== tests, $k kernel"
  (cd build-gpu && CUTAWAY_KERNEL=$k CUTAWAY_REQUIRE_DATA=1 timeout 120 ./tests/cutaway_tests --gtest_brief=1 \
    --gtest_filter='*Cuda*:*UniformBox*' 2>&1 | tail -3)
done
for k in per-pixel persistent; do
  echo "== bench, $k kernel"
  CUTAWAY_KERNEL=$k timeout 150 ./build-gpu/tools/cutaway-bench --backends cuda --size 1024x1024 --views 16 \
    --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities ${QUALITIES:-interactive,standard,high} --repeat 10 \
    --json "$OUT/bench-$k.json" --plot "$OUT/tradeoff-$k.svg" 2>&1 | grep -E "cuda|texture"
done
if [ -n "${PROFILE:-}" ] && command -v ncu >/dev/null; then
  timeout 120 ncu --kernel-name regex:raycast --launch-skip 20 --launch-count 1 --section WarpStateStats \
    --section Occupancy --section SpeedOfLight \
    ./build-gpu/tools/cutaway-bench --backends cuda --size 1024x1024 --views 1 \
    --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities standard --repeat 30 >"$OUT/ncu.txt" 2>&1
  grep -E "Stall|Warp Cycles|Occupancy|Duration|Throughput|Active Threads|Eligible" "$OUT/ncu.txt" | head -30
fi
