#!/usr/bin/env bash
# Lint, format check and the test suite. Extra arguments go to pytest (e.g. ./dev test -k frame).
# --fast first: the unit tests only (pytest -m unit; markers in tests/conftest.py), no browser set-up.
set -euo pipefail
cd "$(dirname "$0")/.."
fast=0
if [[ "${1:-}" == "--fast" ]]; then
  fast=1
  shift
fi
echo "[test] ruff check"
.venv/bin/ruff check src tests bench
echo "[test] ruff format --check"
.venv/bin/ruff format --check src tests bench
if (( fast )); then
  echo "[test] pytest -m unit"
  exec .venv/bin/python -m pytest -m unit "$@"
fi
bash tools/browser.sh
echo "[test] pytest"
exec .venv/bin/python -m pytest "$@"
