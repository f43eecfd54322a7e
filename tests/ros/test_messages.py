"""Sensor sample <-> message conversion: round trips, frames, units, named errors."""

import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_sensors import messages as sm


@pytest.fixture(scope="module")
def codec():
    return sm.SensorCodec.from_sensor_set(SensorSet.from_names(["tip", "hub", "accel"]))


def test_streams_topics_frames(codec):
    keys = [s.key for s in codec.streams]
    assert keys == ["tip", "hub", "accel_pilot_seat", "accel_wing_tip", "accel_hub"]
    assert codec.stream("hub").topic == "/hums/sensors/hub"
    assert codec.stream("hub").frame_id == "hub_fixed"
    assert codec.stream("accel_wing_tip").frame_id == "wing_tip_accel"
    assert codec.stream("/hums/sensors/accel/hub").key == "accel_hub"
    assert sorted(np.concatenate([s.indices for s in codec.streams]).tolist()) == list(range(18))


def test_round_trip_all_channels(codec):
    rng = np.random.default_rng(0)
    z = rng.standard_normal(18) * np.r_[np.full(6, 1e-2), np.full(6, 1e4), np.full(6, 1.0)]
    stamp = 1_700_000_000_123_456_789
    msgs = codec.to_msgs(z, stamp)
    assert len(msgs) == 5
    back_stamp, back = codec.from_msgs({s.key: m for s, m in msgs})
    assert back_stamp == stamp
    np.testing.assert_array_equal(back, z)


def test_serialized_round_trip_and_fields(codec):
    from rclpy.serialization import deserialize_message, serialize_message

    z = np.arange(18, dtype=float) + 0.5
    for s, m in codec.to_msgs(z, 5):
        m2 = deserialize_message(serialize_message(m), s.msg_type)
        _, idx, v = s.from_msg(m2)
        np.testing.assert_array_equal(v, z[idx])
    tip = dict((s.key, m) for s, m in codec.to_msgs(z, 5))["tip"]
    assert list(tip.name) == list(codec.stream("tip").channels) and len(tip.velocity) == 0
    hub = dict((s.key, m) for s, m in codec.to_msgs(z, 5))["hub"]
    assert (hub.wrench.force.x, hub.wrench.torque.z) == (z[6], z[11])
    imu = dict((s.key, m) for s, m in codec.to_msgs(z, 5))["accel_pilot_seat"]
    # pilot seat measures z (vertical) and y (lateral); x is not measured
    assert imu.linear_acceleration.z == z[12] and imu.linear_acceleration.y == z[13]
    # sensor_msgs/Imu: -1 only as covariance[0] of a field with no estimate at all; the
    # unmeasured axis is 0 with a variance that says "no information", the field stays valid
    assert imu.linear_acceleration.x == 0.0
    cov = np.asarray(imu.linear_acceleration_covariance).reshape(3, 3)
    sigma = codec.stream("accel_pilot_seat").sigma[0]
    assert cov[0, 0] == sm.UNMEASURED_VARIANCE and cov[2, 2] == pytest.approx(sigma ** 2)
    assert cov[1, 1] == pytest.approx(sigma ** 2) and not cov[~np.eye(3, dtype=bool)].any()
    assert -1.0 not in list(imu.linear_acceleration_covariance)
    for f in ("orientation_covariance", "angular_velocity_covariance"):
        c = list(getattr(imu, f))
        assert c[0] == -1.0 and c[1:] == [0.0] * 8, f
    assert all(np.isfinite([imu.linear_acceleration.x, imu.linear_acceleration.y,
                            imu.linear_acceleration.z]))


def test_imu_axes_the_message_marks_unmeasured(codec):
    """Decoding in step with the convention: the stream's channels, NaN where a message marks
    the axis unmeasured (the large variance, a per-axis -1 of bags recorded before this
    convention, or covariance[0] = -1 alone: no estimate), on the fast and the full paths."""
    from rclpy.serialization import serialize_message

    z = np.arange(18, dtype=float) + 0.5
    s = codec.stream("accel_pilot_seat")  # z (slot 2) and y (slot 1)
    m = dict((k.key, v) for k, v in codec.to_msgs(z, 5))["accel_pilot_seat"]
    _, idx, v = s.from_cdr(s.to_cdr(z[s.indices], 5))
    np.testing.assert_array_equal(v, z[idx])
    legacy = list(m.linear_acceleration_covariance)
    legacy[0] = -1.0  # x: the old per-axis "not measured"
    m.linear_acceleration.x = float("nan")
    m.linear_acceleration_covariance = legacy
    for raw_or_msg in (m, serialize_message(m)):
        read = s.from_msg if not isinstance(raw_or_msg, bytes) else s.from_cdr
        np.testing.assert_array_equal(read(raw_or_msg)[2], z[idx])  # x is not one of ours
    marked = list(m.linear_acceleration_covariance)
    marked[8] = sm.UNMEASURED_VARIANCE  # z says: not measured
    m.linear_acceleration_covariance = marked
    for read, arg in ((s.from_msg, m), (s.from_cdr, serialize_message(m))):
        v = read(arg)[2]
        assert np.isnan(v[0]) and v[1] == z[idx][1]
        assert s.from_cdr_block([serialize_message(m)] * 2) is None  # not the fast layout
    m.linear_acceleration_covariance = [-1.0] + [0.0] * 8  # no estimate of the field
    assert np.isnan(s.from_cdr(serialize_message(m))[2]).all()


def test_partial_and_reordered_joint_state(codec):
    from sensor_msgs.msg import JointState

    js = JointState(name=["tip_pitch_b2", "tip_flap_b1"], position=[0.2, 0.1])
    js.header.frame_id = "rotor_hub"
    _, idx, v = codec.from_msg("tip", js)
    assert idx.tolist() == [5, 0] and v.tolist() == [0.2, 0.1]


@pytest.mark.parametrize("names, pos, err", [
    (["tip_flap_b1", "bogus"], [0.0, 1.0], sm.UnknownChannelError),
    (["tip_flap_b1", "tip_flap_b1"], [0.0, 1.0], sm.UnknownChannelError),
    (["tip_flap_b1", "tip_lag_b1"], [0.0], sm.ChannelCountError),
])
def test_bad_joint_state_raises_named_error(codec, names, pos, err):
    from sensor_msgs.msg import JointState

    js = JointState(name=names, position=pos)
    js.header.frame_id = "rotor_hub"
    with pytest.raises(err):
        codec.from_msg("tip", js)
    assert issubclass(err, sm.SensorMessageError) and issubclass(err, ValueError)


def test_wrong_frame_and_lengths(codec):
    from geometry_msgs.msg import WrenchStamped

    w = WrenchStamped()
    w.header.frame_id = "base_link"
    with pytest.raises(sm.FrameIdError):
        codec.from_msg("hub", w)
    with pytest.raises(sm.ChannelCountError):
        codec.to_msgs(np.zeros(17), 0)
    with pytest.raises(sm.ChannelCountError):
        codec.stream("hub").to_msg(np.zeros(5), 0)
    with pytest.raises(sm.UnknownChannelError):
        codec.stream("rotor_rpm")
    with pytest.raises(sm.UnknownChannelError):
        codec.select(["tip_flap_b1", "nope"])


def test_nonfinite_values_pass_through(codec):
    z = np.ones(18)
    z[[1, 7, 14]] = [np.nan, np.inf, -np.inf]
    _, back = codec.from_msgs({s.key: m for s, m in codec.to_msgs(z, 0)})
    assert np.isnan(back[1]) and back[7] == np.inf and back[14] == -np.inf


def test_units_in_g_are_converted():
    c = sm.SensorCodec(["pilot_seat_z"], sigma=[0.007], units=["g"], groups={"accel": slice(0, 1)})
    (s, m), = c.to_msgs([0.5], 0)
    assert m.linear_acceleration.z == pytest.approx(0.5 * sm.G0)
    assert m.linear_acceleration_covariance[8] == pytest.approx((0.007 * sm.G0) ** 2)
    _, _, v = s.from_msg(m)
    assert v[0] == pytest.approx(0.5)


def test_time_conversion_and_tacho():
    t = sm.ns_to_time(3_000_000_007)
    assert (t.sec, t.nanosec) == (3, 7) and sm.time_to_ns(t) == 3_000_000_007
    with pytest.raises(ValueError):
        sm.ns_to_time(-1)
    p = sm.TachoPulse(stamp_ns=10, run=2, revolution=4, revolution_count=14, sample_index=1792,
                      samples_per_rev=128, revs_per_run=5, rotor_speed_rad_s=34.0)
    assert sm.tacho_from_msg(sm.tacho_to_msg(p)) == p
    assert p.dt_ns == pytest.approx(2e9 * np.pi / (34 * 128))
    bad = sm.tacho_to_msg(p)
    bad.revolution = 5
    with pytest.raises(sm.SensorMessageError):
        sm.tacho_from_msg(bad)


def test_from_cdr_matches_deserialized(codec):
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(1)
    for trial in range(20):
        z = rng.standard_normal(18)
        stamp = int(rng.integers(0, 2**31 * 10**9))
        for s, m in codec.to_msgs(z, stamp):
            if s.kind == "tip" and trial % 2:
                m.header.frame_id = "rotor_hub"  # same, odd lengths come from names below
                m.name = list(m.name)[::-1]
                m.position = list(m.position)[::-1]
            raw = serialize_message(m)
            a = s.from_cdr(raw)
            b = s.from_msg(m)
            assert a[0] == b[0] == stamp
            np.testing.assert_array_equal(a[1], b[1])
            np.testing.assert_array_equal(a[2], b[2])


def test_from_cdr_errors(codec):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    s = codec.stream("tip")
    js = JointState(name=["tip_flap_b1", "tip_rpm"], position=[0.0, 1.0])
    js.header.frame_id = "rotor_hub"
    with pytest.raises(sm.UnknownChannelError):
        s.from_cdr(serialize_message(js))
    js.name = ["tip_flap_b1"]
    with pytest.raises(sm.ChannelCountError):
        s.from_cdr(serialize_message(js))
    js.header.frame_id = "x"
    with pytest.raises(sm.FrameIdError):
        s.from_cdr(serialize_message(js))
    raw = serialize_message(codec.to_msgs(np.zeros(18), 0)[2][1])  # an Imu
    for cut in (0, 5, 11, 30, len(raw) - 8):
        with pytest.raises(sm.SensorMessageError):
            codec.stream("accel_pilot_seat").from_cdr(raw[:cut])
    with pytest.raises(sm.SensorMessageError):
        codec.stream("hub").from_cdr(b"\x01\x00" + raw[2:])  # big endian: not ours


def test_from_cdr_block_is_from_cdr_of_each_or_declines(codec):
    """The batched intake's block decoding: what from_cdr gives message by message (stamps
    beyond 2^31 s included); None (the caller goes one by one) as soon as one message is not
    of the fixed layout: another length, another frame, reordered names, a negative stamp,
    a byte order it does not read."""
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(2)
    z = rng.standard_normal((9, 18))
    stamps = 1_700_000_000_000_000_000 + np.arange(9) * 1_440_000 + 7
    for s in codec.streams:
        raws = [s.to_cdr(z[i, s.indices], int(stamps[i])) for i in range(9)]
        got_stamps, got = s.from_cdr_block(raws)
        assert got_stamps.dtype == np.int64 and got_stamps.tolist() == stamps.tolist()
        np.testing.assert_array_equal(got, np.stack([s.from_cdr(r)[2] for r in raws]))
        assert s.from_cdr_block(raws[:1])[0].tolist() == stamps[:1].tolist()
        assert s.from_cdr_block(raws[:4] + [raws[4][:-8]] + raws[5:]) is None
        assert s.from_cdr_block(raws[:3] + [b"\x01\x00" + raws[3][2:]]) is None
        msg = next(m for t, m in codec.to_msgs(z[0], int(stamps[0])) if t.key == s.key)
        msg.header.frame_id = msg.header.frame_id[:-1] + "X"  # same length, another frame
        assert s.from_cdr_block([*raws[:2], serialize_message(msg)]) is None
    tip = codec.stream("tip")
    m = next(m for t, m in codec.to_msgs(z[0], 5) if t.key == "tip")
    m.name, m.position = list(m.name)[::-1], list(m.position)[::-1]
    assert tip.from_cdr_block([tip.to_cdr(z[1, tip.indices], 5), serialize_message(m)]) is None
    negative = bytearray(tip.to_cdr(z[1, tip.indices], 5))
    negative[4:8] = (-1).to_bytes(4, "little", signed=True)
    assert tip.from_cdr_block([bytes(negative)]) is None


def test_to_cdr_is_the_serialized_message(codec):
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(2)
    for _ in range(10):
        z = rng.standard_normal(18)
        stamp = int(rng.integers(0, 2**31 * 10**9))
        for s, m in codec.to_msgs(z, stamp):
            raw = s.to_cdr(z[s.indices], stamp)
            back = deserialize_message(raw, s.msg_type)
            assert len(raw) <= len(serialize_message(m))  # serialize_message pads the end
            from hums_mmae.tools import bagio

            bagio.deserialize(raw, s.type_name)  # strict about the size: the wire format
            assert back.header == m.header
            if s.kind == "tip":
                assert back.name == m.name and list(back.position) == list(m.position)
                assert len(back.velocity) == len(back.effort) == 0
            elif s.kind == "hub":
                assert back.wrench == m.wrench
            else:
                assert back.orientation == m.orientation
                for f in ("orientation_covariance", "angular_velocity_covariance",
                          "linear_acceleration_covariance"):
                    np.testing.assert_array_equal(getattr(back, f), getattr(m, f))
                np.testing.assert_array_equal(
                    [back.linear_acceleration.x, back.linear_acceleration.y,
                     back.linear_acceleration.z],
                    [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
            _, idx, v = s.from_cdr(raw)
            np.testing.assert_array_equal(v, z[idx])


@pytest.mark.parametrize("frame", ["rotor_shaft", "", "abc", "abcd"])
@pytest.mark.parametrize("names", [["baseline", "pitch_link", "lag_damper", "pitch_bearing",
                                    "moisture"], ["x"], ["ab", "c"]])
def test_probabilities_encoder_is_the_serialized_message(frame, names):
    """The MMAE node's hand-built CDR (prob_cdr) reads back as the typed message, with rclpy
    and with the strict rosbags reader (exact length), whatever the string lengths."""
    import array

    from rclpy.serialization import deserialize_message, serialize_message

    from hums_interfaces.msg import HypothesisProbabilities
    from hums_mmae.nodes.probabilities_encoder import ProbabilitiesEncoder
    from hums_mmae.tools import bagio

    rng = np.random.default_rng(3)
    enc = ProbabilitiesEncoder(frame, names)
    j = len(names)
    for reason in ["", "nonfinite_value", "duplicate_stamp"]:
        stamp = int(rng.integers(0, 2**31 * 10**9))
        p, nres = rng.random(j), rng.random(j)
        ll = np.full(j, np.nan) if reason else rng.standard_normal(j)
        raw = enc.encode(stamp, 3, 4, 600, 88, p, ll, nres, 18, bool(reason), reason)
        m = HypothesisProbabilities()
        sm.ns_to_time(stamp, m.header.stamp)
        m.header.frame_id = frame
        m.run, m.revolution, m.sample, m.phase = 3, 4, 600, 88
        m.hypothesis_names = names
        m.probabilities, m.log_likelihoods = array.array("d", p), array.array("d", ll)
        m.normalized_residuals = array.array("d", nres)
        m.channels_used, m.rejected, m.reject_reason = 18, bool(reason), reason
        assert len(raw) == len(serialize_message(m))  # only the padding bytes may differ
        for back in (deserialize_message(raw, HypothesisProbabilities),
                     bagio.deserialize(raw, "hums_interfaces/msg/HypothesisProbabilities")):
            assert int(back.header.stamp.sec) * 10**9 + int(back.header.stamp.nanosec) == stamp
            assert back.header.frame_id == frame and list(back.hypothesis_names) == names
            assert (back.run, back.revolution, back.sample, back.phase) == (3, 4, 600, 88)
            assert (back.channels_used, bool(back.rejected), back.reject_reason) == \
                (18, bool(reason), reason)
            for got, want in ((back.probabilities, p), (back.log_likelihoods, ll),
                              (back.normalized_residuals, nres)):
                np.testing.assert_array_equal(np.asarray(got), want)


def test_probabilities_encoder_rejects_bad_stamp():
    from hums_mmae.nodes.probabilities_encoder import ProbabilitiesEncoder

    enc = ProbabilitiesEncoder("rotor_shaft", ["a"])
    with pytest.raises(ValueError, match="stamp"):
        enc.encode(-1, 0, 0, 0, 0, [1.0], [0.0], [1.0], 1, False)


@pytest.mark.parametrize("frame", ["rotor_shaft", "abc"])
@pytest.mark.parametrize("j", [1, 2, 5])
def test_probabilities_encoder_joined_pieces_equal_the_field_by_field_bytes(frame, j):
    """The node's path (fixed pieces joined around the arrays) writes the same bytes as the
    field-by-field encoding, for every reason string; arrays of another length take the latter."""
    from hums_mmae.nodes.probabilities_encoder import ProbabilitiesEncoder

    rng = np.random.default_rng(j)
    enc = ProbabilitiesEncoder(frame, [f"h{i}" for i in range(j)])
    for reason in ["", "a", "nonfinite_value", "code_12", ""]:
        arrays = [rng.standard_normal(j) for _ in range(3)]
        stamp = int(rng.integers(0, 2**31 * 10**9))
        sec, nsec = divmod(stamp, 10**9)
        fast = enc.encode(stamp, 1, 2, 3, 4, *arrays, 7, bool(reason), reason)
        assert fast == enc._encode_general(sec, nsec, 1, 2, 3, 4, arrays, 7, bool(reason), reason)
    longer = [rng.standard_normal(j + 1) for _ in range(3)]
    raw = enc.encode(5 * 10**9, 0, 0, 0, 0, *longer, 1, False, "")
    assert raw == enc._encode_general(5, 0, 0, 0, 0, 0, longer, 1, False, "")
    assert len(raw) > len(fast)  # the longer arrays are in it


def test_flight_state_round_trip_rclpy_and_bag_typestore():
    """hums_interfaces/FlightState (issue 27.3): rclpy's CDR and the bag typestore's agree, the
    values (NaN = not measured included) come back, the stamp is integer ns."""
    import math

    from rclpy.serialization import deserialize_message, serialize_message

    from hums_interfaces.msg import FlightState
    from hums_mmae.tools import bagio

    stamp = 1_700_000_000_123_456_789
    for speed, weight in ((141.37, 4188.25), (math.nan, 4170.0)):
        m = FlightState()
        sm.ns_to_time(stamp, m.header.stamp)
        m.header.frame_id = "aircraft"
        m.run, m.indicated_airspeed_kt, m.gross_weight_kg = 7, speed, weight
        m.valid = math.isfinite(speed) and math.isfinite(weight)
        raw = serialize_message(m)
        for back in (deserialize_message(raw, FlightState),
                     bagio.deserialize(raw, "hums_interfaces/msg/FlightState")):
            assert sm.time_to_ns(back.header.stamp) == stamp
            assert back.header.frame_id == "aircraft" and back.run == 7
            np.testing.assert_array_equal([back.indicated_airspeed_kt, back.gross_weight_kg],
                                          [speed, weight])
            assert bool(back.valid) == m.valid
