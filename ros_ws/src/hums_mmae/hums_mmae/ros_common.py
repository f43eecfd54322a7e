"""The ROS plumbing shared by every HUMS node now lives in hums_sensors.ros_common (the lowest
package, so the truth node does not import hums_mmae); this name stays for existing imports."""
import sys

from hums_sensors import ros_common as _ros_common

sys.modules[__name__] = _ros_common
