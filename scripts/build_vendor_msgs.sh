#!/usr/bin/env bash
# Build the message packages of ros_ws/vendor that the PyPI ROS 2 wheels lack into the project
# venv (today tf2_msgs: the truth node's tf_static, hums_truth/frames.py), each only when the
# venv cannot import it. A ROS install or an underlay that has the package is never shadowed:
# colcon ignores ros_ws/vendor (COLCON_IGNORE), and this script builds nothing it can import.
#   usage: bash scripts/build_vendor_msgs.sh [VENV]      (default: ./.venv; setup.sh passes it)
# Idempotent like build_interfaces.sh: a stamp with the hash of the inputs, per package.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$(cd "${1:-$top/.venv}" && pwd)"
py="$venv/bin/python"
[ -x "$py" ] || { echo "[vendor] no python in $venv (run scripts/setup.sh)" >&2; exit 1; }
# shellcheck source=cmake_into_venv.sh
source "$top/scripts/cmake_into_venv.sh"

build_one() {  # NAME: ros_ws/vendor/NAME into the venv, unless the venv has it
  local name="$1" pkg="$top/ros_ws/vendor/$1"
  local hash stamp
  hash=$(cat "${BASH_SOURCE[0]}" "$top/scripts/cmake_into_venv.sh" "$pkg/package.xml" "$pkg/CMakeLists.txt" "$pkg"/msg/*.msg \
    | sha256sum | cut -c1-16)
  stamp="$venv/.hums-vendor-$name-$hash"
  if "$py" -c "import $name.msg" 2>/dev/null && { [ -f "$stamp" ] || \
      ! ls "$venv"/.hums-vendor-"$name"-* >/dev/null 2>&1; }; then
    return 0  # the venv has it: ours (this version) or another's (then never ours)
  fi
  echo "[vendor] building $name into $venv (the PyPI ROS 2 wheels have none)" >&2
  cmake_into_venv "$pkg" "$venv" "$venv/build/vendor_$name"
  rm -f "$venv"/.hums-vendor-"$name"-*
  touch "$stamp"
}

build_one tf2_msgs
"$py" -c "
from geometry_msgs.msg import TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage
m = TFMessage(transforms=[TransformStamped(child_frame_id='hub_fixed')])
assert deserialize_message(serialize_message(m), TFMessage).transforms[0].child_frame_id == 'hub_fixed'
" || { echo "[vendor] tf2_msgs built but does not import/serialize" >&2; exit 1; }
echo "[vendor] tf2_msgs ready" >&2
