"""Replay a recorded flight: republish the bag's raw CDR messages with their original timing.

``hums replay BAG [--rate R] [--topics T ...] [--wait-subscribers N] [--clock [HZ]]``

Messages are published in log-time order, message i at ``t_start + (log_i - log_0) / rate``
(rate 0 = as fast as possible, order kept), each topic with the QoS its bag records (rosbag2's
offered_qos_profiles: the configs, decisions, evidence and verdicts replay transient-local,
latched), a bag recorded without them (an older recorder) with the QoS the live system uses.
Before the first message the replay waits until every replayed topic has ``wait_subscribers``
matched subscriptions (data sent before discovery would be lost). With ``--clock`` it publishes
/clock (rosgraph_msgs/Clock, best effort, as ``ros2 bag play --clock``) from the bag's time:
the first message's log time while it waits, then ``log_0 + elapsed * rate``, at HZ per wall
second (default 40): nodes started with ``use_sim_time:=true`` run on the bag's time. Works on
cut-off bags too (up to their last complete chunk).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from hums_mmae.tools import bagio, options
from hums_runtime import discovery, environment, node_main, system_topics

CLOCK_TOPIC = "/clock"  # rosgraph_msgs/Clock, what every node's use_sim_time listens to
DEFAULT_CLOCK_HZ = 40.0  # ros2 bag play --clock's default rate


def replay(bag, rate: float = 1.0, topics=None, wait_subscribers: int = 1,
           discovery_timeout_s: float = 10.0, node_name: str = "hums_replay",
           linger_s: float = 0.2, progress=None, clock_hz: float = 0.0,
           namespace: str | None = None) -> dict:
    """Publish the bag; returns {'published': {topic: n}, 'duration_s', 'late_max_ms', ...}.
    ``clock_hz`` > 0: publish /clock from the bag's time at that rate (module docstring).
    ``namespace``: republish every HUMS topic under it (replayed_name), else as recorded."""
    if rate < 0:
        raise ValueError(f"rate must be >= 0 (0 = as fast as possible), got {rate}")
    if clock_hz < 0 or (clock_hz > 0 and rate == 0):
        raise ValueError("--clock needs a rate > 0 (a bag replayed as fast as possible has no "
                         f"time to follow) and a positive frequency, got {clock_hz:g} Hz")
    info = bagio.bag_info(bag)
    if not info.topics or not any(info.counts.values()):
        raise bagio.BagError(f"{info.path}: no complete message to replay (empty, or cut off "
                             "before its first complete chunk)")
    chosen = system_topics_of(info) if not topics else list(topics)
    if not chosen:
        raise ValueError(f"{info.path} has no HUMS topics (it has {sorted(info.topics)}): name "
                         "the ones to replay with --topics")
    missing = [t for t in chosen if t not in info.topics]
    if missing:
        raise ValueError(f"topics not in the bag: {missing}; the bag has {sorted(info.topics)}")
    msgs = list(bagio.read_bag(bag, chosen))
    if not msgs:
        raise bagio.BagError(f"{info.path}: no complete message to replay (empty, or cut off "
                             "before its first complete chunk)")
    environment.ensure_ros_env()
    classes = {t: replay_class(info, t) for t in chosen}  # before rclpy: nothing imported
    recorded = bagio.recorded_qos(bag)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    own = not rclpy.ok()
    if own:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    shutdown = node_main.Shutdown()
    import threading

    if threading.current_thread() is threading.main_thread():
        shutdown.install()  # SIGINT / SIGTERM: stop publishing, exit 0
    node = rclpy.create_node(node_name, namespace=namespace or None)
    executor = node_main.make_executor("single")
    executor.add_node(node)
    pubs, qos_from = {}, {}
    try:
        for t in chosen:
            profile, qos_from[t] = replay_qos(recorded.get(t, ()), system_topics.topic_qos(t))
            pubs[t] = node.create_publisher(classes[t], replayed_name(t, namespace), profile)
        clock = _Clock(node, msgs[0].log_time_ns, rate, clock_hz) if clock_hz > 0 else None
        matched = True
        if wait_subscribers > 0:
            if progress is not None:
                progress(-1, len(pubs))  # what it waits for: (-1, topics) (run() prints it)
            matched = discovery.wait_for_matched(node, executor, [(p, wait_subscribers) for p in
                                                            pubs.values()],
                                          discovery_timeout_s, "replay subscribers")
        counts = {t: 0 for t in chosen}
        late_max = 0.0
        t_wall0 = time.perf_counter()
        start_wall_ns = time.time_ns()
        t_log0 = msgs[0].log_time_ns if msgs else 0
        if clock is not None:
            clock.start(t_wall0)
        for i, m in enumerate(msgs):
            if shutdown.requested.is_set():
                break
            if rate > 0:
                due = t_wall0 + (m.log_time_ns - t_log0) / 1e9 / rate
                while True:
                    now = time.perf_counter()
                    left = due - now
                    if clock is not None:
                        clock.tick(now)
                    if left <= 0:
                        late_max = max(late_max, -left)
                        break
                    time.sleep(min(left, 0.002, clock.left(now) if clock else 1.0)
                               if left > 0.0005 else 0)
            pubs[m.topic].publish(m.raw)
            counts[m.topic] += 1
            if progress is not None and i % 1000 == 0:
                progress(i, len(msgs))
        duration = time.perf_counter() - t_wall0
        end_wall_ns = time.time_ns()
        # reliable delivery of the tail before the publishers go away
        acked = discovery.wait_all_acked(pubs.values(), timeout_s=max(10.0, linger_s))
        end = time.monotonic() + linger_s
        while time.monotonic() < end and not shutdown.requested.is_set():
            executor.spin_once(timeout_sec=0.02)
        if clock is not None:
            clock.stop()
        return {"bag": str(info.path), "published": counts, "messages": sum(counts.values()),
                "namespace": namespace or None,
                "published_as": {t: p.topic_name for t, p in pubs.items()},
                "qos": qos_from, "clock_hz": clock_hz,
                "clock_published": 0 if clock is None else clock.published,
                "interrupted": shutdown.requested.is_set(), "all_acked": acked,
                "start_wall_ns": start_wall_ns, "end_wall_ns": end_wall_ns,
                "duration_s": duration, "rate": rate, "late_max_ms": late_max * 1e3,
                "subscribers_matched": matched, "bag_complete": info.complete}
    finally:
        executor.remove_node(node)
        node.destroy_node()
        if own and rclpy.ok():
            rclpy.shutdown()


def replay_qos(recorded, contract):
    """The QoS to republish a topic with: the profile its bag records (rosbag2's
    offered_qos_profiles; what rosbag2 play offers, adapt_offer_to_recorded_offers), else
    ``contract`` (the live system's). Returns (QoSProfile, 'recorded' | 'contract' | 'contract:
    <why>'). A policy the bag gives as unknown, and the history of a profile recorded without
    one (rosbag2 records what DDS discovery reports: history unknown, depth 0), are the
    contract's: the replay's writer history must hold a burst (docs/ros.md)."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    if not recorded:
        return contract, "contract"

    def same(a, b):  # the policies that decide compatibility (rosbag2's own test)
        return (a.reliability, a.durability, a.deadline, a.liveliness,
                a.liveliness_lease_duration) == (b.reliability, b.durability, b.deadline,
                                                 b.liveliness, b.liveliness_lease_duration)

    q = recorded[0]
    if not all(same(q, r) for r in recorded[1:]):
        return contract, "contract: the recorded publishers offered different QoS"

    def policy(enum, value, fallback):
        got = enum.__members__.get(value.name)
        return fallback if got is None or value.name == "UNKNOWN" else got

    def duration(t):
        return Duration(nanoseconds=int(t.sec) * 1_000_000_000 + int(t.nsec))

    keeps = q.history.name in ("KEEP_LAST", "KEEP_ALL") and (q.depth > 0
                                                             or q.history.name == "KEEP_ALL")
    return QoSProfile(
        history=policy(HistoryPolicy, q.history, contract.history) if keeps else contract.history,
        depth=int(q.depth) if keeps and q.depth > 0 else contract.depth,
        reliability=policy(ReliabilityPolicy, q.reliability, contract.reliability),
        durability=policy(DurabilityPolicy, q.durability, contract.durability),
        deadline=duration(q.deadline), lifespan=duration(q.lifespan),
        liveliness=policy(LivelinessPolicy, q.liveliness, contract.liveliness),
        liveliness_lease_duration=duration(q.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions)), "recorded"


class _Clock:
    """/clock of a replay: the bag's time, paused at its first message until the replay starts
    (a timer, while the replay waits for its subscribers), then ``log_0 + elapsed * rate``
    every 1 / hz wall seconds (as ros2 bag play: a message may arrive up to a period of the
    bag's time before the clock shows its log time)."""

    def __init__(self, node, log0_ns: int, rate: float, hz: float):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        # rclcpp::ClockQoS, what ros2 bag play --clock offers; every node's TimeSource
        # subscribes best effort, depth 1
        self.pub = node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE))
        self.msg, self.log0_ns, self.rate, self.period = Clock(), int(log0_ns), rate, 1.0 / hz
        self.t_wall0 = self.next = None
        self.now_ns, self.published = int(log0_ns), 0
        self.timer = node.create_timer(self.period, lambda: self._publish(self.log0_ns))
        self._publish(self.log0_ns)

    def _publish(self, t_ns: int) -> None:
        self.now_ns = max(self.now_ns, int(t_ns))  # the bag's time never goes back
        self.msg.clock.sec, self.msg.clock.nanosec = divmod(self.now_ns, 1_000_000_000)
        self.pub.publish(self.msg)
        self.published += 1

    def start(self, t_wall0: float) -> None:
        self.timer.cancel()
        self.t_wall0, self.next = t_wall0, t_wall0
        self.tick(t_wall0)

    def left(self, now: float) -> float:
        return max(self.next - now, 0.0)

    def tick(self, now: float) -> None:
        if now < self.next:
            return
        self._publish(self.log0_ns + round((now - self.t_wall0) * self.rate * 1e9))
        self.next = max(self.next + self.period, now)

    def stop(self) -> None:
        self.timer.cancel()


def replay_class(info, topic: str):
    """The message class to republish ``topic`` with: the bag's type name resolved only among the
    known message packages (system_topics.msg_class; a bag's schema never names a module to
    import), and a system topic only with its system type."""
    typ = info.topics[topic]
    want = system_topics.SYSTEM_TOPIC_TYPES.get(system_topics.contract_name(topic))
    if want is not None and typ != want:
        raise ValueError(f"{info.path}: {topic} is recorded as {str(typ)[:80]!r}, the system "
                         f"type is {want}; refused")
    try:
        return system_topics.msg_class(typ)
    except system_topics.UnknownMessageType as e:
        raise ValueError(f"{info.path}: {topic}: {e}") from None


def system_topics_of(info) -> list:
    """The bag's topics that belong to the HUMS system (a foreign bag's other topics are not
    republished onto the domain unless asked for with --topics)."""
    return [t for t in info.topics if system_topics.contract_name(t) in system_topics.SYSTEM_TOPIC_TYPES
            or system_topics.contract_name(t).startswith(system_topics.SENSOR_PREFIX + "/")]


def replayed_name(topic: str, namespace: str | None) -> str:
    """The name a bag's topic is republished on: as recorded without a namespace; with one, its
    contract name under that namespace, whatever namespace it was recorded in (issue 29.2:
    /hums/tacho or /heli1/hums/tacho -> /heli2/hums/tacho; /diagnostics stays)."""
    if not namespace:
        return topic
    return system_topics.in_namespace(system_topics.contract_name(topic), namespace)


def run(args) -> int:
    topics = args.topics
    try:
        if args.sensors_only:
            info = bagio.bag_info(args.bag)
            topics = [t for t in info.topics
                      if system_topics.contract_name(t).startswith(system_topics.SENSOR_PREFIX)
                      or system_topics.contract_name(t) == system_topics.TACHO_TOPIC]
            if not topics:
                raise ValueError(f"{info.path} has no sensor or tacho topic")

        def waiting(i, n):
            if i < 0 and args.wait_subscribers > 0:
                print(f"waiting up to {args.discovery_timeout:g} s for {args.wait_subscribers} "
                      f"subscriber(s) on each of {n} topics (e.g. an MMAE node, "
                      "hums monitor); --wait-subscribers 0 replays at once", file=sys.stderr,
                      flush=True)

        res = replay(args.bag, rate=args.rate, topics=topics,
                     wait_subscribers=args.wait_subscribers,
                     discovery_timeout_s=args.discovery_timeout, progress=waiting,
                     clock_hz=args.clock or 0.0, namespace=args.namespace)
    except (bagio.BagError, ValueError) as e:
        print(f"hums replay: {e}", file=sys.stderr)
        return 2
    fallback = sorted(t for t, how in res["qos"].items() if how != "recorded")
    if fallback:  # said once per replay (a bag of an older recorder records none)
        why = sorted({how.partition(": ")[2] or "the bag records no offered QoS for them "
                      "(recorded before issue 29.4)" for t, how in res["qos"].items()
                      if how != "recorded"})
        print(f"hums replay: {len(fallback)} of {len(res['qos'])} topics replayed with the "
              f"system's topic contract QoS: {'; '.join(why)}", file=sys.stderr)
    if not res["subscribers_matched"]:
        print(f"hums replay: warning: nobody subscribed within {args.discovery_timeout:g} s; "
              "replayed anyway", file=sys.stderr)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"replayed {res['messages']} messages from {res['bag']} in {res['duration_s']:.2f} s"
              f" (rate {args.rate:g}; max lateness {res['late_max_ms']:.1f} ms)")
        for t, n in res["published"].items():
            if n:
                print(f"  {t:40s} {n:8d}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="hums replay", description=__doc__.split("\n\n")[0])
    options.add_replay_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
