#!/usr/bin/env bash
# Install ucsnet-deploy with its export extra into .venv and run the demo (ucs-demo).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[export]"
ucs-demo "$@"
