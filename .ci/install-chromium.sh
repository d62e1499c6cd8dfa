#!/usr/bin/env bash
# Install Debian's chromium for the web viewer's browser tests
# (tests/clients/test_web_browser.py). Idempotent: does nothing when it is there.
# Needs root (CI containers run as root) or sudo.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then
  echo "install-chromium: $(/usr/bin/chromium --version 2>/dev/null || echo chromium) already installed"
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y chromium
/usr/bin/chromium --version
