#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# GPU check on the device machine, most important first (a short lease still returns the top):
# build for sm_90, GPU tests, the 1024^2 orbit benchmark with each kernel, the tests under the
# persistent kernel, and (PROFILE=1) one Nsight Compute profile. Everything is kept in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
bash scripts/device-check.sh build >/dev/null 2>&1 || { tail -20 "$OUT/build.log"; exit 1; }
head -2 "$OUT/gpu.txt" | tail -1
tests() {  # kernel
  echo "== tests, $1 kernel"
  (cd build-gpu && CUTAWAY_KERNEL=$1 CUTAWAY_REQUIRE_DATA=1 CUTAWAY_REQUIRE_NVJPEG=1 timeout 120 ./tests/cutaway_tests --gtest_brief=1 \
    --gtest_filter='*Cuda*:*UniformBox*:*PartsRender*' 2>&1 | tail -3) | tee -a "$OUT/summary.txt"
}
bench() {  # kernel qualities
  echo "== bench, $1 kernel"
  CUTAWAY_KERNEL=$1 timeout 150 ./build-gpu/tools/cutaway-bench --backend cuda --size 1024x1024 --views 16 \
    --volume /usr/share/mricron/templates/ch2better.nii.gz --quality "$2" --repeat 10 \
    --json "$OUT/bench-$1.json" --plot "$OUT/tradeoff-$1.svg" 2>&1 | grep -E "cuda|texture" | tee -a "$OUT/summary.txt"
}
tests per-pixel
bench per-pixel interactive,standard,high
echo "== bench --parts, per-pixel kernel"
timeout 200 ./build-gpu/tools/cutaway-bench --parts --backend cuda --size 1024x1024 --views 16 --json "$OUT/bench-parts.json" 2>&1 \
  | tee -a "$OUT/summary.txt" | tail -16
bench persistent interactive,standard
tests persistent
if [ -n "${PROFILE:-}" ] && command -v ncu >/dev/null; then
  timeout 100 ncu --kernel-name regex:raycast --launch-skip 20 --launch-count 1 --section WarpStateStats \
    --section Occupancy --section SpeedOfLight \
    ./build-gpu/tools/cutaway-bench --backend cuda --size 1024x1024 --views 1 \
    --volume /usr/share/mricron/templates/ch2better.nii.gz --quality standard --repeat 30 >"$OUT/ncu.txt" 2>&1
  grep -E "Stall|Warp Cycles|Occupancy|Duration|Throughput|Active Threads|Eligible" "$OUT/ncu.txt" | head -30
fi
