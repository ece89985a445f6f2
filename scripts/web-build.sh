#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the web client (TypeScript -> web-client/public/js) with the pinned tools of its lock file.
set -euo pipefail
cd "$(dirname "$0")/../web-client"
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "web-build: Node.js 20 and npm are needed (apt-get install nodejs npm)" >&2
  exit 1
fi
[ -d node_modules/typescript ] && [ node_modules/.package-lock.json -nt package-lock.json ] || npm ci --no-audit --no-fund --loglevel=error
npx tsc -p .
