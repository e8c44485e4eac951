#!/usr/bin/env bash
# The main job: the quick profile of the experiment through the live node graph (af experiment), ending in the
# headline table and out/quick/report.md. Rerunning resumes (finished stages are kept): remove out/quick for a
# fresh run. Extra arguments go to af experiment (see .venv/bin/af experiment --help).
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/af experiment --profile quick --out out/quick "$@"
