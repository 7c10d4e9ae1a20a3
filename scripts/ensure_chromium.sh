#!/usr/bin/env bash
# Make sure a headless-capable Chromium is installed (the browser tests of report.html and
# ucs-web need one). Does nothing where one is already on PATH; otherwise installs Debian's
# chromium package with apt-get (root, or sudo). Safe to run any number of times.
set -euo pipefail
for name in chromium chromium-browser google-chrome google-chrome-stable; do
  if command -v "$name" >/dev/null 2>&1; then
    echo "chromium: $(command -v "$name")"
    exit 0
  fi
done
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure_chromium: no chromium and no apt-get; install Chromium by hand (or set UCSNET_CHROMIUM)" >&2
  exit 1
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null
echo "chromium: $(command -v chromium)"
