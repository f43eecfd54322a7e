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

build_one() {  # NAME: ros_ws/vendor/NAME into the venv, unless the venv has it
  local name="$1" pkg="$top/ros_ws/vendor/$1"
  local hash stamp build
  hash=$(cat "${BASH_SOURCE[0]}" "$pkg/package.xml" "$pkg/CMakeLists.txt" "$pkg"/msg/*.msg \
    | sha256sum | cut -c1-16)
  stamp="$venv/.hums-vendor-$name-$hash"
  if "$py" -c "import $name.msg" 2>/dev/null && { [ -f "$stamp" ] || \
      ! ls "$venv"/.hums-vendor-"$name"-* >/dev/null 2>&1; }; then
    return 0  # the venv has it: ours (this version) or another's (then never ours)
  fi
  echo "[vendor] building $name into $venv (the PyPI ROS 2 wheels have none)" >&2
  build="$venv/build/vendor_$name"
  mkdir -p "$build"
  (
    # as build_interfaces.sh: cmake and the rosidl generators from the venv
    export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" \
      CMAKE_PREFIX_PATH="$venv" LD_LIBRARY_PATH="$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    unset _ROS_WHEELS_BOOTSTRAP_COMPLETE || true
    cd "$build"
    cmake "$pkg" -DCMAKE_INSTALL_PREFIX="$venv" -DCMAKE_BUILD_TYPE=Release \
      -DPython3_EXECUTABLE="$py" -DPYTHON_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
      -Wno-dev > "$build/cmake.log" 2>&1 || { tail -40 "$build/cmake.log" >&2; exit 1; }
    make -j"$(nproc)" > "$build/make.log" 2>&1 || { tail -40 "$build/make.log" >&2; exit 1; }
    make install > "$build/install.log" 2>&1 || { tail -40 "$build/install.log" >&2; exit 1; }
  )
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
