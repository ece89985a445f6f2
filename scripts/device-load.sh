#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# On the GPU machine, after scripts/device-check.sh build: how many sessions one GPU sustains at
# 30 fps each with p99 command-to-frame latency at most 16 ms (1024x1024 `standard`,
# ch2better.nii.gz, orbit steps at 30 commands/s per session). Results in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
port=$((19080 + RANDOM % 1000))
./build-gpu/tools/cutaway-server --port "$port" --backend cuda --max-sessions 256 --data /usr/share/mricron/templates \
  >"$OUT/server-load.log" 2>&1 &
pid=$!
for _ in $(seq 100); do (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break; sleep 0.1; done
timeout 400 ./build-gpu/tools/cutaway-load --url "127.0.0.1:$port" --capacity --from "${FROM:-1}" --sessions "${SESSIONS:-64}" --ramp "${RAMP:-2}" --warmup 1 \
  --duration "${DURATION:-5}" --rate 30 --size 1024x1024 --quality standard --volume ch2better.nii.gz --script orbit \
  --slo-p99-ms 16 --min-fps 27 --json "$OUT/load-capacity.json" 2>&1 | grep -E "^==|all|capacity|first error"
(exec 3<>"/dev/tcp/127.0.0.1/$port"; printf 'GET /metrics HTTP/1.0\r\n\r\n' >&3; cat <&3) | grep -E "^cutaway_(gpu|frames_stale|jpeg)"
kill -TERM "$pid"; wait "$pid"
