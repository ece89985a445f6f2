#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# On the GPU machine, after scripts/device-check.sh build: command-to-frame-sent latency of one
# session of cutaway-server with the CUDA backend, 1024x1024 `standard`, ch2better.nii.gz, with
# frames encoded on the GPU (nvJPEG) and on the CPU (libjpeg-turbo). Results in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/out}
for jpeg in gpu cpu; do
  port=$((18080 + RANDOM % 1000))
  ./build-gpu/tools/cutaway-server --port "$port" --backend cuda --jpeg "$jpeg" \
    --data /usr/share/mricron/templates >"$OUT/server-$jpeg.log" 2>&1 &
  pid=$!
  for _ in $(seq 100); do (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break; sleep 0.1; done
  echo "== latency, jpeg on the $jpeg"
  timeout 120 ./build-gpu/tools/cutaway-latency --url "127.0.0.1:$port" --volume ch2better.nii.gz \
    --size 1024x1024 --quality standard --commands 300 --json "$OUT/latency-$jpeg.json" 2>&1 | tail -6
  (exec 3<>"/dev/tcp/127.0.0.1/$port"; printf 'GET /metrics HTTP/1.0\r\n\r\n' >&3; cat <&3) |
    grep -E "^cutaway_(jpeg|gpu|frames_stale|volume|encode_seconds_sum|render_seconds_sum)"
  kill -TERM "$pid"; wait "$pid"
done
