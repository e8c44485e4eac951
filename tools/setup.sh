#!/usr/bin/env bash
# Build the project's environment from nothing: .venv/ with the pinned dependencies, the PyPI ROS 2 Jazzy
# wheels, colcon, and a colcon build of ros2_ws/ installed into .venv (so nothing needs sourcing).
# Idempotent: when nothing that affects the environment has changed since the last successful run, it only
# checks that the environment still imports and returns in about a second.
# Needs: Python 3.11 (python3.11 or python3 on PATH, or PYTHON=/path/to/python3.11), cmake, g++.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
venv="$root/.venv"
stamp="$venv/.af-setup-stamp"

say() { printf '[setup] %s\n' "$*"; }

# One set-up at a time (parallel test runs and shells share .venv).
mkdir -p "$venv"
exec 9>"$venv/.af-setup.lock"
flock 9

find_python() {
  for candidate in "${PYTHON:-}" python3.11 python3; do
    [ -n "$candidate" ] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
       "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$candidate"; return 0
    fi
  done
  return 1
}

# Everything whose change requires a rebuild of the environment.
inputs_hash() {
  {
    echo "$root"
    cat requirements.txt constraints.txt tools/setup.sh
    find src -maxdepth 3 \( -name package.xml -o -name setup.py -o -name setup.cfg -o -name CMakeLists.txt \
      -o -name '*.msg' \) -print0 | sort -z | xargs -0 cat
    find src -maxdepth 3 -name '*.msg' | sort
  } | sha256sum | cut -d' ' -f1
}

want="$(inputs_hash)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && \
   "$venv/bin/python" -c 'import af_msgs.msg, tf2_msgs.msg, af_core, af_bag, af_sim, af_perception, af_frame, af_predictor, af_experiment' 2>/dev/null; then
  say "environment up to date ($venv)"
  exit 0
fi

for tool in cmake g++; do
  command -v "$tool" >/dev/null 2>&1 || { echo "[setup] error: '$tool' is required (apt-get install cmake g++)" >&2; exit 2; }
done

if [ ! -x "$venv/bin/python" ]; then
  python="$(find_python)" || { echo "[setup] error: Python 3.11 not found; set PYTHON=/path/to/python3.11" >&2; exit 2; }
  say "creating $venv with $python"
  "$python" -m venv "$venv"
fi

say "installing pinned dependencies (requirements.txt, constraints.txt)"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt

# The message wheels were built in a manylinux image; their exported CMake targets name include directories
# of that image. Point them at this interpreter's headers and numpy's, inside .venv only.
py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
mapfile -t wrong < <(grep -rl '/opt/python/cp311-cp311' "$venv"/share/*/cmake/*.cmake 2>/dev/null || true)
if [ "${#wrong[@]}" -gt 0 ]; then
  say "repairing include paths in ${#wrong[@]} CMake files of the message wheels"
  sed -i -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" \
         -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" "${wrong[@]}"
fi

say "building ros2_ws (colcon, merged and symlinked into .venv)"
(
  cd ros2_ws
  export PATH="$venv/bin:$PATH" CMAKE_PREFIX_PATH="$venv" AMENT_PREFIX_PATH="$venv"
  "$venv/bin/colcon" --log-base log build --build-base build --install-base "$venv" \
    --merge-install --symlink-install --event-handlers console_cohesion- status- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF >build.log 2>&1 ||
    { tail -n 40 build.log >&2; echo "[setup] error: colcon build failed, full log: ros2_ws/build.log" >&2; exit 1; }
  tail -n 2 build.log
)

# colcon's develop (symlink) install puts each ament_python package on PYTHONPATH through a hook that a
# sourced setup file would apply; a .pth file applies the same hooks to every interpreter of .venv instead.
site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
cat ros2_ws/build/*/share/*/hook/pythonpath_develop.dsv 2>/dev/null | cut -d';' -f3 | sort -u >"$site/af_workspace.pth"

"$venv/bin/python" -c 'import af_msgs.msg, tf2_msgs.msg, af_core, af_bag, af_sim, af_perception, af_frame, af_predictor, af_experiment'
say "compiling the detector's numba kernels (cached next to their source)"
"$venv/bin/python" -c 'from af_perception import kernels; kernels.warm_up()'
echo "$want" >"$stamp"
say "done: $venv/bin/af --help lists the commands"
