# Sourced by demo.sh and test.sh: create and activate .venv, install ucsnet-deploy with EXTRAS.
# torch is pinned first so that the export extra's range installs nothing more (a plain
# `torch` requirement would pull a multi-gigabyte CUDA build on this kind of machine).
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[${EXTRAS}]"
