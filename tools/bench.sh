#!/usr/bin/env bash
# Every benchmark under bench/, one after the other. Each prints its own figures.
set -euo pipefail
cd "$(dirname "$0")/.."
shopt -s nullglob
for bench in bench/bench_*.py; do
  echo "== $bench"
  .venv/bin/python "$bench" "$@"
done
