#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs what is missing, builds (with CUDA where a toolkit is found, and once without), and runs
# every test. GPU tests skip, saying so, where no GPU is present.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh test
export CUTAWAY_REQUIRE_DATA=1
echo "== build (default configuration)"
scripts/build.sh
echo "== build without CUDA"
CUTAWAY_BUILD_DIR=build-nocuda scripts/build.sh -DCUTAWAY_WITH_CUDA=OFF
echo "== tests without CUDA"
(cd build-nocuda && ctest --output-on-failure -j2 --timeout 600)
echo "== tests (default configuration)"
(cd build && ctest --output-on-failure -j2 --timeout 600)
