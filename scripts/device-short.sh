#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The shortest useful GPU check (for a lease with little time left): build, GPU tests, the
# standard-quality orbit benchmark with each kernel.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT" /usr/share/mricron/templates && cp .devdata/mricron/* /usr/share/mricron/templates/
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
cmake -S . -B build-gpu -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 >"$OUT/configure.log" 2>&1
cmake --build build-gpu -j16 --target cutaway-bench cutaway_tests >"$OUT/build.log" 2>&1 || { grep -E "error" "$OUT/build.log" | head; exit 1; }
for k in per-pixel persistent; do
  echo "== $k"
  CUTAWAY_KERNEL=$k timeout 60 ./build-gpu/tests/cutaway_tests --gtest_brief=1 --gtest_filter='*Cuda*' 2>&1 | tail -2
  CUTAWAY_KERNEL=$k timeout 60 ./build-gpu/tools/cutaway-bench --backends cuda --size 1024x1024 --views 16 \
    --volumes /usr/share/mricron/templates/ch2better.nii.gz --qualities standard,interactive --repeat 10 \
    --json "$OUT/bench-$k.json" --plot "$OUT/tradeoff-$k.svg" 2>&1 | grep -E "cuda|texture"
done
