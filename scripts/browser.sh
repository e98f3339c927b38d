#!/usr/bin/env bash
# Debian's Chromium for the dashboard's browser test (tests/integration/test_dashboard.py):
# a browser a test tool downloads by itself cannot be fetched here; Debian's package can.
set -euo pipefail
if command -v chromium > /dev/null; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "browser.sh: no chromium; as root: apt-get install chromium" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends chromium > /dev/null
chromium --version
