"""The system's topic contract: names, ROS types, QoS profiles (the recorder, replay, monitor and
every node read them here, so a topic is named once)."""

from __future__ import annotations

import re

TACHO_TOPIC = "/hums/tacho"
SENSOR_PREFIX = "/hums/sensors"
PROB_TOPIC = "/hums/mmae/probabilities"
DECISION_TOPIC = "/hums/mmae/decision"
# hums_interfaces/RunEvidence, once per single run with its final decision (latched, E19)
EVIDENCE_TOPIC = "/hums/mmae/run_evidence"
# hums_interfaces/SeverityEstimate, per single run after its final decision: a fault's severity
# with its 90 % interval (E21-E23; latched like the run evidence)
SEVERITY_TOPIC = "/hums/mmae/severity"
# hums_interfaces/OnsetEstimate, a fault's onset within a run (issue 32; latched)
ONSET_TOPIC = "/hums/mmae/onset"
VERDICT_TOPIC = "/hums/ground_station/verdict"
# hums_interfaces/MaintenanceAdvisory, per aircraft and fault once its trend raises an advisory
# (E24-E26; transient-local)
ADVISORY_TOPIC = "/hums/ground_station/advisory"
DIAG_TOPIC = "/diagnostics"
TRUTH_CONFIG_TOPIC = "/hums/truth/config"  # std_msgs/String, JSON of the flown case (latched)
MMAE_CONFIG_TOPIC = "/hums/mmae/config"  # std_msgs/String, JSON of the bank set-up (latched)
# hums_interfaces/FlightState, once per run before its first sample (latched: a late or restarted
# MMAE node still gets the runs' states); selects the run's flight-regime baseline
FLIGHT_STATE_TOPIC = "/hums/flight_state"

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
    FLIGHT_STATE_TOPIC: "hums_interfaces/msg/FlightState",
    TRUTH_CONFIG_TOPIC: "std_msgs/msg/String",
    MMAE_CONFIG_TOPIC: "std_msgs/msg/String",
    PROB_TOPIC: "hums_interfaces/msg/HypothesisProbabilities",
    DECISION_TOPIC: "hums_interfaces/msg/RevolutionDecision",
    EVIDENCE_TOPIC: "hums_interfaces/msg/RunEvidence",
    SEVERITY_TOPIC: "hums_interfaces/msg/SeverityEstimate",
    ONSET_TOPIC: "hums_interfaces/msg/OnsetEstimate",
    VERDICT_TOPIC: "hums_interfaces/msg/GroundStationVerdict",
    ADVISORY_TOPIC: "hums_interfaces/msg/MaintenanceAdvisory",
    DIAG_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
}
# transient-local: late joiners (a restarted ground station, a monitor) get the history
LATCHED_TOPICS = (DECISION_TOPIC, EVIDENCE_TOPIC, VERDICT_TOPIC, TRUTH_CONFIG_TOPIC,
                  MMAE_CONFIG_TOPIC, FLIGHT_STATE_TOPIC, SEVERITY_TOPIC, ONSET_TOPIC,
                  ADVISORY_TOPIC)

CUSTOM_MSG_NAMES = ("Tacho", "HypothesisProbabilities", "RevolutionDecision",
                    "GroundStationVerdict", "FlightState", "RunEvidence", "SeverityEstimate",
                    "OnsetEstimate", "MaintenanceAdvisory")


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
    topic = contract_name(topic)  # /heli1/hums/mmae/decision: the QoS of /hums/mmae/decision
    if topic == VERDICT_TOPIC:
        return qos("verdict")
    if topic in LATCHED_TOPICS:
        return qos("latched")
    if topic == DIAG_TOPIC:
        return qos("diagnostics")
    return qos("stream")


# Namespaces (issue 29.2, docs/ros.md "Namespaces, remaps, a fleet"). The names above are the
# contract names: what every topic resolves to in the root namespace, and the keys of every
# summary, bag and test. A node creates its publishers and subscriptions with ros_name(topic),
# the relative form (hums/tacho), so `-r __ns:=/heli1` moves every topic of the aircraft to
# /heli1/hums/...; /diagnostics stays absolute (one aggregated topic per ROS domain, as
# diagnostic_aggregator and rqt_robot_monitor expect; the status names carry the node's
# namespace). Everything else, /tf_static included (every aircraft has frames named rotor_hub,
# hub_fixed, ...), follows the namespace.
ABSOLUTE_TOPICS = (DIAG_TOPIC,)


def ros_name(topic: str) -> str:
    """The name a node creates its publisher or subscription with: the contract name made
    relative to the node's namespace, except the ABSOLUTE_TOPICS."""
    return topic if topic in ABSOLUTE_TOPICS else topic.lstrip("/")


def namespace_of(ns: str) -> str:
    """A namespace as rcl writes it: '' or '/' -> '/', 'heli1' -> '/heli1', no trailing '/'."""
    ns = "/" + str(ns).strip().strip("/")
    return ns


def in_namespace(topic: str, ns: str) -> str:
    """The name a contract topic resolves to for a node in namespace ``ns``
    (in_namespace('/hums/tacho', 'heli1') = '/heli1/hums/tacho'; '/diagnostics' stays)."""
    ns = namespace_of(ns)
    if topic in ABSOLUTE_TOPICS or ns == "/":
        return topic
    return ns + "/" + topic.lstrip("/")


def split_namespace(name: str) -> tuple[str, str]:
    """A resolved topic name -> (namespace, contract name) when it is a HUMS topic under some
    namespace ('/heli1/hums/tacho' -> ('/heli1', '/hums/tacho'); '/hums/tacho' -> ('/',
    '/hums/tacho')), else ('/', name) (/diagnostics, a foreign topic)."""
    if name in ABSOLUTE_TOPICS or name in SYSTEM_TOPIC_TYPES:
        return "/", name
    for topic in SYSTEM_TOPIC_TYPES:  # a contract topic outside /hums/ (e.g. /tf_static)
        if name.endswith(topic) and name[:-len(topic)].startswith("/"):
            return name[:-len(topic)], topic
    i = name.find("/hums/")
    if i <= 0:
        return "/", name
    return name[:i], name[i:]


def contract_name(name: str) -> str:
    """The contract name of a resolved topic name (split_namespace's second part)."""
    return split_namespace(name)[1]


# the only packages a message type may come from (issue 28.1): a type name read from a file
# (a bag's schema, --topics of a foreign bag) never names a module to import
KNOWN_MSG_PACKAGES = ("hums_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
                      "diagnostic_msgs", "builtin_interfaces")
_TYPE_NAME = re.compile(r"([a-z][a-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)")


class UnknownMessageType(ValueError):
    """A type name outside the known message packages, or not a message of one."""


def msg_class(type_name: str):
    """'pkg/msg/Name' -> message class, for the known message packages only
    (KNOWN_MSG_PACKAGES); any other name is an UnknownMessageType, nothing imported."""
    import importlib

    m = _TYPE_NAME.fullmatch(str(type_name))
    if m is None or m.group(1) not in KNOWN_MSG_PACKAGES:
        raise UnknownMessageType(
            f"message type {str(type_name)[:80]!r} is not one of the known message packages "
            f"({', '.join(KNOWN_MSG_PACKAGES)}); refused, nothing imported")
    pkg, name = m.groups()
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name, None)
    if not isinstance(cls, type) or not hasattr(cls, "_TYPE_SUPPORT"):
        raise UnknownMessageType(f"message type {type_name!r}: {pkg} has no message {name}")
    return cls
