#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs what is missing, builds (with CUDA where a toolkit is found, once without, once with
# ASan and UBSan), and runs every test in each; then the concurrency tests under TSan and the
# fuzzers for a bounded time. GPU tests skip, saying so, where no GPU is present.
set -euo pipefail
cd "$(dirname "$0")/.."
# Each step's line carries the time since the start (the whole run must stay under an hour on 2 cores).
step() { printf '== [%d:%02d] %s\n' $((SECONDS / 60)) $((SECONDS % 60)) "$*"; }
SECONDS=0
scripts/deps.sh test
export CUTAWAY_REQUIRE_DATA=1
export CUTAWAY_REQUIRE_DICOM=1  # the DICOM tests fail, not skip, without GDCM or their fixtures
# The Kubernetes check needs kubectl to render the overlays; Debian has none recent enough, so it
# runs (and must pass) where one is installed and skips, saying so, elsewhere.
if command -v kubectl >/dev/null; then export CUTAWAY_REQUIRE_KUBECTL=1; else step "no kubectl: the Kubernetes check will skip"; fi
step "build (default configuration)"
scripts/build.sh
step "web client: build and unit tests"
scripts/web-build.sh
(cd web-client && npm test --silent)
step "web client in Chromium against the server (CPU backend)"
CUTAWAY_E2E_OUT="$PWD/out/e2e" node web-client/e2e/e2e.mjs build/tools/cutaway-server 2>&1 | grep -v '^\[server\] \[20'
step "web client: every control shows the scene; window/level; the atlas's names (Chromium)"
CUTAWAY_E2E_OUT="$PWD/out/e2e" node web-client/e2e/controls.mjs build/tools/cutaway-server 2>&1 | grep -v '^\[server\] \[20'
step "web client: layout at 1280x800, 800x600 and 390x844 (Chromium)"
CUTAWAY_E2E_OUT="$PWD/out/e2e" node web-client/e2e/layout.mjs build/tools/cutaway-server 2>&1 | grep -v '^\[server\] \[20'
step "browser monkey (${CUTAWAY_MONKEY_SECONDS:-45} s, seed 20; docs/RELIABILITY.md has the 5-minute runs)"
CUTAWAY_E2E_OUT="$PWD/out/e2e" node web-client/e2e/monkey.mjs build/tools/cutaway-server "${CUTAWAY_MONKEY_SECONDS:-45}" 20 2>&1 |
  grep -v '^\[server\] \[20'
step "build without CUDA"
CUTAWAY_BUILD_DIR=build-nocuda scripts/build.sh -DCUTAWAY_WITH_CUDA=OFF
step "tests without CUDA"
(cd build-nocuda && ctest --output-on-failure -j2 --timeout 600)
step "tests (default configuration)"
(cd build && ctest --output-on-failure -j2 --timeout 600)
# Address and undefined-behaviour sanitizers over the CPU suite (no CUDA: the sanitizers do not
# see into device code; compute-sanitizer covers that on a GPU machine).
step "build with ASan and UBSan"
CUTAWAY_BUILD_DIR=build-asan scripts/build.sh -DCUTAWAY_WITH_CUDA=OFF -DCUTAWAY_SANITIZE=address,undefined \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo
step "tests under ASan and UBSan"
(cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
  ctest --output-on-failure -j2 --timeout 900)
# ThreadSanitizer over the server's concurrency: sessions, the catalog's shared loads, the
# render and network threads, drain, the thread pool and work queue.
step "build with TSan (the concurrency tests)"
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCUTAWAY_WITH_CUDA=OFF -DCUTAWAY_SANITIZE=thread \
  >build-tsan.configure.log 2>&1 || { cat build-tsan.configure.log; exit 1; }
cmake --build build-tsan -j"$(nproc)" --target cutaway_tests
step "concurrency tests under TSan"
TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 build-tsan/tests/cutaway_tests --gtest_brief=1 \
  --gtest_filter='Server*:Catalog*:Session*:Scheduler*:Isolation*:ThreadPool*:WorkQueue*' 2>&1 | grep -v '^\[20'
# libFuzzer (clang): every target for a bounded time from the packaged seed files, after the
# committed regression inputs (tests/fuzz/regressions).
step "fuzzers (${CUTAWAY_FUZZ_SECONDS:-12} s each)"
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCUTAWAY_WITH_CUDA=OFF \
  -DCUTAWAY_BUILD_TESTS=OFF -DCUTAWAY_FUZZ=ON >build-fuzz.configure.log 2>&1 || { cat build-fuzz.configure.log; exit 1; }
cmake --build build-fuzz -j"$(nproc)"
tests/fuzz/run.sh build-fuzz "${CUTAWAY_FUZZ_SECONDS:-12}" out/fuzz
step "every test passed"
