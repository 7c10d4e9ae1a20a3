#!/usr/bin/env bash
# Install ucsnet-deploy with its export extra into .venv and run the demo (ucs-demo).
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS="export" . scripts/venv.sh
ucs-demo "$@"
