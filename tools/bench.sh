#!/usr/bin/env bash
# Every benchmark under bench/ (bench_bag, bench_cli, bench_graph, bench_perception, bench_predictor, bench_render,
# bench_sim), one after the other. Each prints its own figures.
set -euo pipefail
cd "$(dirname "$0")/.."
shopt -s nullglob
for bench in bench/bench_*.py; do
  echo "== $bench"
  .venv/bin/python "$bench" "$@"
done
