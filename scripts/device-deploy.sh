#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# On the GPU machine (the device tool, carrying .devdata and .devbin): the image's install tree
# (.devbin/stage, made here by deploy/container/stage.sh from a CUDA build) as the container runs
# it, then capacity searches for docs/DEPLOY.md's capacity model. Results in $OUT.
#   STAGES="tests smoke capacity" CONFIGS="1024x1024:standard 512x512:standard" bash scripts/device-deploy.sh
# Stages: build (here, then stage: .devbin need not travel), tests, smoke, capacity, sanitize (compute-sanitizer over the CUDA tests), sanitize-server
# (over the server under load), soak, fuzz (long libFuzzer runs on the spare cores, beside the rest),
# bench (cutaway-bench's classification table with progressive stills, BENCH_VIEWS views at
# 1024x1024), kernels (the kernel variants against each other, CUTAWAY_KERNEL), profile (Nsight
# Compute over one post and one pre-integrated CT-AAA frame), sass (the unshaded kernels' SASS and
# per-instruction executed counts), ab (this build against another tree's, alternating).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
T=$PWD/.devbin/stage/opt/cutaway
mkdir -p "$OUT" /usr/share/mricron/templates "$T/share/cutaway/data" /usr/share/doc/insighttoolkit5-examples/examples/Data \
  /usr/lib/python3/dist-packages/nibabel/tests/data
cp .devdata/mricron/* /usr/share/mricron/templates/
cp .devdata/itk/* /usr/share/doc/insighttoolkit5-examples/examples/Data/ 2>/dev/null
cp .devdata/nibabel/* /usr/lib/python3/dist-packages/nibabel/tests/data/ 2>/dev/null
cp .devdata/mricron/ch2better.nii.gz .devdata/mricron/aal.nii.gz "$T/share/cutaway/data/"
[ -e /work/main ] || { mkdir -p /work && ln -s "$PWD" /work/main; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
stages=${STAGES:-tests smoke capacity}
if [[ " $stages " == *" fuzz "* ]]; then
  # Long fuzz runs on the CPU cores the other stages leave (FUZZ_CPUS), in the background while
  # they run, at the lowest priority (the build goes first): .devfuzz holds the -DCUTAWAY_FUZZ=ON
  # binaries (tests/fuzz/), the corpora made here (FUZZ_CORPUS) and in lib/ the libraries they
  # need that the image lacks (GDCM's).
  echo "== fuzz (background, CPUs ${FUZZ_CPUS:-6-15}): ${FUZZ_TARGETS:-nrrd dat}, ${FUZZ_RUNS:-10000000} runs each, ${FUZZ_JOBS:-10} jobs"
  (FUZZ_MAX_LEN=${FUZZ_MAX_LEN:-65536} FUZZ_CORPUS=$PWD/${FUZZ_DIR:-.devfuzz}/corpus FUZZ_JOBS=${FUZZ_JOBS:-10} FUZZ_RUNS=${FUZZ_RUNS:-10000000} FUZZ_TARGETS="${FUZZ_TARGETS:-nrrd dat}" \
    LD_LIBRARY_PATH=$PWD/${FUZZ_DIR:-.devfuzz}/lib:$T/lib taskset -c "${FUZZ_CPUS:-6-15}" nice -n 19 bash tests/fuzz/run.sh "${FUZZ_DIR:-.devfuzz}" "${FUZZ_SECONDS:-250}" "$OUT/fuzz" \
    >"$OUT/fuzz.txt" 2>&1; echo "fuzz exit $?" >>"$OUT/fuzz.txt") &
  fuzz_pid=$!
fi
# The ab stage's reference build (cutaway-bench of REF_SRC in build-ref), beside this tree's when
# both are built in one call.
build_ref() {
  local start=$(date +%s)
  cmake -S "${REF_SRC:-build-ref-src}" -B build-ref -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 >"$OUT/configure-ref.log" 2>&1 &&
    cmake --build build-ref -j"$(nproc)" --target cutaway-bench >"$OUT/build-ref.log" 2>&1
  echo "reference built: exit $? in $(($(date +%s) - start)) s"
}
if [[ " $stages " == *" ab "* && " $stages " == *" build "* ]]; then
  build_ref &
  ref_pid=$!
fi
if [[ " $stages " == *" build "* ]]; then
  # Build here (sm_90, the image's compilers and libraries, nvJPEG), and stage the tree as the
  # container holds it: .devbin then need not travel. The web client travels built
  # (web-client/public/js: no npm here).
  echo "== build (Release, sm_90) and stage"
  start=$(date +%s)
  cmake -S . -B build-dev -DCMAKE_BUILD_TYPE=Release -DCMAKE_CUDA_ARCHITECTURES=90 >"$OUT/configure.log" 2>&1 || { tail -30 "$OUT/configure.log"; exit 1; }
  grep "Cutaway:" "$OUT/configure.log"
  # BUILD_TARGETS (e.g. cutaway-bench): only those, unstaged (for the bench, kernels, profile and
  # sass stages, which run from build-dev).
  cmake --build build-dev -j"$(nproc)" ${BUILD_TARGETS:+--target $BUILD_TARGETS} >"$OUT/build.log" 2>&1 || { grep -E "error" "$OUT/build.log" | head -30; exit 1; }
  [ -n "${BUILD_TARGETS:-}" ] || { deploy/container/stage.sh build-dev "$T" && mkdir -p .devbin/bin && cp build-dev/tests/cutaway_tests .devbin/bin/; } || exit 1
  cp .devdata/mricron/ch2better.nii.gz .devdata/mricron/aal.nii.gz "$T/share/cutaway/data/"
  echo "built and staged in $(($(date +%s) - start)) s"
fi
port=$((20080 + RANDOM % 1000))
metrics() { (exec 3<>"/dev/tcp/127.0.0.1/$1"; printf 'GET %s HTTP/1.0\r\n\r\n' "${2:-/metrics}" >&3; cat <&3); }

# The kernels and ab stages' run of one build's cutaway-bench: BIN VOLUME TF OUT (OUT.txt, OUT.json),
# 1024x1024, BENCH_VIEWS views, KERNEL_QUALITIES, both classifications (AB_CLASSIFICATIONS).
kernel_bench() {
  LD_LIBRARY_PATH=$T/lib timeout 120 taskset -c "$gpu_cpus" "$1" --backend cuda --size 1024x1024 --views "${BENCH_VIEWS:-16}" \
    --volume "$2" --tf "$3" --quality "${KERNEL_QUALITIES:-interactive,standard}" \
    --classification "${AB_CLASSIFICATIONS:-post,pre-integrated}" --json "$4.json" >"$4.txt" 2>&1
}

# The GPU stages keep to the cores the fuzzers leave.
gpu_cpus=${GPU_CPUS:-0-5}
[[ " $stages " == *" fuzz "* ]] || gpu_cpus=0-$(($(nproc) - 1))

if [[ " $stages " == *" tests "* ]]; then
  echo "== GPU tests (CUDA, nvJPEG, server)"
  # Every test's line in the file (a timeout leaves no summary: the counts below still tell).
  LD_LIBRARY_PATH=$T/lib CUTAWAY_REQUIRE_DATA=1 CUTAWAY_REQUIRE_NVJPEG=${REQUIRE_NVJPEG:-1} timeout "${TESTS_TIMEOUT:-300}" taskset -c "$gpu_cpus" .devbin/bin/cutaway_tests \
    --gtest_filter="${TESTS_FILTER:-*Cuda*:*Gpu*:*GPU*:Server*:Scheduler*:Isolation*:Routes*}" >"$OUT/tests.txt" 2>&1
  echo "tests exit $?: $(grep -c '^\[       OK \]' "$OUT/tests.txt") passed, $(grep -c '^\[  FAILED  \] [A-Za-z]' "$OUT/tests.txt") failed, $(grep -c '^\[  SKIPPED \]' "$OUT/tests.txt") skipped; last: $(grep '^\[ RUN' "$OUT/tests.txt" | tail -1)"
  grep -E "^\[  FAILED  \]|^\[  PASSED  \]|tests? from .* ran" "$OUT/tests.txt" | tail -12
fi

if [[ " $stages " == *" smoke "* ]]; then
  echo "== the staged tree as the image runs it: user 10001, an empty environment, the image's config"
  chmod -R a+rX .devbin; chmod a+x "$PWD" "$(dirname "$PWD")" 2>/dev/null
  setpriv --reuid=10001 --regid=10001 --clear-groups env -i TMPDIR=/tmp "$T/bin/cutaway-server" \
    --config "$T/share/cutaway/cutaway.json" --port "$port" --bind 127.0.0.1 >"$OUT/smoke-server.log" 2>&1 &
  pid=$!
  for _ in $(seq 100); do (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break; sleep 0.1; done
  echo "healthz: $(metrics $port /healthz | head -1)"
  env -i "$T/bin/cutaway-load" --url "127.0.0.1:$port" --sessions 8 --duration 4 --rate 30 --size 1024x1024 --quality standard \
    --volume ch2better.nii.gz --script orbit --json "$OUT/smoke-load.json" 2>&1 | grep -E "all|error" | head -5
  metrics $port | grep -E "^cutaway_(jpeg|sessions_max|frames_total)"
  ps -o user=,uid=,cmd= -p "$pid" | cut -c1-80
  kill -TERM "$pid"; wait "$pid"; echo "server exit $?"
  grep -E "backend|nvJPEG|JPEG|drained" "$OUT/smoke-server.log" | cut -c1-200 | head -8
fi

if [[ " $stages " == *" capacity "* ]]; then
  for cfg in ${CONFIGS:-1024x1024:standard}; do
    size=${cfg%%:*}; quality=${cfg##*:}
    from=${FROM:-8}
    echo "== capacity at $size $quality (default server: nvJPEG, 4 render threads) ${SERVER_ARGS:-}"
    # SERVER_ARGS: more flags (--render-threads 8), LOAD_ARGS cutaway-load's (--phase together);
    # TAG names the outputs of such a run.
    "$T/bin/cutaway-server" --port "$port" --backend cuda --max-sessions 512 --max-connections-per-ip 0 --data /usr/share/mricron/templates \
      ${SERVER_ARGS:-} >"$OUT/server-$size-$quality${TAG:-}.log" 2>&1 &
    pid=$!
    for _ in $(seq 100); do (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break; sleep 0.1; done
    timeout "${LOAD_TIMEOUT:-170}" "$T/bin/cutaway-load" --url "127.0.0.1:$port" --capacity --from "$from" --sessions "${SESSIONS:-256}" \
      --ramp 2 --warmup 1 --duration "${DURATION:-4}" --rate 30 --size "$size" --quality "$quality" --volume ch2better.nii.gz \
      --script orbit --slo-p99-ms 16 --min-fps 27 ${LOAD_ARGS:-} --json "$OUT/capacity-$size-$quality${TAG:-}.json" 2>&1 | grep -E "^==|all|capacity"
    metrics $port | grep -E "^cutaway_(gpu_memory_used|jpeg_gpu|render_polled_picks|render_(pick|take)_seconds_(sum|count))"
    kill -TERM "$pid"; kill -TERM "$pid"; wait "$pid"
    port=$((port + 1))
  done
fi

if [[ " $stages " == *" sanitize "* ]]; then
  # Output to files in $OUT (a pipe would wait for a sanitized test that outlives its timeout, and
  # lose everything when the call's own limit hits), then a summary.
  CS=$(command -v compute-sanitizer || echo /usr/local/cuda/bin/compute-sanitizer)
  for run in "memcheck:${MEMCHECK_FILTER:-Cuda.*:CudaParts.*:CudaJpeg.*:Grid/CudaAgreesWithCpu.*}" \
             "racecheck:${RACECHECK_FILTER:-Cuda.*:CudaParts.*:CudaJpeg.*}"; do
    tool=${run%%:*}; filter=${run#*:}
    LD_LIBRARY_PATH=$T/lib CUTAWAY_REQUIRE_DATA=1 timeout -s KILL "${SANITIZE_TIMEOUT:-240}" "$CS" --tool "$tool" --error-exitcode 9 \
      .devbin/bin/cutaway_tests --gtest_brief=1 --gtest_filter="$filter" >"$OUT/$tool.txt" 2>&1
    echo "$tool exit $?: $(grep -E "tests from .* ran|PASSED|FAILED|SUMMARY" "$OUT/$tool.txt" | tr '\n' ' ')"
  done
fi

if [[ " $stages " == *" sanitize-server "* ]]; then
  # compute-sanitizer over the whole server (CUDA backend, render threads, nvJPEG) while
  # cutaway-load drives 4 sessions; SIGTERM to the server itself (not the sanitizer) ends it.
  CS=$(command -v compute-sanitizer || echo /usr/local/cuda/bin/compute-sanitizer)
  for tool in ${SANITIZE_TOOLS:-memcheck racecheck}; do
    sport=$((port + 500))
    taskset -c "$gpu_cpus" timeout -s KILL "${SANITIZE_TIMEOUT:-200}" "$CS" --tool "$tool" --error-exitcode 9 "$T/bin/cutaway-server" \
      --port "$sport" --backend cuda --max-connections-per-ip 0 --drain-timeout-s 2 --data /usr/share/mricron/templates >"$OUT/server-$tool.txt" 2>&1 &
    spid=$!
    for _ in $(seq 600); do (exec 3<>"/dev/tcp/127.0.0.1/$sport") 2>/dev/null && break; sleep 0.1; done
    taskset -c "$gpu_cpus" "$T/bin/cutaway-load" --url "127.0.0.1:$sport" --sessions 4 --duration "${SANITIZE_LOAD_SECONDS:-20}" --rate 10 \
      --size 512x512 --quality standard --volume ch2better.nii.gz --script orbit --json "$OUT/sanitize-$tool-load.json" \
      >"$OUT/sanitize-$tool-load.txt" 2>&1
    pkill -TERM -x cutaway-server; sleep 1; pkill -TERM -x cutaway-server
    wait "$spid"; code=$?
    echo "server under $tool: exit $code; $(grep -E "SUMMARY" "$OUT/server-$tool.txt" | tr '\n' ' ')"
    grep -E "^all|frames" "$OUT/sanitize-$tool-load.txt" | head -3
  done
fi

if [[ " $stages " == *" soak "* ]]; then
  echo "== soak: ${SOAK_SECONDS:-300} s, ${SOAK_SESSIONS:-32} sessions, 1024x1024 standard, CUDA"
  (cd tests && taskset -c "$gpu_cpus" python3 soak.py "$T/bin/cutaway-server" "$T/bin/cutaway-load" --backend cuda --seconds "${SOAK_SECONDS:-300}" \
    --round 15 --sessions "${SOAK_SESSIONS:-32}" --size 1024x1024 --quality standard --volume ch2better.nii.gz \
    --data /usr/share/mricron/templates --json "$OUT/soak.json") >"$OUT/soak.txt" 2>&1
  tail -12 "$OUT/soak.txt"
fi

if [[ " $stages " == *" bench "* ]]; then
  # Without reference in the qualities by default: 16 views x 20 repeats of its 50-120 ms frames
  # outlast a call (the reference images themselves are rendered either way).
  echo "== bench: CUDA, 1024x1024, ${BENCH_VIEWS:-16} views, post and pre-integrated, progressive stills"
  LD_LIBRARY_PATH=$T/lib timeout "${BENCH_TIMEOUT:-300}" taskset -c "$gpu_cpus" build-dev/tools/cutaway-bench --backend cuda --size 1024x1024 \
    --views "${BENCH_VIEWS:-16}" --quality "${BENCH_QUALITIES:-interactive,standard,high}" --classification post,pre-integrated \
    --progressive "$OUT/progressive.json" \
    --json "$OUT/bench.json" --plot "$OUT/bench.svg" >"$OUT/bench.txt" 2>&1
  echo "bench exit $?"; tail -60 "$OUT/bench.txt"
fi

if [[ " $stages " == *" kernels "* ]]; then
  # The kernel variants against each other in one build (CUTAWAY_KERNEL, raycast_kernels.cuh):
  # the default (unshaded composite frames on kernels of their own, the common one at 64
  # registers) and "general" (every frame on the kernels that test shading and mode at run time);
  # MR-Default and CT-AAA, both classifications.
  for kind in ${KERNEL_KINDS:-default general}; do
    for vol in "ch2better.nii.gz MR-Default" "phantom:256 CT-AAA"; do
      set -- $vol
      echo "== kernels: CUTAWAY_KERNEL=$kind $1 $2"
      CUTAWAY_KERNEL=$([ "$kind" = default ] || echo "$kind") kernel_bench build-dev/tools/cutaway-bench "$1" "$2" "$OUT/kernels-$kind-$2"
      echo "exit $?"; grep -E "^cuda " "$OUT/kernels-$kind-${2}.txt" | head -8
    done
  done
fi

if [[ " $stages " == *" ab "* ]]; then
  # Two builds timed in one call, alternating, so that a difference is the code's and not the
  # machine's: this tree's build-dev against REF_SRC (a source tree carried beside, e.g.
  # `git archive REV | tar x -C build-ref-src`), built here into build-ref (cutaway-bench only).
  # AB_ROUNDS rounds of both, each the kernels stage's runs at KERNEL_QUALITIES.
  echo "== ab: this tree against ${REF_SRC:-build-ref-src} ($(cat "${REF_SRC:-build-ref-src}/REV" 2>/dev/null))"
  [ -z "${ref_pid:-}" ] || wait "$ref_pid"
  [ -x build-ref/tools/cutaway-bench ] || build_ref
  [ -x build-ref/tools/cutaway-bench ] || { grep -E "error" "$OUT/build-ref.log" | head -20; exit 1; }
  for round in $(seq "${AB_ROUNDS:-2}"); do
    for side in dev ref; do
      for vol in "ch2better.nii.gz MR-Default" "phantom:256 CT-AAA"; do
        set -- $vol
        f="$OUT/ab-$side-$2-$round"
        kernel_bench build-$side/tools/cutaway-bench "$1" "$2" "$f"
        echo "round $round $side $2 exit $?"; grep -E "^cuda " "$f.txt" | head -8
      done
    done
  done
fi

if [[ " $stages " == *" profile "* ]]; then
  # One frame each of the post and the pre-integrated float kernel (hardware sampler, one group,
  # no labels, unshaded composite: variants 5 and 6), phantom:256 under CT-AAA at standard.
  NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
  for cls in ${PROFILE_VARIANTS:-post:5 pre-integrated:6}; do
    name=${cls%%:*}; k=${cls##*:}
    LD_LIBRARY_PATH=$T/lib timeout 120 "$NCU" --clock-control none --kernel-name-base demangled \
      --kernel-name "regex:raycast_kernel<\\(int\\)1, \\(bool\\)0, \\(int\\)$k, float, cutaway::gpu::HwSampler>" --launch-skip 2 --launch-count 1 \
      --section SpeedOfLight --section WarpStateStats --section SchedulerStats --section LaunchStats --section Occupancy \
      --section InstructionStats build-dev/tools/cutaway-bench --backend cuda --size 1024x1024 --views 1 --repeat 4 \
      --volume phantom:256 --tf CT-AAA --quality standard --classification "$name" >"$OUT/ncu-$name-$k.txt" 2>&1
    echo "ncu $name (variant $k) exit $?"; grep -E "Duration|Registers|Executed Ipc A|Issue Slots Busy|Achieved Occupancy|Avg. Active Threads|Warp Cycles Per Issued|Stall|Executed Instructions  " "$OUT/ncu-$name-$k.txt" | head -24
  done
fi

if [[ " $stages " == *" sass "* ]]; then
  # The unshaded composite kernels' machine code (instance 9: one group, no labels, post and
  # pre-integrated; this machine has cuobjdump, the CPU machine none), and one pre-integrated
  # frame under Nsight Compute's source counters: executed instructions per SASS line, to count
  # the loop's instructions per segment.
  obj=$(find build-dev -name 'raycast_instance_9.cu.o' | head -1)
  for k in 5 6; do
    cuobjdump --dump-sass --function "_ZN7cutaway3gpu14raycast_kernelILi1ELb0ELi${k}EfNS0_9HwSamplerEEEvNS_11FrameParamsIT2_EET3_P6uchar4PfPy" \
      "$obj" >"$OUT/sass-variant-$k.txt" 2>&1
    echo "sass variant $k: exit $?, $(grep -c '/\*[0-9a-f]*\*/' "$OUT/sass-variant-$k.txt") instructions"
  done
  NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
  for cls in ${SASS_VARIANTS:-pre-integrated:6 post:5}; do
    name=${cls%%:*}; k=${cls##*:}
    args=(--clock-control none --kernel-name-base demangled
      --kernel-name "regex:raycast_kernel<\\(int\\)1, \\(bool\\)0, \\(int\\)$k, float, cutaway::gpu::HwSampler>" --launch-skip 2 --launch-count 1)
    bench=(build-dev/tools/cutaway-bench --backend cuda --size 1024x1024 --views 1 --repeat 4 --volume phantom:256 --tf CT-AAA
      --quality standard --classification "$name")
    LD_LIBRARY_PATH=$T/lib timeout 150 "$NCU" "${args[@]}" --section SourceCounters --section InstructionStats --print-details all \
      "${bench[@]}" >"$OUT/ncu-source-$name.txt" 2>&1
    echo "ncu source counters $name: exit $?"
    # SASS lines with the CUDA source lines they came from (-lineinfo); SASS alone where this ncu
    # cannot interleave them.
    for src in cuda,sass sass; do
      LD_LIBRARY_PATH=$T/lib timeout 150 "$NCU" "${args[@]}" --section SourceCounters --page source --print-source "$src" --csv \
        "${bench[@]}" >"$OUT/ncu-sass-$name.csv" 2>&1 && break
    done
    echo "ncu per-instruction $name ($src): $(wc -l <"$OUT/ncu-sass-$name.csv") lines"
    python3 scripts/ncu-lines.py "$OUT/ncu-sass-$name.csv" 60 >"$OUT/ncu-lines-$name.txt" 2>&1 && head -12 "$OUT/ncu-lines-$name.txt"
  done
fi

if [ -n "${fuzz_pid:-}" ]; then
  wait "$fuzz_pid"
  cat "$OUT/fuzz.txt"
fi
