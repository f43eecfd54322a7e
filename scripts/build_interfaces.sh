#!/usr/bin/env bash
# Build ros_ws/src/hums_interfaces into the project venv (no colcon, nothing to source at run
# time), and put the share files of the four ament_python packages into the venv prefix.
#   usage: bash scripts/build_interfaces.sh [VENV]      (default: ./.venv; setup.sh passes it)
# Idempotent: a stamp with the hash of every input is kept in the venv; when it matches, this
# exits at once.  Force a rebuild with HUMS_REBUILD_INTERFACES=1.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$(cd "${1:-$top/.venv}" && pwd)"
py="$venv/bin/python"
pkg="$top/ros_ws/src/hums_interfaces"
[ -x "$py" ] || { echo "[interfaces] no python in $venv (run scripts/setup.sh)" >&2; exit 1; }
# shellcheck source=cmake_into_venv.sh
source "$top/scripts/cmake_into_venv.sh"

# 1. ament share files of the ament_python packages.  `pip install -e` installs no data_files,
#    so package.xml, the ament index marker and config/ (and hums_mmae's launch/ and shipped
#    calibrations/) are linked
#    into the prefix, where environment.package_share finds them through the ament index; links
#    keep an edited params file live without a re-install.
for p in hums_runtime hums_sensors hums_truth hums_mmae; do
  src="$top/ros_ws/src/$p"
  [ -d "$src" ] || continue
  mkdir -p "$venv/share/$p" "$venv/share/ament_index/resource_index/packages"
  ln -sfn "$src/package.xml" "$venv/share/$p/package.xml"
  [ -d "$src/config" ] && ln -sfn "$src/config" "$venv/share/$p/config"
  [ -d "$src/calibrations" ] && ln -sfn "$src/calibrations" "$venv/share/$p/calibrations"
  if [ "$p" = hums_mmae ] && [ -d "$top/ros_ws/launch" ]; then ln -sfn "$top/ros_ws/launch" "$venv/share/$p/launch"; fi
  : > "$venv/share/ament_index/resource_index/packages/$p"
done

# 2. hums_interfaces, built with cmake into the venv.
hash=$(cat "$top/requirements-build.txt" "${BASH_SOURCE[0]}" "$top/scripts/cmake_into_venv.sh" "$pkg/package.xml" \
  "$pkg/CMakeLists.txt" "$pkg"/msg/*.msg | sha256sum | cut -c1-16)
stamp="$venv/.hums-interfaces-$hash"
if [ -f "$stamp" ] && [ -z "${HUMS_REBUILD_INTERFACES:-}" ] \
   && "$py" -c "import hums_interfaces.msg" 2>/dev/null; then
  exit 0
fi
echo "[interfaces] building hums_interfaces into $venv" >&2
"$py" -m pip install -q --disable-pip-version-check -r "$top/requirements-build.txt" 2>&1 \
  | grep -v -E "^WARNING: (Location|The directory)" >&2 || true
"$py" -c "import ament_package, catkin_pkg" # fail loudly if the build packages did not install

cmake_into_venv "$pkg" "$venv" "$venv/build/hums_interfaces"
"$py" -c "
from hums_interfaces.msg import Tacho, HypothesisProbabilities, RevolutionDecision, GroundStationVerdict, FlightState, RunEvidence
from hums_interfaces.msg import SeverityEstimate, MaintenanceAdvisory, OnsetEstimate
from rclpy.serialization import serialize_message, deserialize_message
m = HypothesisProbabilities(hypothesis_names=['a'], probabilities=[1.0])
assert deserialize_message(serialize_message(m), HypothesisProbabilities).probabilities[0] == 1.0
f = FlightState(run=3, indicated_airspeed_kt=140.5, gross_weight_kg=4170.0, valid=True)
assert deserialize_message(serialize_message(f), FlightState).gross_weight_kg == 4170.0
" || { echo "[interfaces] hums_interfaces built but does not import/serialize" >&2; exit 1; }
rm -f "$venv"/.hums-interfaces-*
touch "$stamp"
echo "[interfaces] hums_interfaces installed" >&2
