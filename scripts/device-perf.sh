#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# GPU performance check on the device machine: build, GPU tests, the 1024^2 orbit benchmark, and
# one Nsight Compute profile of the standard-quality kernel. Output under $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
bash scripts/device-check.sh build >/dev/null 2>&1 || { tail -20 "$OUT/build.log"; exit 1; }
(cd build-gpu && ./tests/cutaway_tests --gtest_brief=1 --gtest_filter='*Cuda*:*UniformBox*' 2>&1 | tail -4)
./build-gpu/tools/cutaway-bench --backends cuda --size 1024x1024 --views 16 \
  --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities ${QUALITIES:-interactive,standard,high} --repeat 10 \
  --json "$OUT/bench.json" 2>&1 | grep -E "cuda |texture"
if [ -n "${PROFILE:-}" ] && command -v ncu >/dev/null; then
  ncu --kernel-name regex:raycast_kernel --launch-skip 30 --launch-count 1 --section WarpStateStats \
    --section Occupancy --section SpeedOfLight --section LaunchStats \
    ./build-gpu/tools/cutaway-bench --backends cuda --size 1024x1024 --views 1 \
    --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities standard --repeat 40 >"$OUT/ncu.txt" 2>&1
  grep -E "Stall|Warp Cycles|Achieved Occupancy|Theoretical Occupancy|Registers|Duration|Throughput|Issued Ipc|Eligible" "$OUT/ncu.txt" | head -40
fi
if [ -n "${VARIANT_FLAGS:-}" ]; then
  cmake -S . -B build-var -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 -DCUTAWAY_BUILD_TESTS=OFF \
    -DCMAKE_CUDA_FLAGS="$VARIANT_FLAGS" >/dev/null 2>&1 && cmake --build build-var -j16 --target cutaway-bench >/dev/null 2>&1
  echo "== variant $VARIANT_FLAGS"
  ./build-var/tools/cutaway-bench --backends cuda --size 1024x1024 --views 16 \
    --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities standard --repeat 10 2>&1 | grep -E "cuda "
fi
