"""The static transforms of the frames the HUMS messages name (rclpy-free).

Tree (REP-103 axes: x forward, y left, z up; metres):

    aircraft            the fuselage's centre of gravity, body axes (the truth's fuselage frame,
    |                   hums_truth/data/articulated.yaml "fuselage"; FlightState's frame)
    |-- hub_fixed       the hub centre (fuselage.hub_position of the rotor parameters), body
    |   |               axes, not rotating: the hub loads (WrenchStamped)
    |   '-- rotor_shaft the shaft at the tacho pulse (phase 0): x along blade 1, which is over
    |       |           the tail then (hums_truth.rigid.rotor: psi = 0 aft, the shaft frame
    |       |           rot_z(psi + pi)); it turns about z counter-clockwise seen from above at
    |       |           the tacho's rotor_speed_rad_s, so this static pose is its pose at each
    |       |           pulse (the tacho, the MMAE decisions and evidence)
    |       '-- rotor_hub  the rotating hub the tip responses are measured in (JointState),
    |                      coincident with rotor_shaft
    '-- <location>_accel each accelerometer at its mounting point
                        (hums_sensors.sensors.ACCELEROMETER_POSITIONS), body axes

Positions come from the rotor parameters and the sensor models, never typed here. The truth
node publishes them on tf_static (tf2_msgs/TFMessage built by hums_sensors.messages.tf_message,
transient local) where tf2_msgs is installed (the project venv builds it from
ros_ws/vendor/tf2_msgs: the PyPI wheels have none), and always in its /hums/truth/config ("frames").
"""

from __future__ import annotations

import dataclasses
import math

from hums_sensors import messages as sm
from hums_sensors.sensors import ACCELEROMETER_POSITIONS


@dataclasses.dataclass(frozen=True)
class StaticTransform:
    parent: str
    child: str
    translation: tuple  # (x, y, z) [m] of the child's origin in the parent frame
    rotation: tuple  # unit quaternion (x, y, z, w) of the child's axes in the parent frame

    def to_dict(self) -> dict:
        return {"parent": self.parent, "child": self.child,
                "translation_m": list(self.translation), "rotation_xyzw": list(self.rotation)}


def _yaw(angle: float) -> tuple:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


IDENTITY = (0.0, 0.0, 0.0, 1.0)


def static_transforms(rotor_params) -> list[StaticTransform]:
    """Every frame of the messages under ``aircraft`` (module docstring); ``rotor_params``:
    hums_truth.params.RotorParams (its hub_position)."""
    hub = tuple(float(v) for v in rotor_params.hub_position)
    out = [StaticTransform(sm.AIRCRAFT_FRAME, sm.HUB_FRAME, hub, IDENTITY),
           StaticTransform(sm.HUB_FRAME, sm.TACHO_FRAME, (0.0, 0.0, 0.0), _yaw(math.pi)),
           StaticTransform(sm.TACHO_FRAME, sm.TIP_FRAME, (0.0, 0.0, 0.0), IDENTITY)]
    for loc in sm.ACCEL_LOCATIONS:
        out.append(StaticTransform(sm.AIRCRAFT_FRAME, sm.accel_frame(loc),
                                   tuple(float(v) for v in ACCELEROMETER_POSITIONS[loc]),
                                   IDENTITY))
    return out
