#!/usr/bin/env bash
# Builds the benchmark with several kernel launch shapes and times each (device experiments).
set -uo pipefail
cd "$(dirname "$0")/.."
mkdir -p /usr/share/mricron/templates && cp .devdata/mricron/* /usr/share/mricron/templates/
for v in ${VARIANTS:-"16 8 4" "8 8 8" "16 8 8"}; do
  set -- $v
  d=build-v$1x$2x$3
  cmake -S . -B $d -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 -DCUTAWAY_BUILD_TESTS=OFF \
    -DCMAKE_CUDA_FLAGS="-DCUTAWAY_BLOCK_X=$1 -DCUTAWAY_BLOCK_Y=$2 -DCUTAWAY_BATCH=$3" >/dev/null 2>&1
  cmake --build $d -j16 --target cutaway-bench >/dev/null 2>&1 || { echo "build $v failed"; continue; }
  echo "== block $1x$2 batch $3"
  $d/tools/cutaway-bench --backends cuda --size 1024x1024 --views 16 --volumes /usr/share/mricron/templates/ch2better.nii.gz \
    --qualities standard,interactive --repeat 10 2>&1 | grep -E "cuda |texture"
done
