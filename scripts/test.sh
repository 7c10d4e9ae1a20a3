#!/usr/bin/env bash
# Install ucsnet-deploy with its export and test extras into .venv and run the test suite.
# torch is pinned first so that the export extra's range installs nothing more (a plain
# `torch` requirement would pull a multi-gigabyte CUDA build on this kind of machine).
# Where Node.js is present, the Node example's packages are installed so its test runs too.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[export,test]"
if command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; then
  bash scripts/node_setup.sh >/dev/null
fi
python -m pytest -q -rs "$@"
