#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# A short, bounded cutaway-load run against a local cutaway-server (CPU backend, loopback):
# no errors, and plausible figures. Usage: load_smoke.sh SERVER LOAD
set -euo pipefail
server=$1 load=$2
log=$(mktemp) out=$(mktemp)
"$server" --port 0 --backend cpu >"$log" 2>&1 &
pid=$!
trap 'kill -TERM $pid 2>/dev/null; wait $pid 2>/dev/null; rm -f "$log" "$out"' EXIT
port=""
for _ in $(seq 100); do
  port=$(grep -o 'listening on http://127.0.0.1:[0-9]*' "$log" | grep -o '[0-9]*$' || true)
  [ -n "$port" ] && break
  sleep 0.1
done
[ -n "$port" ] || { echo "the server did not start"; cat "$log"; exit 1; }
"$load" --url "127.0.0.1:$port" --sessions 3 --ramp 0.5 --duration 3 --rate 15 --size 96x96 --volume phantom:48 \
  --json "$out" --slo-p99-ms 5000
/usr/bin/python3 - "$out" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
o = r["overall"]
checks = [
    (o["sessions"] == 3 and len(r["sessions"]) == 3, "three sessions"),
    (o["errors"] == 0, "no errors"),
    (o["commands"] >= 3 * 3 * 15 * 0.8, f"commands sent at the rate ({o['commands']})"),
    (o["frames"] >= 30, f"frames delivered ({o['frames']})"),
    (0 < o["latency_ms"]["p50"] <= o["latency_ms"]["p95"] <= o["latency_ms"]["p99"] < 5000, f"latency percentiles ordered ({o['latency_ms']})"),
    (all(s["fps"] > 3 for s in r["sessions"]), "every session gets frames"),
    (o["bytes_per_s"] > 1000, "bytes flow"),
    (0 <= o["network_ms_p50"] <= o["latency_ms"]["p99"], "network time is the rest of the latency"),
]
bad = [w for ok, w in checks if not ok]
for ok, w in checks:
    print(("ok   " if ok else "FAIL ") + w)
sys.exit(1 if bad else 0)
PY
