#!/usr/bin/env bash
# The main job: a real run of the node graph on the default small profile, ending in a result table and a
# report under out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/af smoke --out out/demo "$@"
