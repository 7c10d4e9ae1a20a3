#!/usr/bin/env bash
# Install ucsnet-deploy with its export and test extras into .venv and run the test suite.
# Where Node.js is present, the Node example's packages are installed so its test runs too.
set -euo pipefail
cd "$(dirname "$0")/.."
EXTRAS="export,test" . scripts/venv.sh
# Headless Chromium for the browser tests (report.html, ucs-web): Debian's package, where missing.
bash scripts/ensure_chromium.sh >/dev/null || echo "warning: chromium could not be installed; the browser tests will say so" >&2
if command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; then
  bash scripts/node_setup.sh >/dev/null
fi
# The package's modules compiled to bytecode once: where PYTHONDONTWRITEBYTECODE is set (as on the
# machines this project is built on), each of the hundreds of processes the tests start would otherwise
# compile them again from source (0.3-0.5 s of every ucs-run's start on two cores).
python - <<'EOF' || echo "warning: the package could not be compiled to bytecode beforehand" >&2
import compileall, os
packages = [d for d in sorted(os.listdir(".")) if os.path.isfile(os.path.join(d, "__init__.py"))]
for folder in [*packages, "tests"]:
    compileall.compile_dir(folder, quiet=1)
EOF
# Threads that have no work sleep at once instead of spinning first (OpenMP's passive wait: PyTorch's
# threads and numba's): the suite runs a worker process per core, each with its own thread pools, and a
# spinning idle thread takes its core from the other worker's work (measured here: test_train*.py 7 %
# sooner, two ucs-run side by side 5 %). A value already set is kept.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
# The suite's files run in parallel, one file to a worker process (pytest-xdist; a worker per core
# and one more, at most 4: tests/conftest.py), so that a module's fixtures are built once; "-n 0" runs it serially.
# They are handed out in the order tests/conftest.py collects them (the slowest first): by default
# xdist reorders the files by their number of tests, which left a one-test module of minutes to the end.
python -m pytest -q -rs -n auto --dist loadfile --no-loadscope-reorder "$@"
