#!/usr/bin/env bash
# The main job: a real run of the node graph on the small default profile (af demo), ending in a result table
# and out/demo/report.md. Extra arguments go to af demo (see .venv/bin/af demo --help).
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/demo
if [ -e "$out/bag" ]; then
  # Each run records a fresh bag; keep the previous run next to it.
  rm -rf "$out.previous"
  mv "$out" "$out.previous"
fi
exec .venv/bin/af demo --out "$out" "$@"
