#!/usr/bin/env bash
# Build ros_ws/src/hums_interfaces into the venv (filled in by the ROS issue).
set -euo pipefail
exit 0
