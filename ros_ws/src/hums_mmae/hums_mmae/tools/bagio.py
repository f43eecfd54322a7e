"""rosbag2 (MCAP storage) reading and writing helpers, rclpy-free (rosbags + its typestore).

* ``typestore()``: the ROS 2 Jazzy typestore with the hums_interfaces messages registered from
  their .msg text (installed share directory, or the source tree).
* ``BagWriter``: rosbag2 directory with one .mcap file; small chunks that are closed and flushed
  to disk every ``chunk_bytes`` / ``flush_period_s`` so a bag cut off by ``kill -9`` stays
  readable up to its last complete chunk.
* ``read_bag(path)``: (topic, type, log_time_ns, raw CDR) in log-time order, from a complete bag
  (rosbags AnyReader) or, when metadata.yaml or the MCAP summary/footer is missing (crash), by a
  tolerant scan of the complete records of the .mcap file.
* ``recover_bag(path)``: rewrite a cut-off bag into a complete one (metadata.yaml, summary),
  readable by every rosbag2/MCAP tool.

A *flight directory* (what ``hums fly`` writes: ``bag/``, ``logs/``, ``flight.json``) is accepted
wherever a bag path is: ``resolve_bag`` finds the bag inside it.
"""

from __future__ import annotations

import dataclasses
import struct
import time
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_DATA_END = 0x0F

CUSTOM_MSGS = ("Tacho", "HypothesisProbabilities", "RevolutionDecision", "GroundStationVerdict",
               "FlightState", "RunEvidence", "SeverityEstimate", "OnsetEstimate",
               "MaintenanceAdvisory")


class BagError(RuntimeError):
    """A bag that cannot be opened or read."""


# ----------------------------------------------------------------------------- types
def interface_msg_dir() -> Path:
    """Directory with the hums_interfaces .msg files (ament index share, else the source)."""
    from hums_runtime import environment

    try:
        d = environment.package_share("hums_interfaces") / "msg"
    except FileNotFoundError as e:
        raise BagError(f"hums_interfaces .msg files not found: {e}") from None
    if not (d / "Tacho.msg").exists():
        raise BagError(f"hums_interfaces .msg files not found in {d} (run scripts/setup.sh)")
    return d


@lru_cache(maxsize=1)
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    d = interface_msg_dir()
    types = {}
    for name in CUSTOM_MSGS:
        if not (d / f"{name}.msg").exists():  # an interfaces install older than the type
            continue
        types.update(get_types_from_msg((d / f"{name}.msg").read_text(),
                                        f"hums_interfaces/msg/{name}"))
    store.register(types)
    return store


def deserialize(raw: bytes, type_name: str, store=None):
    """CDR bytes -> rosbags message object (attribute access like the rclpy classes); a type the
    typestore does not know is a BagError (one line, issue 28.4), never a module to import."""
    store = typestore() if store is None else store
    if type_name not in store.fielddefs:
        raise BagError(f"unknown message type {str(type_name)[:80]!r} (not a ROS 2 Jazzy or "
                       "hums_interfaces message)")
    try:
        return store.deserialize_cdr(raw, type_name)
    except Exception as e:  # noqa: BLE001 - bytes that are not this type: one line
        raise BagError(f"a {type_name} message that does not deserialize "
                       f"({type(e).__name__}: {(str(e).splitlines() or [''])[0][:120]})") from None


def bag_typestore(path):
    """The typestore to read a bag with: its own embedded definitions of its types (what rosbags'
    AnyReader reads from the bag: a bag recorded by an older hums_interfaces reads with the
    definitions it was recorded with, never with today's), else (a cut-off bag, a bag without
    definitions) ROS 2 Jazzy + today's hums_interfaces. Definitions are data: nothing is
    imported."""
    bag = resolve_bag(path)
    if not _is_complete(bag):
        return typestore()

    def read():
        from rosbags.highlevel import AnyReader

        with AnyReader([bag], default_typestore=typestore()) as reader:
            return reader.typestore
    return _readable(bag, read)


def check_system_type(topic: str, type_name: str) -> None:
    """A system topic recorded under another type than the system's is refused (BagError)."""
    from hums_runtime import system_topics

    want = system_topics.SYSTEM_TOPIC_TYPES.get(system_topics.contract_name(topic))  # any ns
    if want is not None and type_name != want:
        raise BagError(f"recorded as {str(type_name)[:80]!r}, the system type is {want}; "
                       "refused")


def serialize(msg, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name))


# ----------------------------------------------------------------------------- paths
def resolve_bag(path) -> Path:
    """A rosbag2 directory, a flight directory holding one (bag/), or an .mcap file's folder."""
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        return p.parent
    if (p / "bag").is_dir():
        return p / "bag"
    if p.is_dir():
        return p
    raise BagError(f"no bag at {p}")


# ----------------------------------------------------------------------------- QoS (issue 29.4)
# rosbag2 (Jazzy, metadata version 9) records every topic's offered QoS profiles: in
# metadata.yaml as a list of maps, in the MCAP channel's metadata as the key
# ``offered_qos_profiles`` whose value is that list as a YAML string (rosbag2_storage
# serialize_rclcpp_qos_vector: yaml-cpp's block style, the keys in the order below, policies by
# name, durations as {sec, nsec}). ``rosbag2 play`` offers the recorded profile again: a
# TRANSIENT_LOCAL topic replays latched.
ROS_DISTRO = "jazzy"
_QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan",
             "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")


def offered_qos(profile):
    """An rclpy QoSProfile (read by attribute, nothing imported from rclpy) -> the rosbags Qos
    a bag records: each policy by its name, each duration as {sec, nsec} (0 = rmw's
    'unspecified', the profile's own value: replayed as it was offered)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def policy(enum, value):
        return enum.__members__.get(getattr(value, "name", str(value)).upper(), enum.UNKNOWN)

    def duration(d):
        ns = int(getattr(d, "nanoseconds", 0))
        return QosTime(*divmod(ns, 1_000_000_000))

    return Qos(policy(QosHistory, profile.history), int(profile.depth),
               policy(QosReliability, profile.reliability),
               policy(QosDurability, profile.durability), duration(profile.deadline),
               duration(profile.lifespan), policy(QosLiveliness, profile.liveliness),
               duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def qos_yaml(profiles) -> str:
    """rosbags Qos profiles -> the MCAP channel's ``offered_qos_profiles`` string exactly as
    rosbag2 Jazzy writes it (YAML::Dump of the sequence: '[]' when empty, no final newline)."""
    if not profiles:
        return "[]"
    lines = []
    for q in profiles:
        values = {"history": q.history.name.lower(), "depth": q.depth,
                  "reliability": q.reliability.name.lower(),
                  "durability": q.durability.name.lower(), "deadline": q.deadline,
                  "lifespan": q.lifespan, "liveliness": q.liveliness.name.lower(),
                  "liveliness_lease_duration": q.liveliness_lease_duration,
                  "avoid_ros_namespace_conventions": q.avoid_ros_namespace_conventions}
        for i, key in enumerate(_QOS_KEYS):
            v, lead = values[key], "- " if i == 0 else "  "
            if isinstance(v, tuple):  # QosTime
                lines += [f"{lead}{key}:", f"    sec: {v.sec}", f"    nsec: {v.nsec}"]
            else:
                lines.append(f"{lead}{key}: {str(v).lower() if isinstance(v, bool) else v}")
    return "\n".join(lines)


def recorded_qos(path) -> dict:
    """topic -> the offered QoS profiles the bag records (rosbags Qos; [] for a topic recorded
    without them: a bag of an older recorder), for a complete or a cut-off bag."""
    bag = resolve_bag(path)

    def read():
        if _is_complete(bag):
            from rosbags.highlevel import AnyReader

            out: dict = {}
            with AnyReader([bag], default_typestore=typestore()) as reader:
                for c in reader.connections:
                    out.setdefault(c.topic, []).extend(
                        getattr(c.ext, "offered_qos_profiles", None) or [])
            return out
        from rosbags.rosbag2.metadata import parse_qos

        out = {}
        for f in mcap_files(bag):
            meta: dict = {}
            channels, _, _ = scan_mcap(f, channel_metadata=meta)
            for cid, (topic, _typ) in channels.items():
                out.setdefault(topic, []).extend(
                    parse_qos(meta.get(cid, {}).get("offered_qos_profiles", "")))
        return out
    return _readable(bag, read)


def _as_jazzy(text: str) -> str:
    """rosbags writes ``ros_distro: rosbags`` (metadata.yaml and the MCAP's rosbag2 metadata
    record); rosbag2 writes the distribution the bag was recorded with."""
    import re

    return re.sub(r"(?m)^(\s*ros_distro:) rosbags$", rf"\1 {ROS_DISTRO}", text)


def mcap_files(bag: Path) -> list:
    files = sorted(Path(bag).glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no .mcap file")
    return files


# ----------------------------------------------------------------------------- writing
class BagWriter:
    """rosbag2 MCAP writer with crash-safe small chunks (thread-safe ``write``)."""

    def __init__(self, path, chunk_bytes: int = 256 * 1024, flush_period_s: float = 0.25,
                 store=None):
        """``store``: the typestore whose definitions the bag records (default today's: ROS 2
        Jazzy + hums_interfaces; a copy of another bag: that bag's, bag_typestore)."""
        import threading

        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        # the bag as rosbag2 Jazzy writes it (issue 29.4): each channel's offered QoS in its
        # key order (rosbags sorts the keys), ros_distro jazzy in the MCAP's metadata record
        storage = self.writer.storage
        add_connection, close_storage = storage.add_connection, storage.close
        storage.add_connection = lambda conn, _dumped: add_connection(
            conn, qos_yaml(conn.ext.offered_qos_profiles))
        storage.close = lambda version, metadata: close_storage(version, _as_jazzy(metadata))
        self.chunk_bytes = int(chunk_bytes)
        self.flush_period_s = float(flush_period_s)
        self.connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.bytes = 0
        self._last_flush = time.monotonic()
        self._lock = threading.Lock()
        self.closed = False
        self.store = store

    def add_topic(self, topic: str, type_name: str, qos_profiles=()) -> None:
        """``qos_profiles``: the topic's offered QoS (rosbags Qos, offered_qos of an rclpy
        profile), recorded as rosbag2 does."""
        with self._lock:
            if topic in self.connections:
                return
            self.connections[topic] = self.writer.add_connection(
                topic, type_name, typestore=self.store or typestore(),
                offered_qos_profiles=list(qos_profiles))
            self.counts[topic] = 0

    def write(self, topic: str, t_ns: int, raw) -> None:
        with self._lock:
            if self.closed:
                return
            self.writer.write(self.connections[topic], int(t_ns), raw)
            self.counts[topic] += 1
            self.bytes += len(raw)
            storage = self.writer.storage
            if storage.chunk.bio.tell() >= self.chunk_bytes:
                self._flush_locked()

    def flush(self, force: bool = False) -> None:
        """Close the open chunk and flush it to the OS when it is half a flush period old. The
        recorder calls this every quarter period, so no message waits more than 3/4 of
        ``flush_period_s`` (plus the take period) unflushed: a crash loses less than the period.
        (Called once a period with a whole-period threshold, a tick that came just before the
        chunk's age reached the period left it open for a second period: up to 0.5 s lost.)"""
        with self._lock:
            if self.closed:
                return
            if force or time.monotonic() - self._last_flush >= self.flush_period_s / 2:
                self._flush_locked()

    def _flush_locked(self) -> None:
        storage = self.writer.storage
        # rosbags 0.11.9 McapWriter: close_chunk() writes the pending chunk record and its
        # message indexes; the file object is buffered, so flush it to the OS.
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self.writer.close()
            meta = self.path / "metadata.yaml"
            tmp = meta.with_suffix(".yaml.tmp")
            tmp.write_text(_as_jazzy(meta.read_text()))
            tmp.replace(meta)


# ----------------------------------------------------------------------------- reading
@dataclasses.dataclass(frozen=True)
class BagMessage:
    topic: str
    type_name: str
    log_time_ns: int
    raw: bytes


@dataclasses.dataclass
class BagInfo:
    path: Path
    complete: bool  # metadata.yaml and a valid MCAP summary/footer
    topics: dict  # topic -> type
    counts: dict  # topic -> messages
    start_ns: int
    end_ns: int
    truncated_bytes: int = 0  # bytes after the last complete record (cut-off bag)

    def as_dict(self) -> dict:
        return {"path": str(self.path), "complete": self.complete, "topics": self.topics,
                "counts": self.counts, "start_ns": self.start_ns, "end_ns": self.end_ns,
                "duration_s": max(self.end_ns - self.start_ns, 0) / 1e9,
                "truncated_bytes": self.truncated_bytes}


def _is_complete(bag: Path) -> bool:
    if not (bag / "metadata.yaml").exists():
        return False
    for f in mcap_files(bag):
        with f.open("rb") as fh:
            fh.seek(0, 2)
            if fh.tell() < 37 + 8:
                return False
            fh.seek(-8, 2)
            if fh.read(8) != MCAP_MAGIC:
                return False
    return True


def scan_mcap(path, channel_metadata: dict | None = None) -> tuple[dict, list, int]:
    """Tolerant MCAP scan: every complete record up to the first cut-off one.

    Returns (channels {id: (topic, type)}, messages [(log_time, channel_id, raw)], bytes left
    over after the last complete record); ``channel_metadata``, if given, is filled with
    {channel id: the channel's metadata map} (offered_qos_profiles).
    """
    data = Path(path).read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise BagError(f"{path}: not an MCAP file")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple] = {}
    msgs: list = []

    def parse(buf: bytes, pos: int, end: int, top: bool) -> int:
        while pos + 9 <= end:
            op = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            body_start = pos + 9
            body_end = body_start + length
            if body_end > end:
                break  # cut off inside this record
            if op == OP_SCHEMA:
                sid, = struct.unpack_from("<H", buf, body_start)
                n, = struct.unpack_from("<I", buf, body_start + 2)
                schemas[sid] = buf[body_start + 6:body_start + 6 + n].decode()
            elif op == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", buf, body_start)
                n, = struct.unpack_from("<I", buf, body_start + 4)
                topic = buf[body_start + 8:body_start + 8 + n].decode()
                channels[cid] = (topic, schemas.get(sid, ""))
                if channel_metadata is not None:
                    channel_metadata[cid] = _channel_metadata(buf, body_start + 8 + n)
            elif op == OP_MESSAGE:
                cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", buf, body_start)
                msgs.append((log_time, cid, bytes(buf[body_start + 22:body_end])))
            elif op == OP_CHUNK and top:
                _s, _e, _usize, _crc = struct.unpack_from("<QQQI", buf, body_start)
                p = body_start + 28
                n, = struct.unpack_from("<I", buf, p)
                compression = buf[p + 4:p + 4 + n].decode()
                p += 4 + n
                csize, = struct.unpack_from("<Q", buf, p)
                payload = buf[p + 8:p + 8 + csize]
                if compression == "zstd":
                    import zstandard

                    payload = zstandard.ZstdDecompressor().decompress(payload)
                elif compression:
                    raise BagError(f"{path}: unsupported chunk compression {compression!r}")
                parse(payload, 0, len(payload), False)
            elif op == OP_FOOTER:
                return body_end
            pos = body_end
        return pos

    # the header record follows the magic
    last = parse(data, len(MCAP_MAGIC), len(data), True)
    return channels, msgs, max(len(data) - last, 0)


def _channel_metadata(buf: bytes, p: int) -> dict:
    """The metadata map of an MCAP channel record whose message_encoding starts at ``p``."""
    n, = struct.unpack_from("<I", buf, p)  # message_encoding
    p += 4 + n
    size, = struct.unpack_from("<I", buf, p)  # the map's bytes
    p, end, out = p + 4, p + 4 + size, {}
    while p < end:
        k, = struct.unpack_from("<I", buf, p)
        key = buf[p + 4:p + 4 + k].decode()
        p += 4 + k
        v, = struct.unpack_from("<I", buf, p)
        out[key] = buf[p + 4:p + 4 + v].decode()
        p += 4 + v
    return out


def _readable(bag: Path, what):
    """``what()``, with any failure of a damaged file as one BagError naming the bag."""
    try:
        return what()
    except BagError:
        raise
    except Exception as e:  # noqa: BLE001 - a corrupt metadata.yaml / MCAP: one clear line
        detail = (str(e).strip().splitlines() or [""])[0]  # one line: YAML errors run to seven
        raise BagError(f"{bag}: not a readable bag ({type(e).__name__}: {detail})") from None


def bag_info(path) -> BagInfo:
    bag = resolve_bag(path)
    return _readable(bag, lambda: _bag_info(bag))


def _bag_info(bag: Path) -> BagInfo:
    if _is_complete(bag):
        from rosbags.highlevel import AnyReader

        with AnyReader([bag], default_typestore=typestore()) as reader:
            topics = {t: i.msgtype for t, i in reader.topics.items()}
            counts = {t: i.msgcount for t, i in reader.topics.items()}
            return BagInfo(bag, True, topics, counts, reader.start_time, reader.end_time)
    topics, counts, start, end, left = {}, {}, None, 0, 0
    for f in mcap_files(bag):
        channels, msgs, rest = scan_mcap(f)
        left += rest
        for topic, typ in channels.values():
            topics[topic] = typ
            counts.setdefault(topic, 0)
        for t, cid, _ in msgs:
            counts[channels[cid][0]] += 1
            start = t if start is None else min(start, t)
            end = max(end, t)
    return BagInfo(bag, False, topics, counts, start or 0, end, left)


def read_bag(path, topics=None) -> Iterator[BagMessage]:
    """Messages of a bag (complete or cut off) in log-time order, optionally only ``topics``."""
    bag = resolve_bag(path)
    it = _read_bag(bag, topics)
    while True:
        m = _readable(bag, lambda: next(it, None))
        if m is None:
            return
        yield m


def _read_bag(bag: Path, topics=None) -> Iterator[BagMessage]:
    want = None if topics is None else set(topics)
    if _is_complete(bag):
        from rosbags.highlevel import AnyReader

        with AnyReader([bag], default_typestore=typestore()) as reader:
            conns = [c for c in reader.connections if want is None or c.topic in want]
            if not conns:  # rosbags reads every connection for an empty list
                return
            for conn, t, raw in reader.messages(connections=conns):
                yield BagMessage(conn.topic, conn.msgtype, int(t), bytes(raw))
        return
    allm = []
    for f in mcap_files(bag):
        channels, msgs, _ = scan_mcap(f)
        for t, cid, raw in msgs:
            topic, typ = channels[cid]
            if want is None or topic in want:
                allm.append(BagMessage(topic, typ, int(t), raw))
    allm.sort(key=lambda m: m.log_time_ns)
    yield from allm


def recover_bag(path, out=None) -> Path:
    """Rewrite a cut-off bag (kill -9) as a complete bag at ``out`` (default <bag>_recovered)."""
    bag = resolve_bag(path)
    out = Path(out) if out is not None else bag.with_name(bag.name + "_recovered")
    info = bag_info(bag)
    qos = recorded_qos(bag)
    writer = BagWriter(out, store=bag_typestore(bag))  # its own definitions (a complete bag)
    try:
        for topic, typ in info.topics.items():
            writer.add_topic(topic, typ, qos.get(topic, ()))
        for m in read_bag(bag):
            writer.write(m.topic, m.log_time_ns, m.raw)
    finally:
        writer.close()
    return out


def flight_states(path) -> dict:
    """run -> {stamp_ns, airspeed_kt, gross_weight_kg, valid} of a recorded flight's
    /hums/flight_state (the truth's measured flight state per run; {} for a bag without it)."""
    from hums_runtime import system_topics

    out = {}
    store = bag_typestore(path)
    for m in read_bag(path, [system_topics.FLIGHT_STATE_TOPIC]):
        try:
            check_system_type(m.topic, m.type_name)
            msg = deserialize(m.raw, m.type_name, store)
        except BagError as e:
            raise BagError(f"{resolve_bag(path)}: {m.topic}: {e}") from None
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        out[int(msg.run)] = {"stamp_ns": stamp, "airspeed_kt": float(msg.indicated_airspeed_kt),
                             "gross_weight_kg": float(msg.gross_weight_kg),
                             "valid": bool(msg.valid)}
    return out


def load_messages(path, topics=None) -> dict:
    """topic -> list of (log_time_ns, deserialized message), offline."""
    out: dict = {}
    bag = resolve_bag(path)
    store = bag_typestore(bag)
    for m in read_bag(path, topics):
        try:
            check_system_type(m.topic, m.type_name)
            msg = deserialize(m.raw, m.type_name, store)
        except BagError as e:
            raise BagError(f"{bag}: {m.topic}: {e}") from None
        out.setdefault(m.topic, []).append((m.log_time_ns, msg))
    return out

