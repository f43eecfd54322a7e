#!/usr/bin/env bash
# Idempotent set-up of the project-local venv (.venv): pinned wheels, the hums_interfaces
# messages built into the venv, the three ament_python packages installed editable.
# Fast when already done: a stamp holds the hash of every input that the set-up depends on.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$top"
venv="$top/.venv"
inputs=$(shopt -s nullglob; cat requirements.txt scripts/setup.sh scripts/build_interfaces.sh \
  ros_ws/src/*/setup.py ros_ws/src/*/setup.cfg ros_ws/src/*/package.xml \
  ros_ws/src/hums_interfaces/CMakeLists.txt ros_ws/src/hums_interfaces/msg/*.msg \
  2>/dev/null | sha256sum | cut -c1-16) || true
stamp="$venv/.hums-setup-$inputs"
if [ -f "$stamp" ]; then exit 0; fi
echo "[setup] preparing $venv (one-time, about a minute)" >&2
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt 2>&1 | grep -v "^WARNING: Location" >&2 || true
"$venv/bin/python" -c "import rclpy, numpy, scipy"  # fail loudly if the install did not take
bash scripts/build_interfaces.sh "$venv"
for pkg in hums_sensors hums_truth hums_mmae; do
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e "ros_ws/src/$pkg"
done
rm -f "$venv"/.hums-setup-*
touch "$stamp"
echo "[setup] done" >&2
