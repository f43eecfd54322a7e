"""Sensor samples <-> ROS 2 messages (the only ROS-facing file of hums_sensors).

One measurement sample is a vector z (m,) over ``SensorSet.channels`` (SI units, see
``SensorSet.units``) taken at an integer-nanosecond stamp. It travels as one message per
*stream* (topic), all with the same ``header.stamp``:

==========================  ==============================  ======================  =================
stream (key)                topic                           type                    frame_id
==========================  ==============================  ======================  =================
tip                         /hums/sensors/tip               sensor_msgs/JointState  rotor_hub
hub                         /hums/sensors/hub               geometry_msgs/          hub_fixed
                                                            WrenchStamped
accel_<location>            /hums/sensors/accel/<location>  sensor_msgs/Imu         <location>_accel
tacho                       /hums/tacho                     hums_interfaces/Tacho   rotor_shaft
==========================  ==============================  ======================  =================

* tip: ``name`` = the tip channel names, ``position`` = their values (m for flap / lead-lag tip
  displacement, rad for tip pitch); ``velocity`` and ``effort`` empty. JointState has no
  covariance field: the noise sigma per channel is in the truth node's parameters and
  diagnostics.
* hub: non-rotating hub frame (REP-103 body axes: x forward, y left, z up); force in N, torque
  in N m, summed over the blades. WrenchStamped has no covariance field either.
* accel_<location>: one Imu per accelerometer (pilot_seat, wing_tip, hub), frame
  ``<location>_accel`` with the body axes (x longitudinal/forward, y lateral/left, z vertical/up).
  ``linear_acceleration`` in m/s^2 (channels in g are converted with g0 = 9.80665 m/s^2);
  ``linear_acceleration_covariance`` is diagonal with sigma^2 per measured axis. An axis the
  accelerometer does not measure carries 0 with the variance ``UNMEASURED_VARIANCE`` (1e12
  (m/s^2)^2: no information), so the field stays a valid covariance (sensor_msgs/Imu:
  covariance[0] = -1 means "no estimate of this whole field", a per-element -1 is not the
  convention). Orientation and angular velocity are not provided (their covariance[0] = -1).
  Decoding: a stream's own channels are read; a message that marks one of them unmeasured
  (variance >= UNMEASURED_VARIANCE, the per-axis -1 of bags recorded before, or
  covariance[0] = -1 with no positive variance after it: no estimate at all) gives NaN there
  (a missing channel).
* tacho: once per revolution at phase 0 (see ``tacho_to_msg``).

Validation: a message whose channel names are unknown, duplicated or whose arrays have the wrong
length raises ``UnknownChannelError`` / ``ChannelCountError``; a wrong frame_id raises
``FrameIdError``; all are ``SensorMessageError`` (a ``ValueError``). Non-finite values pass
through as they are (NaN = missing channel for the bank); the MMAE node counts them.

This module imports message packages only (no rclpy), so it can be used offline (bag analysis).
"""

from __future__ import annotations

import dataclasses
import functools
import re
import struct
from collections.abc import Iterable, Sequence

import numpy as np

G0 = 9.80665  # standard gravity, m/s^2 per g

TOPIC_PREFIX = "/hums/sensors"
TACHO_TOPIC = "/hums/tacho"
TACHO_FRAME = "rotor_shaft"
# Tacho.run of a pulse from before the flight's first run (the tacho's history, the truth's
# pre-roll: docs/ros.md): uint32's -1. Its revolution_count is the revolutions from it to the
# flight's first sample (1 = the last pulse before it), revolution and sample_index are 0: it
# gives the rotor speed (E16) and its history (E30), never a phase.
TACHO_HISTORY_RUN = 2**32 - 1
TIP_FRAME = "rotor_hub"
HUB_FRAME = "hub_fixed"
AIRCRAFT_FRAME = "aircraft"  # the fuselage CG, body axes: the root of the frames (hums_truth.frames)

# variance of an Imu axis the accelerometer does not measure ((m/s^2)^2; sigma 1e6 m/s^2)
UNMEASURED_VARIANCE = 1e12

SENSOR_KINDS = ("tip", "hub", "accel")
ACCEL_LOCATIONS = ("pilot_seat", "wing_tip", "hub")


class SensorMessageError(ValueError):
    """A sensor message or sample does not match the configured channels."""


class UnknownChannelError(SensorMessageError):
    """A channel name that the sensor set does not have (or a duplicated one)."""


class ChannelCountError(SensorMessageError):
    """An array whose length does not match the channels it should carry."""


class FrameIdError(SensorMessageError):
    """A message whose header.frame_id is not the stream's frame."""


def accel_frame(location: str) -> str:
    """frame_id of the accelerometer at ``location`` (one of ACCEL_LOCATIONS)."""
    return f"{location}_accel"


# ----------------------------------------------------------------------------- time
def ns_to_time(ns: int, out=None):
    """int nanoseconds -> builtin_interfaces/Time (filled into ``out`` if given)."""
    from builtin_interfaces.msg import Time

    ns = int(ns)
    if not 0 <= ns < 2**31 * 1_000_000_000:  # builtin_interfaces/Time.sec is an int32
        raise ValueError(f"stamp must be in [0, 2^31 s) as ns, got {ns}")
    t = Time() if out is None else out
    t.sec, t.nanosec = divmod(ns, 1_000_000_000)
    return t


def time_to_ns(t) -> int:
    """builtin_interfaces/Time -> int nanoseconds."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


# ----------------------------------------------------------------------------- CDR reading
# ROS 2 / Fast DDS plain CDR: a 4-byte encapsulation header (0x0001 = little endian), then the
# fields with natural alignment relative to the end of that header.
_CDR_BASE = 4
_STAMP = struct.Struct("<iI")


_ENCAP = b"\x00\x01\x00\x00"
_ENCAP_LE = np.frombuffer(_ENCAP[:2], dtype="V2")[0]  # CDR little endian: what from_cdr reads


def _pad(buf: bytes, n: int) -> bytes:
    """Zero padding of a buffer that starts at payload offset 8 (after the stamp)."""
    r = (len(buf) + 8) % n
    return buf + b"\0" * (n - r if r else 0)


def _align(pos: int, n: int) -> int:
    r = (pos - _CDR_BASE) % n
    return pos + (n - r if r else 0)


def _cdr_check(raw) -> None:
    if len(raw) < 12 or raw[0] != 0 or raw[1] != 1:
        raise SensorMessageError("not little-endian plain CDR (encapsulation 0x0001)")


def _cdr_string(raw, pos):
    pos = _align(pos, 4)
    (n,) = struct.unpack_from("<I", raw, pos)
    pos += 4
    if n == 0 or pos + n > len(raw):
        raise SensorMessageError("string runs past the end of the message")
    return pos + n, bytes(raw[pos:pos + n - 1]).decode()


def _cdr_header(raw):
    """std_msgs/Header -> (stamp_ns, frame_id, position after it)."""
    _cdr_check(raw)
    sec, nsec = struct.unpack_from("<iI", raw, _CDR_BASE)
    pos, frame = _cdr_string(raw, _CDR_BASE + 8)
    if sec < 0:
        raise SensorMessageError(f"negative stamp {sec} s")
    return sec * 1_000_000_000 + nsec, frame, pos


def _cdr_strings(raw, pos):
    pos = _align(pos, 4)
    (n,) = struct.unpack_from("<I", raw, pos)
    pos += 4
    if n > len(raw):
        raise SensorMessageError("string sequence longer than the message")
    out = []
    for _ in range(n):
        pos, v = _cdr_string(raw, pos)
        out.append(v)
    return pos, out


def _cdr_doubles(raw, pos):
    pos = _align(pos, 4)
    (n,) = struct.unpack_from("<I", raw, pos)
    pos += 4
    if n:
        pos = _align(pos, 8)
    if pos + 8 * n > len(raw):
        raise SensorMessageError("double sequence runs past the end of the message")
    return pos + 8 * n, np.frombuffer(raw, dtype="<f8", count=n, offset=pos).astype(float)


def _cdr_fixed(raw, pos, n):
    pos = _align(pos, 8)
    if pos + 8 * n > len(raw):
        raise SensorMessageError("message shorter than its fixed fields")
    return np.frombuffer(raw, dtype="<f8", count=n, offset=pos).astype(float)


# ----------------------------------------------------------------------------- channel mapping
_HUB_FIELDS = ("force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z")
_HUB_PATTERNS = [(re.compile(p), i) for i, p in enumerate(
    (r"f_?x", r"f_?y", r"f_?z", r"m_?x", r"m_?y", r"m_?z"))]
_LOC_PATTERNS = [(re.compile(p), loc) for p, loc in (
    (r"pilot", "pilot_seat"), (r"wing", "wing_tip"), (r"hub", "hub"))]
_AXIS_PATTERNS = [(re.compile(p), ax) for p, ax in (
    (r"(vert|_z$|_z_|^z_)", 2), (r"(lat|_y$|_y_|^y_)", 1), (r"(lon|_x$|_x_|^x_)", 0))]


def _kind_of(channel: str) -> str:
    c = channel.lower()
    if c.startswith("tip"):
        return "tip"
    if c.startswith("hub_") and not c.startswith(("hub_acc", "hub_a_")):
        return "hub"
    if c.startswith(("acc", "a_")) or "acc" in c:
        return "accel"
    raise UnknownChannelError(f"cannot tell the sensor of channel {channel!r} (expected a tip_*, "
                              f"hub_* or acc* name)")


def _hub_slot(channel: str) -> int:
    c = channel.lower()
    for pat, i in _HUB_PATTERNS:
        if pat.search(c):
            return i
    raise UnknownChannelError(f"hub channel {channel!r} names none of Fx, Fy, Fz, Mx, My, Mz")


def _accel_slot(channel: str) -> tuple[str, int]:
    c = channel.lower()
    loc = next((loc for pat, loc in _LOC_PATTERNS if pat.search(c)), None)
    axis = next((ax for pat, ax in _AXIS_PATTERNS if pat.search(c)), None)
    if loc is None or axis is None:
        raise UnknownChannelError(
            f"accelerometer channel {channel!r}: need a location (pilot, wing, hub) and an axis "
            f"(vert/z, lat/y, lon/x) in the name")
    return loc, axis


def _group_indices(groups, channels) -> dict[str, np.ndarray]:
    """SensorSet.groups (name -> slice | index sequence) -> name -> index array."""
    out = {}
    for name, sel in dict(groups).items():
        idx = np.arange(len(channels))[sel] if isinstance(sel, slice) else np.asarray(sel, int)
        out[str(name)] = np.atleast_1d(idx).astype(np.intp)
    return out


# ----------------------------------------------------------------------------- streams
@dataclasses.dataclass(frozen=True)
class Stream:
    """One sensor topic: which channels of z it carries and how they sit in the message."""

    key: str  # "tip", "hub", "accel_pilot_seat", ...
    kind: str  # "tip" | "hub" | "accel"
    topic: str
    frame_id: str
    indices: np.ndarray  # (k,) positions in the full channel vector
    channels: tuple  # (k,) channel names
    slots: np.ndarray  # (k,) hub: field 0..5; accel: axis 0..2; tip: 0..k-1
    sigma: np.ndarray  # (k,) noise standard deviation in SI channel units
    scale: np.ndarray  # (k,) message value = scale * channel value (g -> m/s^2)

    @property
    def msg_type(self):
        if self.kind == "tip":
            from sensor_msgs.msg import JointState
            return JointState
        if self.kind == "hub":
            from geometry_msgs.msg import WrenchStamped
            return WrenchStamped
        from sensor_msgs.msg import Imu
        return Imu

    @property
    def type_name(self) -> str:
        return {"tip": "sensor_msgs/msg/JointState", "hub": "geometry_msgs/msg/WrenchStamped",
                "accel": "sensor_msgs/msg/Imu"}[self.kind]

    # -- to message
    def to_msg(self, values, stamp_ns: int):
        """values (k,) in channel units (the stream's channels, in order) -> message."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape[0] != len(self.indices):
            raise ChannelCountError(f"{self.key}: expected {len(self.indices)} values "
                                    f"{self.channels}, got {v.shape[0]}")
        msg = self.msg_type()
        ns_to_time(stamp_ns, msg.header.stamp)
        msg.header.frame_id = self.frame_id
        v = v * self.scale
        if self.kind == "tip":
            msg.name = list(self.channels)
            msg.position = v.tolist()
        elif self.kind == "hub":
            w = [0.0] * 6
            for s, x in zip(self.slots.tolist(), v.tolist()):
                w[s] = x
            f, t = msg.wrench.force, msg.wrench.torque
            f.x, f.y, f.z, t.x, t.y, t.z = w
        else:
            a = [0.0] * 3
            for s, x in zip(self.slots.tolist(), v.tolist()):
                a[s] = x
            la = msg.linear_acceleration
            la.x, la.y, la.z = a
            msg.linear_acceleration_covariance = self._accel_covariance.tolist()
            oc = [0.0] * 9
            oc[0] = -1.0
            msg.orientation_covariance = oc
            msg.angular_velocity_covariance = oc
        return msg

    # -- to serialized bytes (the truth node's hot path)
    def to_cdr(self, values, stamp_ns: int) -> bytes:
        """values (k,) -> the CDR bytes of ``to_msg(values, stamp_ns)`` (publish them raw)."""
        v = np.asarray(values, dtype="<f8").reshape(-1)
        if v.shape[0] != len(self.indices):
            raise ChannelCountError(f"{self.key}: expected {len(self.indices)} values "
                                    f"{self.channels}, got {v.shape[0]}")
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        if not 0 <= sec < 2**31:
            raise ValueError(f"stamp must be in [0, 2^31 s) as ns, got {stamp_ns}")
        head, tail, layout = self._cdr_template
        v = v * self.scale
        if self.kind == "tip":
            body = v.tobytes()
        elif self.kind == "hub":
            w = np.zeros(6)
            w[self.slots] = v
            body = w.tobytes()
        else:
            a = np.zeros(3)
            a[self.slots] = v
            body = a.tobytes()
        return b"".join((_ENCAP, struct.pack("<iI", sec, nsec), head, body, tail))

    @functools.cached_property
    def _cdr_template(self):
        """(bytes after the stamp up to the values, bytes after the values, kind)."""
        def string(buf, text):
            b = text.encode() + b"\0"
            return _pad(buf, 4) + struct.pack("<I", len(b)) + b

        head = string(b"", self.frame_id)  # positions relative to the stamp's end (offset 12)
        if self.kind == "tip":
            head = _pad(head, 4) + struct.pack("<I", len(self.channels))
            for c in self.channels:
                head = string(head, c)
            head = _pad(head, 4) + struct.pack("<I", len(self.channels))
            head = _pad(head, 8)
            # velocity[], effort[] empty: two zero counts (what Fast DDS puts on the wire; no
            # alignment padding for an empty double sequence)
            tail = struct.pack("<II", 0, 0)
            return head, tail, "tip"
        if self.kind == "hub":
            return _pad(head, 8), b"", "hub"
        cov_a = self._accel_covariance
        not_given = np.zeros(9)
        not_given[0] = -1.0
        head = _pad(head, 8) + np.array([0.0, 0.0, 0.0, 1.0]).tobytes() + not_given.tobytes() \
            + np.zeros(3).tobytes() + not_given.tobytes()
        return head, cov_a.tobytes(), "accel"

    @functools.cached_property
    def _accel_covariance(self) -> np.ndarray:
        """(9,) linear_acceleration_covariance: sigma^2 on a measured axis, UNMEASURED_VARIANCE
        on the others, 0 off the diagonal."""
        cov = np.zeros(9)
        cov[[0, 4, 8]] = UNMEASURED_VARIANCE
        for s, sg in zip(self.slots.tolist(), (self.sigma * self.scale).tolist()):
            cov[4 * s] = sg * sg
        return cov

    def _accel_values(self, a, cov) -> np.ndarray:
        """The stream's channels from an Imu's acceleration (3,) and its covariance (9,): NaN
        where the message says the axis is not measured (module docstring, decoding)."""
        cov = np.asarray(cov, dtype=float)
        diag = cov[[0, 4, 8]]
        v = np.asarray(a, dtype=float)[self.slots] / self.scale
        if cov[0] == -1.0 and not (diag[1:] > 0).any():  # no estimate of the field at all
            return np.full(len(self.slots), np.nan)
        unmeasured = (diag >= UNMEASURED_VARIANCE) | (diag == -1.0)
        return np.where(unmeasured[self.slots], np.nan, v)

    # -- from message
    def from_msg(self, msg, check_frame: bool = True) -> tuple[int, np.ndarray, np.ndarray]:
        """message -> (stamp_ns, indices into z, values in channel units).

        A JointState may carry a subset of the tip channels (in any order); the indices say which.
        """
        if check_frame and msg.header.frame_id != self.frame_id:
            raise FrameIdError(f"{self.topic}: frame_id {msg.header.frame_id!r}, expected "
                               f"{self.frame_id!r}")
        stamp = time_to_ns(msg.header.stamp)
        if self.kind == "tip":
            names = list(msg.name)
            pos = msg.position
            if len(pos) != len(names):
                raise ChannelCountError(f"{self.topic}: {len(names)} names but {len(pos)} "
                                        f"positions")
            if names == list(self.channels):
                return stamp, self.indices, np.asarray(pos, dtype=float) / self.scale
            lookup = self._name_lookup
            try:
                local = [lookup[n] for n in names]
            except KeyError as e:
                raise UnknownChannelError(f"{self.topic}: unknown channel {e.args[0]!r} (known: "
                                          f"{', '.join(self.channels)})") from None
            if len(set(local)) != len(local):
                raise UnknownChannelError(f"{self.topic}: duplicated channel names {names}")
            local = np.asarray(local, dtype=np.intp)
            return stamp, self.indices[local], np.asarray(pos, dtype=float) / self.scale[local]
        if self.kind == "hub":
            f, t = msg.wrench.force, msg.wrench.torque
            w = np.array((f.x, f.y, f.z, t.x, t.y, t.z))
            return stamp, self.indices, w[self.slots] / self.scale
        la = msg.linear_acceleration
        return stamp, self.indices, self._accel_values((la.x, la.y, la.z),
                                                       msg.linear_acceleration_covariance)

    @property
    def _name_lookup(self) -> dict:
        return {n: i for i, n in enumerate(self.channels)}

    @functools.cached_property
    def _cdr_fast(self):
        """(end of the fixed bytes, those bytes, offset of the values, how many, minimum
        length): what a message of this stream written by ``to_cdr`` (or Fast DDS: zero
        padding) has after its stamp, up to its values; for tip the frame, the channel names
        in order and the positions' count, else the frame."""
        head, _, kind = self._cdr_template
        if kind == "tip":
            fixed, skip, count, size = head, 0, len(self.channels), len(self.channels)
        else:
            fixed = _pad(head[:4 + len(self.frame_id.encode()) + 1], 8)  # the frame string
            skip, count, size = (0, 6, 6) if kind == "hub" else (25, 3, 37)
        start = 12 + len(fixed)
        return start, fixed, start + 8 * skip, count, start + 8 * size

    @functools.cached_property
    def _cdr_cov(self):
        """accel: (offset, bytes) of the linear_acceleration_covariance ``to_cdr`` writes (the
        fast paths take a message that has it; any other is decoded whole, _accel_values
        reading which axes it marks unmeasured); else None."""
        if self.kind != "accel":
            return None
        return self._cdr_fast[2] + 24, self._accel_covariance.tobytes()

    # -- from serialized bytes (the MMAE node's hot path: no message objects are built)
    def from_cdr_block(self, raws) -> tuple[np.ndarray, np.ndarray] | None:
        """Messages of this stream at once -> (stamps ns (k,) int64, values (k, channels) in
        channel units), or None unless every one has the layout of ``from_cdr``'s fast path
        (the same length, the expected bytes up to its values, a non-negative stamp): the
        caller then reads them one by one with ``from_cdr``, which names what is wrong. The
        block is one structured view of the joined bytes (the MMAE node's batched intake)."""
        n = len(raws)
        length = len(raws[0])
        blob = b"".join(raws)
        if len(blob) != n * length or length < self._cdr_fast[4]:
            return None
        layout = self._cdr_block_layouts.get(length)
        if layout is None:
            layout = self._cdr_block_layouts[length] = self._cdr_block_layout(length)
        dtype, head = layout
        rec = np.frombuffer(blob, dtype=dtype)
        if not ((rec["enc"] == _ENCAP_LE).all() and (rec["head"] == head).all()) \
                or (rec["sec"] < 0).any():
            return None
        if self._cdr_cov is not None and not (
                rec["cov"] == np.frombuffer(self._cdr_cov[1], dtype="V72")[0]).all():
            return None  # another covariance: decoded one by one (_accel_values)
        stamps = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"]
        v = rec["values"] if self.kind == "tip" else rec["values"][:, self.slots]
        return stamps, v / self.scale

    @functools.cached_property
    def _cdr_block_layouts(self) -> dict:
        return {}  # message length -> _cdr_block_layout (a stream has one or two lengths)

    def _cdr_block_layout(self, length: int):
        """(structured dtype of one message of ``length`` bytes, the bytes it must have
        between the stamp and the values as a numpy void): encapsulation | stamp | fixed |
        values | the rest."""
        end, fixed, at, count, _ = self._cdr_fast
        fields = {"names": ["enc", "sec", "nsec", "head", "values"],
                  "formats": ["V2", "<i4", "<u4", f"V{end - 12}", ("<f8", (count,))],
                  "offsets": [0, _CDR_BASE, _CDR_BASE + 4, 12, at], "itemsize": length}
        if self._cdr_cov is not None:  # accel: the covariance after the values
            fields["names"].append("cov")
            fields["formats"].append("V72")
            fields["offsets"].append(self._cdr_cov[0])
        return np.dtype(fields), np.frombuffer(fixed, dtype=f"V{end - 12}")[0]

    def from_cdr(self, raw, check_frame: bool = True) -> tuple[int, np.ndarray, np.ndarray]:
        """Like ``from_msg`` but straight from the CDR bytes of a raw subscription.

        Reads only what the stream needs; raises the same named errors, and
        ``SensorMessageError`` for bytes that are not a well-formed message of the type.
        A message whose bytes up to its values are the expected ones (``_cdr_fast``: the
        frame, for tip the channel names in order) is read at the known offsets without
        decoding its strings; any other goes through the full decoding."""
        end, fixed, at, count, size = self._cdr_fast
        cov = self._cdr_cov
        if raw[12:end] == fixed and len(raw) >= size and raw[:2] == b"\x00\x01" and (
                cov is None or raw[cov[0]:cov[0] + 72] == cov[1]):
            sec, nsec = _STAMP.unpack_from(raw, _CDR_BASE)
            if sec >= 0:
                v = np.frombuffer(raw, dtype="<f8", count=count, offset=at)
                return (sec * 1_000_000_000 + nsec, self.indices,
                        (v if self.kind == "tip" else v[self.slots]) / self.scale)
        try:
            stamp, frame, pos = _cdr_header(raw)
            if check_frame and frame != self.frame_id:
                raise FrameIdError(f"{self.topic}: frame_id {frame!r}, expected {self.frame_id!r}")
            if self.kind == "tip":
                pos, names = _cdr_strings(raw, pos)
                pos, values = _cdr_doubles(raw, pos)
                if len(values) != len(names):
                    raise ChannelCountError(f"{self.topic}: {len(names)} names but {len(values)} "
                                            f"positions")
                if names == list(self.channels):
                    return stamp, self.indices, values / self.scale
                lookup = self._name_lookup
                try:
                    local = [lookup[n] for n in names]
                except KeyError as e:
                    raise UnknownChannelError(f"{self.topic}: unknown channel {e.args[0]!r} "
                                              f"(known: {', '.join(self.channels)})") from None
                if len(set(local)) != len(local):
                    raise UnknownChannelError(f"{self.topic}: duplicated channel names {names}")
                local = np.asarray(local, dtype=np.intp)
                return stamp, self.indices[local], values / self.scale[local]
            if self.kind == "hub":
                w = _cdr_fixed(raw, pos, 6)
                return stamp, self.indices, w[self.slots] / self.scale
            # Imu: orientation (4) + cov (9) + angular velocity (3) + cov (9), then the acceleration
            imu = _cdr_fixed(raw, pos, 37)  # (+ its covariance: the whole message)
            return stamp, self.indices, self._accel_values(imu[25:28], imu[28:37])
        except (struct.error, UnicodeDecodeError, ValueError) as e:
            if isinstance(e, SensorMessageError):
                raise
            raise SensorMessageError(f"{self.topic}: malformed {self.type_name}: {e}") from None


class SensorCodec:
    """All streams of a sensor set; z (m,) <-> one message per stream.

    Build with ``SensorCodec.from_sensor_set(sensors)`` or directly from channel names (and
    optionally sigma, units, groups as ``SensorSet`` has them).
    """

    def __init__(self, channels: Sequence[str], sigma=None, units=None, groups=None):
        self.channels = tuple(str(c) for c in channels)
        m = len(self.channels)
        if m == 0:
            raise ChannelCountError("a sensor set needs at least one channel")
        if len(set(self.channels)) != m:
            raise UnknownChannelError(f"duplicated channel names in {self.channels}")
        self.sigma = np.zeros(m) if sigma is None else np.asarray(sigma, dtype=float).reshape(-1)
        if self.sigma.shape != (m,):
            raise ChannelCountError(f"sigma has {self.sigma.shape[0]} entries for {m} channels")
        self.units = tuple(units) if units is not None else ("",) * m
        if len(self.units) != m:
            raise ChannelCountError(f"units has {len(self.units)} entries for {m} channels")
        kind = [None] * m
        if groups:
            for name, idx in _group_indices(groups, self.channels).items():
                k = name if name in SENSOR_KINDS else _kind_of(self.channels[idx[0]])
                for i in idx:
                    kind[i] = k
        for i, c in enumerate(self.channels):
            if kind[i] is None:
                kind[i] = _kind_of(c)
        streams: list[Stream] = []
        for k in SENSOR_KINDS:
            idx = [i for i in range(m) if kind[i] == k]
            if not idx:
                continue
            if k == "tip":
                streams.append(self._stream("tip", k, f"{TOPIC_PREFIX}/tip", TIP_FRAME, idx,
                                            list(range(len(idx)))))
            elif k == "hub":
                slots = [_hub_slot(self.channels[i]) for i in idx]
                self._check_unique(slots, idx, "hub")
                streams.append(self._stream("hub", k, f"{TOPIC_PREFIX}/hub", HUB_FRAME, idx, slots))
            else:
                by_loc: dict[str, list] = {}
                for i in idx:
                    loc, ax = _accel_slot(self.channels[i])
                    by_loc.setdefault(loc, []).append((i, ax))
                for loc in sorted(by_loc, key=lambda s: (ACCEL_LOCATIONS + (s,)).index(s)):
                    ii = [i for i, _ in by_loc[loc]]
                    sl = [a for _, a in by_loc[loc]]
                    self._check_unique(sl, ii, f"accelerometer {loc}")
                    streams.append(self._stream(f"accel_{loc}", k, f"{TOPIC_PREFIX}/accel/{loc}",
                                                accel_frame(loc), ii, sl))
        self.streams = tuple(streams)
        self._by_key = {s.key: s for s in self.streams}
        self._by_topic = {s.topic: s for s in self.streams}

    def _check_unique(self, slots, idx, what):
        if len(set(slots)) != len(slots):
            raise UnknownChannelError(f"{what}: channels {[self.channels[i] for i in idx]} map to "
                                      f"the same message field")

    def _stream(self, key, kind, topic, frame, idx, slots) -> Stream:
        idx = np.asarray(idx, dtype=np.intp)
        scale = np.array([G0 if kind == "accel" and self.units[i].strip().lower() == "g" else 1.0
                          for i in idx])
        return Stream(key=key, kind=kind, topic=topic, frame_id=frame, indices=idx,
                      channels=tuple(self.channels[i] for i in idx),
                      slots=np.asarray(slots, dtype=np.intp), sigma=self.sigma[idx], scale=scale)

    @classmethod
    def from_sensor_set(cls, sensors) -> SensorCodec:
        return cls(sensors.channels, sigma=getattr(sensors, "sigma", None),
                   units=getattr(sensors, "units", None), groups=getattr(sensors, "groups", None))

    # -- look-up
    @property
    def n_channels(self) -> int:
        return len(self.channels)

    @property
    def topics(self) -> tuple:
        return tuple(s.topic for s in self.streams)

    def stream(self, key_or_topic: str) -> Stream:
        s = self._by_key.get(key_or_topic) or self._by_topic.get(key_or_topic)
        if s is None:
            raise UnknownChannelError(f"no sensor stream {key_or_topic!r} (have "
                                      f"{', '.join(self._by_key)})")
        return s

    def select(self, names: Iterable[str]) -> np.ndarray:
        """Channel names -> index array (UnknownChannelError for a name not in the set)."""
        lookup = {c: i for i, c in enumerate(self.channels)}
        try:
            return np.array([lookup[n] for n in names], dtype=np.intp)
        except KeyError as e:
            raise UnknownChannelError(f"unknown channel {e.args[0]!r}") from None

    # -- whole samples
    def to_msgs(self, z, stamp_ns: int) -> list:
        """z (m,) -> [(stream, msg), ...] in stream order, all stamped ``stamp_ns``."""
        z = np.asarray(z, dtype=float).reshape(-1)
        if z.shape[0] != self.n_channels:
            raise ChannelCountError(f"sample has {z.shape[0]} values for {self.n_channels} "
                                    f"channels {self.channels}")
        return [(s, s.to_msg(z[s.indices], stamp_ns)) for s in self.streams]

    def from_msg(self, key_or_topic: str, msg, check_frame: bool = True):
        """(stamp_ns, indices, values) of one stream's message."""
        return self.stream(key_or_topic).from_msg(msg, check_frame)

    def from_cdr(self, key_or_topic: str, raw, check_frame: bool = True):
        """(stamp_ns, indices, values) of one stream's serialized message."""
        return self.stream(key_or_topic).from_cdr(raw, check_frame)

    def from_msgs(self, msgs: dict) -> tuple[int, np.ndarray]:
        """{key or topic: msg} with one common stamp -> (stamp_ns, z (m,)); absent channels NaN."""
        z = np.full(self.n_channels, np.nan)
        stamp = None
        for key, msg in msgs.items():
            t, idx, v = self.from_msg(key, msg)
            if stamp is not None and t != stamp:
                raise SensorMessageError(f"messages of one sample have different stamps "
                                         f"({stamp} and {t} ns)")
            stamp = t
            z[idx] = v
        if stamp is None:
            raise SensorMessageError("no messages")
        return stamp, z


# ----------------------------------------------------------------------------- tacho
@dataclasses.dataclass(frozen=True)
class TachoPulse:
    stamp_ns: int
    run: int
    revolution: int  # within the run
    revolution_count: int  # since the flight started
    sample_index: int  # flight-wide index of the phase-0 sample
    samples_per_rev: int
    revs_per_run: int
    rotor_speed_rad_s: float

    @property
    def before_flight(self) -> bool:
        """A pulse of the tacho's history before the flight's first run (TACHO_HISTORY_RUN)."""
        return self.run == TACHO_HISTORY_RUN

    @property
    def dt_ns(self) -> float:
        """Nominal sample spacing in ns."""
        return 2e9 * np.pi / (self.rotor_speed_rad_s * self.samples_per_rev)


def tacho_to_msg(pulse: TachoPulse):
    from hums_interfaces.msg import Tacho

    if pulse.samples_per_rev < 1 or pulse.revs_per_run < 1:
        raise SensorMessageError(f"tacho: samples_per_rev and revs_per_run must be >= 1: {pulse}")
    if not (np.isfinite(pulse.rotor_speed_rad_s) and pulse.rotor_speed_rad_s > 0):
        raise SensorMessageError(f"tacho: rotor speed must be finite and > 0: {pulse}")
    msg = Tacho()
    ns_to_time(pulse.stamp_ns, msg.header.stamp)
    msg.header.frame_id = TACHO_FRAME
    msg.run, msg.revolution = int(pulse.run), int(pulse.revolution)
    msg.revolution_count, msg.sample_index = int(pulse.revolution_count), int(pulse.sample_index)
    msg.samples_per_rev, msg.revs_per_run = int(pulse.samples_per_rev), int(pulse.revs_per_run)
    msg.rotor_speed_rad_s = float(pulse.rotor_speed_rad_s)
    return msg


def tacho_from_msg(msg) -> TachoPulse:
    p = TachoPulse(stamp_ns=time_to_ns(msg.header.stamp), run=int(msg.run),
                   revolution=int(msg.revolution), revolution_count=int(msg.revolution_count),
                   sample_index=int(msg.sample_index), samples_per_rev=int(msg.samples_per_rev),
                   revs_per_run=int(msg.revs_per_run),
                   rotor_speed_rad_s=float(msg.rotor_speed_rad_s))
    if p.samples_per_rev < 1 or p.revs_per_run < 1 or p.revolution >= p.revs_per_run:
        raise SensorMessageError(f"tacho: inconsistent pulse {p}")
    if not (np.isfinite(p.rotor_speed_rad_s) and p.rotor_speed_rad_s > 0):
        raise SensorMessageError(f"tacho: rotor speed must be finite and > 0, got "
                                 f"{p.rotor_speed_rad_s}")
    return p


def tf_message(transforms, stamp_ns: int):
    """tf2_msgs/TFMessage of static ``transforms`` (objects with ``parent``, ``child``,
    ``translation`` (x, y, z) [m] and ``rotation`` (x, y, z, w): hums_truth.frames'
    StaticTransform) stamped ``stamp_ns``. ImportError without tf2_msgs (the PyPI ROS 2 wheels
    have none; make setup builds it into the project venv). Message conversion lives here, so
    the frames' model (hums_truth.frames) stays free of ROS."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    msgs = []
    for tr in transforms:
        m = TransformStamped()
        ns_to_time(stamp_ns, m.header.stamp)
        m.header.frame_id, m.child_frame_id = tr.parent, tr.child
        t, q = m.transform.translation, m.transform.rotation
        t.x, t.y, t.z = tr.translation
        q.x, q.y, q.z, q.w = tr.rotation
        msgs.append(m)
    return TFMessage(transforms=msgs)
