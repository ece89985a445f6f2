#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs what is missing, builds, and shows the demo scene. Until the WebSocket server lands
# (issue 4) "the service" is cutaway-render: it renders the demo scene and prints where it is.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh build
scripts/build.sh >/dev/null
mkdir -p out
./build/tools/cutaway-render --scene protocol/examples/demo_scene.json --out out/demo.png "$@"
echo "Demo scene rendered: $(pwd)/out/demo.png"
