#!/usr/bin/env bash
# Lint, format check and the test suite. Extra arguments go to pytest (e.g. ./dev test -k frame).
set -euo pipefail
cd "$(dirname "$0")/.."
echo "[test] ruff check"
.venv/bin/ruff check src tests bench
echo "[test] ruff format --check"
.venv/bin/ruff format --check src tests bench
bash tools/browser.sh
echo "[test] pytest"
exec .venv/bin/python -m pytest "$@"
