#!/usr/bin/env bash
# Install the Node.js example's dependencies (onnxruntime-node, pngjs, jpeg-js) into
# examples/node/node_modules; tests/test_node.py runs only where they are installed.
# onnxruntime-node's install script downloads GPU binaries, which is not needed (and fails
# offline): ONNXRUNTIME_NODE_INSTALL=skip keeps its bundled CPU binaries.
set -euo pipefail
cd "$(dirname "$0")/../examples/node"
ONNXRUNTIME_NODE_INSTALL=skip npm install --no-audit --no-fund
