#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs what is missing, builds the server and the web client, and starts cutaway-server on
# localhost with the demo scene and the MRI volumes of mricron-data. Extra arguments go to
# cutaway-server (e.g. --port 9000, --backend cpu).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh build
scripts/build.sh >/dev/null
scripts/web-build.sh
port=8080
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do [ "${args[$i]}" = --port ] && port=${args[$((i + 1))]}; done
defaults=(--bind 127.0.0.1 --web-root web-client/public --scene protocol/examples/demo_scene.json
          --data /usr/share/mricron/templates)
[[ " $* " == *" --port "* ]] || defaults+=(--port "$port")
echo "Cutaway: open http://127.0.0.1:${port}/ in a browser (Ctrl-C stops the server)"
exec ./build/tools/cutaway-server "${defaults[@]}" "$@"
