#!/usr/bin/env bash
# Install the Node.js example's dependencies into examples/node/node_modules (offline-safe: see
# examples/node/setup.js, which does the work; `npm run setup` in that folder is the same).
set -euo pipefail
exec node "$(dirname "$0")/../examples/node/setup.js" "$@"
