"""Replay a recorded flight: republish the bag's raw CDR messages with their original timing.

``hums replay BAG [--rate R] [--topics T ...] [--wait-subscribers N]``

Messages are published in log-time order, message i at ``t_start + (log_i - log_0) / rate``
(rate 0 = as fast as possible, order kept), each topic with the QoS the live system uses
(decisions and verdicts transient-local). Before the first message the replay waits until every
replayed topic has ``wait_subscribers`` matched subscriptions (data sent before discovery would
be lost). Works on cut-off bags too (up to their last complete chunk).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from hums_mmae.tools import bagio, options
from hums_runtime import discovery, environment, node_main, system_topics


def replay(bag, rate: float = 1.0, topics=None, wait_subscribers: int = 1,
           discovery_timeout_s: float = 10.0, node_name: str = "hums_replay",
           linger_s: float = 0.2, progress=None) -> dict:
    """Publish the bag; returns {'published': {topic: n}, 'duration_s', 'late_max_ms', ...}."""
    if rate < 0:
        raise ValueError(f"rate must be >= 0 (0 = as fast as possible), got {rate}")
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
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    own = not rclpy.ok()
    if own:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    shutdown = node_main.Shutdown()
    import threading

    if threading.current_thread() is threading.main_thread():
        shutdown.install()  # SIGINT / SIGTERM: stop publishing, exit 0
    node = rclpy.create_node(node_name)
    executor = node_main.make_executor("single")
    executor.add_node(node)
    pubs = {}
    try:
        for t in chosen:
            pubs[t] = node.create_publisher(classes[t], t, system_topics.topic_qos(t))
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
        for i, m in enumerate(msgs):
            if shutdown.requested.is_set():
                break
            if rate > 0:
                due = t_wall0 + (m.log_time_ns - t_log0) / 1e9 / rate
                while True:
                    left = due - time.perf_counter()
                    if left <= 0:
                        late_max = max(late_max, -left)
                        break
                    time.sleep(min(left, 0.002) if left > 0.0005 else 0)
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
        return {"bag": str(info.path), "published": counts, "messages": sum(counts.values()),
                "interrupted": shutdown.requested.is_set(), "all_acked": acked,
                "start_wall_ns": start_wall_ns, "end_wall_ns": end_wall_ns,
                "duration_s": duration, "rate": rate, "late_max_ms": late_max * 1e3,
                "subscribers_matched": matched, "bag_complete": info.complete}
    finally:
        executor.remove_node(node)
        node.destroy_node()
        if own and rclpy.ok():
            rclpy.shutdown()


def replay_class(info, topic: str):
    """The message class to republish ``topic`` with: the bag's type name resolved only among the
    known message packages (system_topics.msg_class; a bag's schema never names a module to
    import), and a system topic only with its system type."""
    typ = info.topics[topic]
    want = system_topics.SYSTEM_TOPIC_TYPES.get(topic)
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
    return [t for t in info.topics if t in system_topics.SYSTEM_TOPIC_TYPES
            or t.startswith(system_topics.SENSOR_PREFIX + "/")]


def run(args) -> int:
    topics = args.topics
    try:
        if args.sensors_only:
            info = bagio.bag_info(args.bag)
            topics = [t for t in info.topics if t.startswith(system_topics.SENSOR_PREFIX)
                      or t == system_topics.TACHO_TOPIC]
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
                     discovery_timeout_s=args.discovery_timeout, progress=waiting)
    except (bagio.BagError, ValueError) as e:
        print(f"hums replay: {e}", file=sys.stderr)
        return 2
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
