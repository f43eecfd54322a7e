"""Recorder node: every topic of the HUMS system into a rosbag2 directory with MCAP storage.

Subscriptions are raw (serialized CDR, never deserialized). They belong to a reader node that no
executor spins: a timer takes everything queued for them every ``take_period_s`` (one wake-up per
period instead of one per message: at 1x with every sensor that is ~4000 messages/s, and the
recorder shares 2 cores with the nodes it records), and each message is written with the time
DDS received it (rmw ``received_timestamp``, realtime clock, ns) as log time, in log-time order;
with ``use_sim_time:=true`` the log time is the node's clock (/clock, e.g. a replay's) at the
take, as ``ros2 bag record --use-sim-time`` writes it (the order within a take by reception).
The takes and flushes run on the steady clock (a paused /clock must not stop a recording).
The bag has ros2msg schemas for every type, the hums_interfaces types registered from their .msg
text. Chunks are small and flushed to disk every ``flush_period_s``,
so a bag cut off by a crash (kill -9) is readable up to its last complete chunk
(``hums_mmae.tools.bagio.read_bag`` reads it, ``hums bag recover BAG`` rewrites
it complete). SIGINT / SIGTERM finalize the bag (metadata.yaml, MCAP summary) and exit 0.

Run:  python -m hums_mmae.tools.recorder --ros-args --params-file recorder.params.yaml -p bag_path:=bags/x
"""

from __future__ import annotations

import sys
import time
from datetime import datetime
from pathlib import Path

from rclpy.node import Node

from hums_mmae.tools import bagio
from hums_mmae.tools.recorder_params import NODE_NAME, PARAMS  # noqa: F401
from hums_runtime import diagnostics, environment, jsonio, naming, node_main, parameters, queues, system_topics
from hums_runtime.sim_time import clock_ns, periodic, steady_clock, uses_sim_time


def default_bag_path() -> Path:
    return environment.data_dir() / datetime.now().strftime("recording_%Y%m%d_%H%M%S")


class RecorderNode(Node):
    node_name = NODE_NAME

    def __init__(self, shutdown=None, executor=None):
        super().__init__(NODE_NAME)
        p = parameters.declare_params(self, PARAMS)
        self.p = p
        topics = [t for t in p["topics"] if t] or list(system_topics.SYSTEM_TOPIC_TYPES)
        unknown = [t for t in topics if t not in system_topics.SYSTEM_TOPIC_TYPES]
        if unknown:
            raise parameters.ParameterError(f"parameter 'topics': unknown topic(s) {unknown}; known: "
                                    f"{list(system_topics.SYSTEM_TOPIC_TYPES)}")
        self.bag_path = Path(p["bag_path"]) if p["bag_path"] else default_bag_path()
        if self.bag_path.exists():
            raise parameters.ParameterError(f"parameter 'bag_path': {self.bag_path} exists already")
        self.writer = bagio.BagWriter(self.bag_path, p["chunk_bytes"], p["flush_period_s"])
        self.t_start = time.monotonic()
        # the readers' node is never spun: its messages wait in DDS until _take
        self.readers = naming.child_node(self, "_readers")  # issue 29.1: remappable
        self.subs = []
        for topic in topics:
            typ = system_topics.SYSTEM_TOPIC_TYPES[topic]
            cls = system_topics.msg_class(typ)
            sub = self.readers.create_subscription(cls, system_topics.ros_name(topic),
                                                   queues.not_executed,
                                                   system_topics.topic_qos(topic), raw=True)
            # the bag names the topic as resolved: /heli1/hums/... for a recorder in /heli1
            # (issue 29.2), the contract name in the root namespace, a remap's target if remapped
            # with its offered QoS in rosbag2's format (issue 29.4): the system's contract,
            # which this subscription requests, so every publisher recorded offered at least
            # this reliability and durability; a replay offers it again (latched topics latched)
            self.writer.add_topic(sub.topic_name, typ, [bagio.offered_qos(sub.qos_profile)])
            self.subs.append((sub.topic_name, sub))
        self.pending = []  # taken, received after the last take's cut: the next take
        # log times on /clock under use_sim_time (issue 29.3), else DDS's reception times
        self._sim_ns = clock_ns(self) if uses_sim_time(self) else None
        self.create_timer(p["take_period_s"], self._take, clock=steady_clock())
        self.diag = diagnostics.Diagnostics(self, naming.status_prefix(self), hardware_id="hums_recorder",
                                   period_s=p["diagnostics_period_s"], stale_after_s=1e9)
        self.create_timer(p["flush_period_s"] / 4, self._flush,  # BagWriter.flush: the bound
                          clock=steady_clock())
        self.status_timer = periodic(self, p["diagnostics_period_s"], self._status)
        self._last = (time.monotonic(), 0)
        self.get_logger().info(f"recording {len(topics)} topics into {self.bag_path}")
        print(f"HUMS_READY {NODE_NAME} {self.bag_path}", flush=True)

    def _take(self, final: bool = False) -> int:
        """Everything queued, written in reception order. A message received after this
        take began waits for the next take (final: written now), so that across takes the
        bag stays in log-time order too."""
        cut = time.time_ns()
        batch, self.pending = self.pending, []
        for topic, sub in self.subs:
            batch.extend((info["received_timestamp"] or cut, topic, raw)
                         for raw, info in queues.take_raw(sub))
        if not final:
            self.pending = [m for m in batch if m[0] > cut]
            batch = [m for m in batch if m[0] <= cut]
        batch.sort(key=_log_time)
        write = self.writer.write
        if self._sim_ns is not None:  # the take's time on the node's clock (the class docstring)
            t_sim = self._sim_ns()
            if t_sim <= 0 and not final and batch and \
                    cut - min(m[0] for m in batch) < CLOCK_WAIT_NS:
                # no /clock received yet (its time is 0 by the ROS convention): a message taken
                # now (a latched one, or one that came before this node's first /clock) waits for
                # the clock, so that no record is logged at time 0 of a bag on the flight's time
                # (measured: a decision logged at 0 in a replay's re-recording, a loaded machine);
                # at most CLOCK_WAIT_NS, then written at 0: a clock that never starts must not
                # hold the recording in memory, where a crash would lose it
                self.pending = batch + self.pending
                return 0
            batch = [(t_sim, topic, raw) for _, topic, raw in batch]
        for t, topic, raw in batch:
            write(topic, t, raw)
        return len(batch)

    def _flush(self):
        self.writer.flush()

    def _status(self):
        now, total = time.monotonic(), sum(self.writer.counts.values())
        rate = (total - self._last[1]) / max(now - self._last[0], 1e-9)
        self._last = (now, total)
        values = {"messages [count]": total, "rate [msg/s]": rate,
                  "bag size [MiB]": self.writer.bytes / 2**20,
                  "recording time [s]": now - self.t_start}
        values.update({f"{t} [count]": n for t, n in self.writer.counts.items()})
        self.diag.set("bag", diagnostics.OK, f"recording {self.bag_path.name}", values)

    def finish(self):
        # no periodic /diagnostics from here on: everything published until the bag closes is
        # also recorded
        self.status_timer.cancel()
        if self.diag.timer is not None:
            self.diag.timer.cancel()
        # take whatever is still queued for us (we stop last: everything published is in)
        drained = queues.drain(self.executor, lambda: sum(self.writer.counts.values()))
        drained += self._take(final=True)
        if drained:
            self.get_logger().info(f"drained {drained} queued messages before closing")
        for _, s in self.subs:
            self.readers.destroy_subscription(s)
        self.readers.destroy_node()
        self.writer.close()
        published = self.diag.published  # everything up to here is in the bag
        # the last status: stopped (a dashboard must not keep showing OK). Published after the
        # bag closed, so it is in no bag: the one message dropped on purpose
        self.diag.set("bag", diagnostics.WARN, f"stopped: {self.bag_path.name} closed, "
                      "nothing is recorded any more",
                      {"messages [count]": sum(self.writer.counts.values()),
                       "bag size [MiB]": self.writer.bytes / 2**20})
        self.diag.publish_final()
        summary = {"node": NODE_NAME, "bag": str(self.bag_path),
                   "recorded": dict(self.writer.counts),
                   "published": {system_topics.DIAG_TOPIC: published},
                   "published_after_the_bag_closed": {system_topics.DIAG_TOPIC: 1},
                   "bytes": self.writer.bytes}
        if self.p["summary_path"]:
            jsonio.write_json_atomic(self.p["summary_path"], summary)
        self.get_logger().info(f"bag closed: {sum(self.writer.counts.values())} messages")


CLOCK_WAIT_NS = 5_000_000_000   # how long a message taken before the first /clock waits for it


def _log_time(m):
    return m[0]


def main(args=None) -> int:
    argv = list(sys.argv if args is None else args)
    if len(argv) >= 3 and argv[1] == "--recover":  # kept; the documented form: hums bag recover
        out = bagio.recover_bag(argv[2], argv[3] if len(argv) > 3 else None)
        print(out)
        return 0
    return node_main.run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
