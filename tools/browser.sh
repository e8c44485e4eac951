#!/usr/bin/env bash
# Make a headless browser available to the report's page test (tests/test_report.py): Debian's 'chromium',
# installed with apt-get when it is missing and this shell may do so (root, apt-get present). Otherwise it says
# why, and the page test skips with that reason. Never fails the test run.
set -uo pipefail
if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "[test] no chromium, and not root with apt-get: the report's browser test will skip (apt-get install chromium)"
  exit 0
fi
echo "[test] installing chromium (apt-get) for the report's browser test"
export DEBIAN_FRONTEND=noninteractive
if ! apt-get install -y -q chromium >/dev/null 2>&1; then
  # A fresh image has no package lists yet.
  apt-get update -q >/dev/null 2>&1 && apt-get install -y -q chromium >/dev/null 2>&1 ||
    echo "[test] could not install chromium: the report's browser test will skip"
fi
exit 0
