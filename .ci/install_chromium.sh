#!/usr/bin/env bash
# Install Debian's chromium for `make test-browser`, only when it is missing.
# Playwright drives this browser (executable_path=/usr/bin/chromium); Playwright's own
# browser download does not work here. Needs root (CI containers) or sudo.
set -euo pipefail

if [ -x /usr/bin/chromium ]; then
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
echo "installing chromium (apt-get) for the browser test ..."
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq chromium >/dev/null
/usr/bin/chromium --version 2>/dev/null | grep -i chromium
