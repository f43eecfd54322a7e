#!/usr/bin/env bash
# Idempotent set-up of the project-local venv (.venv): pinned wheels, the hums_interfaces
# messages built into the venv, the four ament_python packages installed editable (their
# share files and the launch script linked into .venv/share by scripts/build_interfaces.sh).
# Fast when already done: a stamp holds the hash of every input that the set-up depends on.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$top"
venv="$top/.venv"
inputs=$(shopt -s nullglob; cat requirements.txt requirements-build.txt scripts/setup.sh scripts/build_interfaces.sh \
  scripts/cmake_into_venv.sh scripts/venv_develop.cfg \
  ros_ws/src/*/setup.py ros_ws/src/*/setup.cfg ros_ws/src/*/package.xml \
  ros_ws/src/hums_interfaces/CMakeLists.txt ros_ws/src/hums_interfaces/msg/*.msg \
  scripts/build_vendor_msgs.sh ros_ws/vendor/*/package.xml ros_ws/vendor/*/CMakeLists.txt \
  ros_ws/vendor/*/msg/*.msg \
  2>/dev/null | sha256sum | cut -c1-16) || true
stamp="$venv/.hums-setup-$inputs"
if [ -f "$stamp" ]; then exit 0; fi
echo "[setup] preparing $venv (one-time, about a minute)" >&2
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
log="$venv/setup.log"
: > "$log"
quiet() {   # run a step, keep its output in .venv/setup.log, show it only if the step fails
  if ! "$@" >> "$log" 2>&1; then
    grep -v "^WARNING: Location" "$log" | tail -n 40 >&2
    echo "[setup] FAILED: $* (full log: $log)" >&2
    exit 1
  fi
}
quiet "$venv/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt
quiet "$venv/bin/python" -c "import rclpy, numpy, scipy, numba, dask, rosbags, mcap"
quiet bash scripts/build_interfaces.sh "$venv"
# the message packages the PyPI wheels lack (tf2_msgs: tf_static), each only if the venv has none
quiet bash scripts/build_vendor_msgs.sh "$venv"
# editable installs; their console scripts into .venv/bin (scripts/venv_develop.cfg overrides
# the packages' setup.cfg, which puts them in lib/<package> for colcon overlays)
for pkg in hums_runtime hums_sensors hums_truth hums_mmae; do
  quiet env DIST_EXTRA_CONFIG="$top/scripts/venv_develop.cfg" "$venv/bin/python" -m pip install -q \
    --disable-pip-version-check --no-deps --no-build-isolation -e "ros_ws/src/$pkg"
done
# `hums` itself: pip's console script finds its entry point through importlib.metadata (every
# installed distribution scanned) in a python that the ROS wheels' .pth bootstrapper re-executes
# once to set LD_LIBRARY_PATH; this wrapper sets that environment (what the bootstrapper would)
# and starts the CLI once: `hums --help` in half the time (docs/architecture.md, "Start-up");
# `python -P`: the current directory is not put on sys.path (a numpy.py where the operator runs
# `hums` is never imported; issue 28.2)
cat > "$venv/bin/hums" <<'HUMS'
#!/bin/sh
# hums: the HUMS command line (written by scripts/setup.sh; see there)
venv="$(cd "$(dirname "$0")/.." && pwd -P)"
if [ -z "$_ROS_WHEELS_BOOTSTRAP_COMPLETE" ]; then
  libs="$venv/lib"
  for d in "$venv"/lib/python3*/site-packages/ros_*.libs; do
    [ -d "$d" ] && libs="$libs:$(cd "$d" && pwd -P)"
  done
  LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
  export LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
fi
exec "$venv/bin/python" -P -c 'import sys; from hums_mmae.cli import main; sys.argv[0] = "hums"; sys.exit(main())' "$@"
HUMS
chmod +x "$venv/bin/hums"
quiet test -x "$venv/bin/hums"
rm -f "$venv"/.hums-setup-*
touch "$stamp"
echo "[setup] done" >&2
