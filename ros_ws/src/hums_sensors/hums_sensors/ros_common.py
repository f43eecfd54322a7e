"""Shared ROS 2 plumbing of the HUMS nodes: environment (loopback-only DDS), topic names and QoS,
parameter declaration + validation, /diagnostics publishing, discovery waits and the node main
loop (EventsExecutor, clean SIGINT/SIGTERM shutdown).

Everything rclpy is imported lazily inside functions, so ``import hums_sensors.ros_common`` is cheap
and safe in offline tools; only ``ensure_ros_env`` has to run before ``rclpy.init``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

# ----------------------------------------------------------------------------- topics
TACHO_TOPIC = "/hums/tacho"
SENSOR_PREFIX = "/hums/sensors"
PROB_TOPIC = "/hums/mmae/probabilities"
DECISION_TOPIC = "/hums/mmae/decision"
VERDICT_TOPIC = "/hums/ground_station/verdict"
DIAG_TOPIC = "/diagnostics"
TRUTH_CONFIG_TOPIC = "/hums/truth/config"  # std_msgs/String, JSON of the flown case (latched)
MMAE_CONFIG_TOPIC = "/hums/mmae/config"  # std_msgs/String, JSON of the bank set-up (latched)

# topic -> ROS type name, for the complete system (recorder, replay, monitor use it)
SENSOR_TOPIC_TYPES = {
    f"{SENSOR_PREFIX}/tip": "sensor_msgs/msg/JointState",
    f"{SENSOR_PREFIX}/hub": "geometry_msgs/msg/WrenchStamped",
    f"{SENSOR_PREFIX}/accel/pilot_seat": "sensor_msgs/msg/Imu",
    f"{SENSOR_PREFIX}/accel/wing_tip": "sensor_msgs/msg/Imu",
    f"{SENSOR_PREFIX}/accel/hub": "sensor_msgs/msg/Imu",
}
SYSTEM_TOPIC_TYPES = {
    **SENSOR_TOPIC_TYPES,
    TACHO_TOPIC: "hums_interfaces/msg/Tacho",
    TRUTH_CONFIG_TOPIC: "std_msgs/msg/String",
    MMAE_CONFIG_TOPIC: "std_msgs/msg/String",
    PROB_TOPIC: "hums_interfaces/msg/HypothesisProbabilities",
    DECISION_TOPIC: "hums_interfaces/msg/RevolutionDecision",
    VERDICT_TOPIC: "hums_interfaces/msg/GroundStationVerdict",
    DIAG_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
}
# transient-local: late joiners (a restarted ground station, a monitor) get the history
LATCHED_TOPICS = (DECISION_TOPIC, VERDICT_TOPIC, TRUTH_CONFIG_TOPIC, MMAE_CONFIG_TOPIC)

CUSTOM_MSG_NAMES = ("Tacho", "HypothesisProbabilities", "RevolutionDecision",
                    "GroundStationVerdict")


# ----------------------------------------------------------------------------- environment
def package_root(pkg: str = "hums_mmae") -> Path:
    """Source directory of an ament_python package of this workspace (ros_ws/src/<pkg>)."""
    here = Path(__file__).resolve().parent.parent.parent  # ros_ws/src
    return here / pkg


def workspace_root() -> Path:
    return Path(__file__).resolve().parents[4]


def fastdds_profile_path() -> Path:
    return package_root("hums_sensors") / "config" / "fastdds_localhost.xml"


def localhost_env(domain_id: int | None = None, base: dict | None = None,
                  profile: bool = True) -> dict:
    """Environment for a child process that starts rclpy: loopback-only discovery (and the
    loopback-only Fast DDS transport profile), the venv as ament prefix, the domain id."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if profile and env.get("HUMS_FASTDDS_PROFILE", "1") != "0" and fastdds_profile_path().exists():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(fastdds_profile_path()))
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.setdefault("PYTHONUNBUFFERED", "1")
    # the nodes' matrices are small: BLAS threads only fight over the 2 cores (measured: the
    # MMAE node took ~190 % CPU with threaded OpenBLAS for what one thread does faster)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


def ensure_ros_env() -> None:
    """Call before ``rclpy.init`` in this process: forces loopback-only discovery."""
    os.environ.update({k: v for k, v in localhost_env().items()
                       if k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH",
                                "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE")})
    os.environ.pop("ROS_STATIC_PEERS", None)
    dom = os.environ.get("ROS_DOMAIN_ID", "0")
    if not dom.isdigit() or not 0 <= int(dom) <= 232:
        raise ParameterError(f"ROS_DOMAIN_ID must be an integer 0..232, got {dom!r}")


def run_as_batch_job(nice_increment: int) -> None:
    """Make the calling process (and the threads it starts from now on) a batch job: SCHED_BATCH
    (never preempts others on wake-up, still gets its CPU share) and a higher nice value. Both are
    allowed without privileges; elsewhere (no SCHED_BATCH) they are skipped. Plain syscalls, so
    it is safe as a Popen preexec_fn."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(nice_increment)
    except OSError:
        pass


def run_as_idle_job() -> bool:
    """SCHED_IDLE for the calling thread and the threads it starts from now on: it runs only when
    a CPU has nothing else to do, and any other task preempts it at once. Allowed without
    privileges (an unprivileged thread cannot leave SCHED_IDLE again). False where it is missing."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return True
    except (AttributeError, OSError):
        return False


def clean_stale_shm(shm_dir: str = "/dev/shm") -> dict:
    """Remove the Fast DDS shared-memory files of processes that are gone (what Fast DDS's own
    ``fastdds shm clean`` does; that tool is not in the PyPI wheels).

    A node killed with SIGKILL (or a crash) leaves its SHM segments (``fastrtps_<16 hex>``, about
    0.5 MiB each, never reused: the names are random) and port files behind in /dev/shm, which is
    RAM. Each segment and port has a lock file (``_el`` / ``_sl``) that its live owner holds with
    flock, so a lock we can take belongs to nobody: those files go, locked ones stay. Returns the
    counts {"segments": removed, "ports": removed, "in_use": kept}.
    """
    import fcntl
    import re

    seg = re.compile(r"^fastrtps_[0-9a-f]{16}_el$")
    port = re.compile(r"^fastrtps_port\d{1,5}_(el|sl)$")
    out = {"segments": 0, "ports": 0, "in_use": 0}
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return out

    def unowned(path) -> bool:
        try:
            with open(path, "ab") as f:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released when closed
            return True
        except OSError:
            return False

    def remove(*paths):
        for q in paths:
            try:
                os.remove(q)
            except OSError:
                pass

    for name in names:
        lock = os.path.join(shm_dir, name)
        if seg.match(name) or port.match(name):
            if not unowned(lock):
                out["in_use"] += 1
                continue
            base = lock[:-3]
            if seg.match(name):
                remove(base, lock)
                out["segments"] += 1
            else:
                remove(base, lock, os.path.join(shm_dir, f"sem.{name[:-3]}_mutex"))
                out["ports"] += 1
    return out


# ----------------------------------------------------------------------------- QoS
def qos(kind: str):
    """QoS profiles of the system: 'sensor', 'stream', 'latched', 'diagnostics', 'verdict'.

    Sensors and per-sample outputs are RELIABLE with a deep KEEP_LAST history (about 3 s at
    1x with 128 samples/rev, 3 s at 5x would be 10k) so a briefly busy subscriber loses nothing;
    decisions and verdicts are TRANSIENT_LOCAL so a (re)started ground station or monitor gets
    the recent history.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if kind in ("sensor", "stream"):
        return QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    if kind == "latched":
        return QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if kind == "verdict":
        return QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if kind == "diagnostics":
        return QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    raise ValueError(f"unknown QoS kind {kind!r}")


def topic_qos(topic: str):
    if topic == VERDICT_TOPIC:
        return qos("verdict")
    if topic in LATCHED_TOPICS:
        return qos("latched")
    if topic == DIAG_TOPIC:
        return qos("diagnostics")
    return qos("stream")


def msg_class(type_name: str):
    """'pkg/msg/Name' -> message class."""
    import importlib

    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


# ----------------------------------------------------------------------------- parameters
class ParameterError(ValueError):
    """A node parameter is missing, of the wrong type or out of its range."""


@dataclasses.dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    check: Callable[[Any], bool] | None = None
    rule: str = ""  # human-readable form of check, used in the error
    choices: tuple = ()


def declare_params(node, spec: Sequence[Param]) -> dict:
    """Declare every parameter of ``spec`` with its default and description, read the values
    (from --params-file / -p overrides), validate them once, return name -> value.

    Raises ParameterError naming the parameter, its value and the rule.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for p in spec:
        desc = p.description + (f" ({p.rule})" if p.rule else "")
        if p.choices:
            desc += f" one of {list(p.choices)}"
        # dynamic typing: an integer given for a float parameter (hub_sigma:=1000) is converted
        # by validate_params below instead of being refused by rclpy with a type exception
        node.declare_parameter(p.name, p.default,
                               ParameterDescriptor(description=desc, dynamic_typing=True))
        values[p.name] = node.get_parameter(p.name).value
    return validate_params(spec, values)


def validate_params(spec: Sequence[Param], values: dict) -> dict:
    known = {p.name for p in spec}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown}; known: {sorted(known)}")
    out = {}
    for p in spec:
        v = values.get(p.name, p.default)
        if isinstance(p.default, bool) and not isinstance(v, bool):
            raise ParameterError(f"parameter {p.name!r} must be a bool, got {v!r}")
        if isinstance(p.default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(p.default, int) and not isinstance(p.default, bool) and (
                isinstance(v, bool) or not isinstance(v, int)):
            raise ParameterError(f"parameter {p.name!r} must be an integer, got {v!r}")
        if isinstance(p.default, float) and not isinstance(v, float):
            raise ParameterError(f"parameter {p.name!r} must be a number, got {v!r}")
        if isinstance(p.default, str) and not isinstance(v, str):
            raise ParameterError(f"parameter {p.name!r} must be a string, got {v!r}")
        if isinstance(p.default, (list, tuple)):
            v = list(v)
        if p.choices and (v not in p.choices if not isinstance(v, list)
                          else any(x not in p.choices for x in v)):
            raise ParameterError(f"parameter {p.name!r} = {v!r} not in {list(p.choices)}")
        if p.check is not None and not p.check(v):
            raise ParameterError(f"parameter {p.name!r} = {v!r} out of range: {p.rule or 'invalid'}")
        out[p.name] = v
    return out


def load_params_yaml(path, node_name: str) -> dict:
    """ros__parameters of ``node_name`` (or '/**') from a ROS 2 params YAML file."""
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    out = {}
    for key in ("/**", node_name, "/" + node_name):
        sect = data.get(key)
        if isinstance(sect, dict):
            out.update(sect.get("ros__parameters", {}) or {})
    return out


def params_yaml(node_name: str, spec: Sequence[Param], header: str = "") -> str:
    """A commented params file of the spec's defaults (the shipped config files are checked
    against it by the tests)."""
    lines = [f"# {line}".rstrip() for line in header.strip().splitlines()] if header else []
    lines += [f"{node_name}:", "  ros__parameters:"]
    for p in spec:
        rule = f" [{p.rule}]" if p.rule else ""
        if p.choices:
            rule += f" one of {list(p.choices)}"
        lines.append(f"    # {p.description}{rule}")
        lines.append(f"    {p.name}: {json.dumps(p.default)}")
    return "\n".join(lines) + "\n"


def params_file_path(pkg: str, name: str) -> Path:
    """Installed (share) params file, or the source one."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory(pkg)) / "config" / name
        if p.exists():
            return p
    except Exception:  # noqa: BLE001 - not installed: use the source tree
        pass
    return package_root(pkg) / "config" / name


# ----------------------------------------------------------------------------- logging
class FastLog:
    """A node's rcutils logger without rclpy's per-call caller lookup, for lines logged while data
    flows (the MMAE node's decision every revolution).

    ``RcutilsLogger.log`` builds a ``CallerId`` on every call with ``inspect.getframeinfo``,
    which reads the caller's source file: ~5 ms per line measured in the MMAE node (scipy and
    numba imported), which held up the sample stream once per revolution. This passes the
    caller's function, file and line straight from its frame to the same rcutils call, so the
    console format and /rosout are unchanged. Falls back to the node's logger if that private
    call is not there (another rclpy version).
    """

    def __init__(self, node):
        from rclpy.impl.logging_severity import LoggingSeverity

        self.logger = node.get_logger()
        self.name = self.logger.name
        self.severity = LoggingSeverity
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

            self._emit = _rclpy.rclpy_logging_rcutils_log
            self._enabled = _rclpy.rclpy_logging_logger_is_enabled_for
        except (ImportError, AttributeError):
            self._emit = None

    def _log(self, severity, message: str) -> None:
        if self._emit is None:
            self.logger.log(message, severity)
            return
        if not self._enabled(self.name, severity):
            return
        f = sys._getframe(2)
        self._emit(severity, self.name, message, f.f_code.co_name, f.f_code.co_filename,
                   f.f_lineno)

    def info(self, message: str) -> None:
        self._log(self.severity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(self.severity.WARN, message)


# ----------------------------------------------------------------------------- diagnostics
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def level_of(status) -> int:
    """DiagnosticStatus.level (a bytes field in rclpy) -> int."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def fmt_value(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


class Diagnostics:
    """/diagnostics publisher of one node: named statuses ('<prefix>: <name>'), each with a
    level, message and key-value pairs (keys carry their unit: 'rate [Hz]', 'latency p99 [ms]').

    ``set`` records a status; ``publish`` sends every status as one DiagnosticArray; a status not
    refreshed for ``stale_after_s`` is published as STALE (a silent sensor shows up by itself).
    """

    def __init__(self, node, prefix: str, hardware_id: str, period_s: float = 1.0,
                 stale_after_s: float = 3.0):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node, self.prefix, self.hardware_id = node, prefix, hardware_id
        self.stale_after_s = float(stale_after_s)
        self.pub = node.create_publisher(DiagnosticArray, DIAG_TOPIC, qos("diagnostics"))
        self._status: dict[str, tuple] = {}  # name -> (level, message, values, t_mono, stale_ok)
        self._lock = threading.Lock()
        self.published = 0
        self.timer = node.create_timer(period_s, self.publish) if period_s > 0 else None

    def set(self, name: str, level: int, message: str, values: dict | None = None,
            can_go_stale: bool = True) -> None:
        with self._lock:
            self._status[name] = (int(level), str(message), dict(values or {}), time.monotonic(),
                                  can_go_stale)

    def level(self, name: str) -> int | None:
        st = self._status.get(name)
        return None if st is None else st[0]

    def array(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        now = time.monotonic()
        with self._lock:
            items = list(self._status.items())
        for name, (level, message, values, t, can_stale) in items:
            st = DiagnosticStatus()
            st.name = f"{self.prefix}: {name}"
            st.hardware_id = self.hardware_id
            if can_stale and now - t > self.stale_after_s:
                level, message = STALE, f"no update for {now - t:.1f} s ({message})"
            st.level = bytes([level])
            st.message = message
            st.values = [KeyValue(key=str(k), value=fmt_value(v)) for k, v in values.items()]
            arr.status.append(st)
        return arr

    def publish(self) -> None:
        if not self._status:
            return
        self.pub.publish(self.array())
        self.published += 1


# ----------------------------------------------------------------------------- discovery
def wait_for_matched(node, executor, checks: Sequence[tuple], timeout_s: float,
                     what: str = "") -> bool:
    """Spin until every (publisher_or_subscription, n) has at least n matched endpoints.

    Returns True when matched, False on timeout (the caller decides whether that is fatal).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        ok = True
        for ent, n in checks:
            count = (ent.get_subscription_count() if hasattr(ent, "get_subscription_count")
                     else ent.get_publisher_count())
            if count < n:
                ok = False
                break
        if ok:
            return True
        if time.monotonic() > deadline:
            node.get_logger().warning(f"discovery: {what or 'endpoints'} not matched after "
                                      f"{timeout_s:.1f} s")
            return False
        executor.spin_once(timeout_sec=0.02)


def not_executed(_msg):
    """Callback of a subscription on a node that no executor spins (its queue is read with
    ``take_raw``): never called."""
    raise AssertionError("a subscription read with take_raw was executed")


def take_raw(sub):
    """Every message queued on raw subscription ``sub`` of a node that no executor spins:
    yields (serialized bytes, rmw message info: ``received_timestamp`` etc.)."""
    take, typ = sub.handle.take_message, sub.msg_type
    with sub.handle:
        while (m := take(typ, True)) is not None:
            yield m


def drain(executor, counter: Callable[[], int], idle_s: float = 0.3, max_s: float = 10.0) -> int:
    """Keep spinning until no message arrived for ``idle_s`` (bounded by ``max_s``): a node that
    is behind (CPU starved) still takes what is queued for it before it stops. Returns the number
    of messages taken while draining."""
    start = counter()
    end = time.monotonic() + max_s
    last, t_last = start, time.monotonic()
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        c = counter()
        if c != last:
            last, t_last = c, time.monotonic()
        elif time.monotonic() - t_last >= idle_s:
            break
    return last - start


def wait_all_acked(publishers, timeout_s: float = 5.0) -> bool:
    """Block until every reliable subscriber acknowledged everything published (so a process
    that exits right after publishing loses nothing in flight)."""
    from rclpy.duration import Duration

    end = time.monotonic() + timeout_s
    ok = True
    for pub in publishers:
        left = max(end - time.monotonic(), 0.0)
        try:
            ok &= bool(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))))
        except Exception:  # noqa: BLE001 - best effort (e.g. a best-effort publisher)
            ok = False
    return ok


# ----------------------------------------------------------------------------- main loop
class Shutdown:
    """SIGINT/SIGTERM -> a flag (the node finishes its work, flushes, exits 0)."""

    def __init__(self):
        self.requested = threading.Event()
        self.signal = None

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame):  # noqa: ARG002
        self.signal = signum
        self.requested.set()


def make_executor(kind: str = "events"):
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except Exception:  # noqa: BLE001 - older rclpy: fall back
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def run_node(factory: Callable[..., Any], argv: Sequence[str] | None = None,
             executor_kind: str = "events") -> int:
    """Standard main of a HUMS node process.

    ``factory(shutdown, executor)`` builds the node (declaring/validating parameters); the node may
    define ``start()`` (called once the start-up garbage is collected and frozen: a stream that
    starts in the constructor would have its first samples held up by that full collection),
    ``step()`` (called every loop turn, returns False when finished), ``finish()``
    (called once on the way out), and ``exit_code``. Parameter errors exit with code 2 and one
    clear line on stderr.
    """
    ensure_ros_env()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    shutdown = Shutdown().install()
    executor = make_executor(executor_kind)
    node = None
    code = 0
    try:
        try:
            node = factory(shutdown, executor)
        except (ParameterError, ValueError) as e:
            print(f"[{getattr(factory, '__name__', 'node')}] parameter error: {e}", file=sys.stderr,
                  flush=True)
            return 2
        except Exception as e:  # noqa: BLE001 - start-up failure: one clear line, exit 3
            print(f"[{getattr(factory, '__name__', 'node')}] failed to start: {e}",
                  file=sys.stderr, flush=True)
            return 3
        executor.add_node(node)
        # everything built at start-up (modules, models, caches) goes to the permanent generation:
        # later full collections then only walk the few objects of the running loop (no 10-100 ms
        # pauses in the middle of the sample stream)
        import gc

        gc.collect()
        gc.freeze()
        start = getattr(node, "start", None)  # e.g. the truth's flight: after the freeze
        if start is not None:
            start()
        step = getattr(node, "step", None)
        while not shutdown.requested.is_set():
            executor.spin_once(timeout_sec=0.05)
            if step is not None and step() is False:
                break
        code = int(getattr(node, "exit_code", 0) or 0)
    except KeyboardInterrupt:
        code = 0
    finally:
        if node is not None:
            fin = getattr(node, "finish", None)
            if fin is not None:
                try:
                    fin()
                    code = code or int(getattr(node, "exit_code", 0) or 0)  # set by finish()
                except Exception as e:  # noqa: BLE001 - report, still shut down
                    print(f"[{node.get_name()}] error while finishing: {e!r}", file=sys.stderr,
                          flush=True)
                    code = code or 1
            try:
                executor.remove_node(node)
            except Exception:  # noqa: BLE001
                pass
            node.destroy_node()
        try:
            executor.shutdown()
        except Exception:  # noqa: BLE001
            pass
        if rclpy.ok():
            rclpy.shutdown()
    return code


def write_json_atomic(path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_json_default))
    tmp.replace(path)


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o)}")


def sensor_set_from_params(p):
    """The SensorSet of a node's parameters: sensors, tip_sigma [m, rad], hub_sigma [N, N m],
    accel_sigma_g [g] (the truth and MMAE nodes share these names)."""
    from .sensors import STANDARD_GRAVITY, SensorSet

    noise = {"tip": p["tip_sigma"], "hub": p["hub_sigma"],
             "accel": p["accel_sigma_g"] * STANDARD_GRAVITY}
    names = list(dict.fromkeys(p["sensors"]))
    if not names:
        raise ParameterError("parameter 'sensors' must name at least one of tip, hub, accel")
    return SensorSet.from_names(names, noise={n: noise[n] for n in names})
