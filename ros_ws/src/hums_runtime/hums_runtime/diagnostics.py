"""/diagnostics of a node: named statuses with a level, a message and key-value pairs whose keys
carry their units."""

from __future__ import annotations

import math
import threading

import numpy as np

from .sim_time import clock_s, periodic
from .system_topics import DIAG_TOPIC, qos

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
    The period, the stamps and the staleness are in the node's time (its ROS clock: /clock under
    use_sim_time, hums_runtime.sim_time).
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
        self._now = clock_s(node)
        self.timer = periodic(node, period_s, self.publish) if period_s > 0 else None

    def set(self, name: str, level: int, message: str, values: dict | None = None,
            can_go_stale: bool = True) -> None:
        with self._lock:
            self._status[name] = (int(level), str(message), dict(values or {}), self._now(),
                                  can_go_stale)

    def level(self, name: str) -> int | None:
        st = self._status.get(name)
        return None if st is None else st[0]

    def array(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        now = self._now()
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

    def publish_final(self, other_publishers=(), timeout_s: float = 3.0) -> bool:
        """The last status of a node that is about to exit: no more periodic ones, and wait
        until every reliable subscriber (recorder, monitor) has acknowledged it and everything
        else the node published. A node that exited right after publishing lost its last
        statuses when a second subscriber (hums monitor) slowed the delivery: the bag then had
        fewer /diagnostics than the nodes had published."""
        from .discovery import wait_all_acked

        if self.timer is not None:
            self.timer.cancel()
        self.publish()
        return wait_all_acked([self.pub, *other_publishers], timeout_s)


class Percentiles:
    """Streaming record of a timing (latency, step time) for the diagnostics: a bounded ring of
    the most recent values, so a status describes the recent window, not the whole flight."""

    def __init__(self, n=20000):
        self.buf = np.zeros(n)
        self.n = 0

    def add(self, v):
        self.buf[self.n % len(self.buf)] = v
        self.n += 1

    def q(self, p, recent: int | None = None):
        """p-th percentile of everything kept, or of the ``recent`` latest values only (the
        1 Hz diagnostics: a sort of 20000 values would itself hold up the sample stream)."""
        k = min(self.n, len(self.buf))
        if not k:
            return float("nan")
        if recent is None or recent >= k:
            return float(np.percentile(self.buf[:k], p))
        idx = np.arange(self.n - recent, self.n) % len(self.buf)  # the ring's latest values
        return float(np.percentile(self.buf[idx], p))
