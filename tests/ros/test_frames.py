"""The frames the messages name (issue 29.8): one tree under ``aircraft``, positions from the
rotor parameters and the sensor models (hums_truth.frames), in the truth's config and, where
tf2_msgs is installed, on tf_static."""

import json
import math

import numpy as np
import pytest

from hums_runtime import system_topics
from hums_sensors import messages as sm
from hums_sensors.sensors import ACCELEROMETER_POSITIONS, SensorSet
from hums_truth import frames
from hums_truth.params import RotorParams

try:
    import tf2_msgs.msg  # noqa: F401
    HAVE_TF2_MSGS = True
except ImportError:  # the PyPI ROS 2 wheels have no tf2_msgs
    HAVE_TF2_MSGS = False


def _named_frames() -> set:
    """Every frame_id the sensor, tacho and flight-state messages carry."""
    codec = sm.SensorCodec.from_sensor_set(SensorSet.from_names(["tip", "hub", "accel"]))
    return {s.frame_id for s in codec.streams} | {sm.TACHO_FRAME, sm.AIRCRAFT_FRAME}


def _chain(transforms, child):
    """(translation, quaternion) of ``child`` in the root frame, composing up the tree."""
    by_child = {t.child: t for t in transforms}
    pos, rot = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    while child in by_child:
        t = by_child[child]
        pos = _rotate(t.rotation, pos) + np.asarray(t.translation)
        rot = _qmul(t.rotation, rot)
        child = t.parent
    return child, pos, rot


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _rotate(q, v):
    qv = _qmul(_qmul(q, [*v, 0.0]), [-q[0], -q[1], -q[2], q[3]])
    return qv[:3]


def test_one_tree_with_every_named_frame():
    params = RotorParams.load()
    tr = frames.static_transforms(params)
    children = [t.child for t in tr]
    assert len(children) == len(set(children))  # a tree: one parent per frame
    assert _named_frames() == set(children) | {sm.AIRCRAFT_FRAME}
    for t in tr:
        root, _, _ = _chain(tr, t.child)
        assert root == sm.AIRCRAFT_FRAME
        assert np.linalg.norm(t.rotation) == pytest.approx(1.0)


def test_positions_from_the_parameters():
    params = RotorParams.load()
    tr = frames.static_transforms(params)
    _, hub, _ = _chain(tr, sm.HUB_FRAME)
    np.testing.assert_allclose(hub, params.hub_position)
    for loc, pos in ACCELEROMETER_POSITIONS.items():
        _, p, q = _chain(tr, sm.accel_frame(loc))
        np.testing.assert_allclose(p, pos)
        np.testing.assert_allclose(q, [0, 0, 0, 1])  # body axes
    # the shaft at the pulse: x along blade 1, over the tail (psi = 0 aft)
    _, p, q = _chain(tr, sm.TACHO_FRAME)
    np.testing.assert_allclose(p, params.hub_position)
    np.testing.assert_allclose(_rotate(q, [1.0, 0.0, 0.0]), [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(_rotate(q, [0.0, 0.0, 1.0]), [0.0, 0.0, 1.0], atol=1e-12)
    _, p2, q2 = _chain(tr, sm.TIP_FRAME)
    np.testing.assert_allclose(p2, p)
    np.testing.assert_allclose(q2, q)
    # another aircraft's parameters move the frames with them (nothing typed twice)
    import dataclasses

    moved = dataclasses.replace(params, hub_position=(0.1, 0.0, 2.2))
    _, hub, _ = _chain(frames.static_transforms(moved), sm.TIP_FRAME)
    np.testing.assert_allclose(hub, (0.1, 0.0, 2.2))


@pytest.mark.skipif(not HAVE_TF2_MSGS, reason="tf2_msgs is not installed (PyPI ROS 2 wheels)")
def test_tf_message():
    tr = frames.static_transforms(RotorParams.load())
    m = sm.tf_message(tr, 5_000_000_007)
    assert [t.child_frame_id for t in m.transforms] == [t.child for t in tr]
    assert m.transforms[0].header.stamp.nanosec == 7


def _collect(ros, cls, topic, qos):
    out = []
    ros.node.create_subscription(cls, topic, out.append, qos)
    return out


@pytest.mark.ros
def test_truth_node_publishes_the_frames(ros, spawn, warm_models):
    from std_msgs.msg import String

    cfg = _collect(ros, String, system_topics.TRUTH_CONFIG_TOPIC, system_topics.qos("latched"))
    tf = []
    if HAVE_TF2_MSGS:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage

        tf = _collect(ros, TFMessage, "/tf_static", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    t = spawn("hums_truth.truth_node", {"n_runs": 1, "real_time_factor": 20.0})
    ros.spin_until(lambda: cfg and (tf or not HAVE_TF2_MSGS), 60, "truth config")
    assert t.stop() == 0, t.output()
    got = json.loads(cfg[0].data)["frames"]
    assert got == [f.to_dict() for f in frames.static_transforms(RotorParams.load())]
    if HAVE_TF2_MSGS:
        assert {m.child_frame_id for m in tf[0].transforms} == {f["child"] for f in got}
    else:
        assert "tf2_msgs is not installed" in t.output()
    assert all(math.isfinite(v) for f in got for v in f["translation_m"] + f["rotation_xyzw"])
