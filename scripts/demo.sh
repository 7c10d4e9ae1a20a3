#!/usr/bin/env bash
# Install ucsnet-deploy with its export and eval extras into .venv and run the demo (ucs-demo).
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS="export,eval" . scripts/venv.sh
ucs-demo "$@"
