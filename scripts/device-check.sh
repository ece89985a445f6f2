#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs on the GPU machine (the device tool): builds for sm_90, runs every test with the GPU, then
# the benchmarks. Real data travels in .devdata/ (copied from the Debian packages here) and is put
# where the tests expect it. Results land in $OUT. TARGETS (space-separated) builds only those.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT" /usr/share/mricron/templates /usr/share/doc/insighttoolkit5-examples/examples/Data \
  /usr/lib/python3/dist-packages/nibabel/tests/data
cp .devdata/mricron/* /usr/share/mricron/templates/ 2>/dev/null
cp .devdata/itk/* /usr/share/doc/insighttoolkit5-examples/examples/Data/ 2>/dev/null
cp .devdata/nibabel/* /usr/lib/python3/dist-packages/nibabel/tests/data/ 2>/dev/null
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.mem --format=csv | tee "$OUT/gpu.txt"
stage=${1:-all}
cmake -S . -B build-gpu -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 >"$OUT/configure.log" 2>&1 || { tail -40 "$OUT/configure.log"; exit 1; }
grep Cutaway "$OUT/configure.log"
cmake --build build-gpu -j16 ${TARGETS:+--target $TARGETS} >"$OUT/build.log" 2>&1 || { grep -E "error|Error" "$OUT/build.log" | head -40; exit 1; }
echo "build ok"
if [ "$stage" = all ] || [ "$stage" = test ]; then
  (cd build-gpu && CUTAWAY_REQUIRE_DATA=1 ./tests/cutaway_tests --gtest_brief=1 2>&1 | tee "$OUT/tests.txt" | tail -40)
fi
if [ "$stage" = all ] || [ "$stage" = bench ]; then
  ./build-gpu/tools/cutaway-bench --backend cuda --size 1024x1024 --views 16 \
    --volume /usr/share/mricron/templates/ch2better.nii.gz,phantom:256,phantom:512 \
    --json "$OUT/bench-gpu-1024.json" --plot "$OUT/tradeoff-gpu-1024.svg" 2>&1 | tee "$OUT/bench-gpu-1024.txt"
  ./build-gpu/tools/cutaway-bench --quick --backend cuda --json "$OUT/bench-gpu-quick.json" 2>&1 | tee "$OUT/bench-gpu-quick.txt"
fi
