"""Simulated time (issue 29.3): a node started with ``--ros-args -p use_sim_time:=true`` runs on
/clock (rosgraph_msgs/Clock, e.g. ``hums replay --clock``) instead of the system clock.

rclpy already moves the node's ROS clock (``node.get_clock()``), and with it every timer made by
``create_timer`` and every stamp taken from ``get_clock().now()``. What a HUMS node measures
itself goes through the functions here, so that it follows the same clock: the diagnostics'
windows, rates and staleness are in seconds of the node's time (of the bag's, in a replay at any
rate). Work that is about the process, not the data (intake polling, the recorder's takes and
flushes, latencies, the node's own stall detection) stays on the steady clock: a paused or slowed
/clock must not stop a node from reading its queues or flushing a bag.

With use_sim_time and no /clock publisher the ROS clock reads 0 and the node's time-driven
timers do not fire: the ROS convention (the node waits for its clock)."""

from __future__ import annotations

import time


def uses_sim_time(node) -> bool:
    """The node's ``use_sim_time`` parameter (declared by rclpy for every node)."""
    try:
        return bool(node.get_parameter("use_sim_time").value)
    except Exception:  # noqa: BLE001 - a node without it (a test double): the system clock
        return False


def clock_s(node):
    """A function returning the node's time in seconds: its ROS clock under use_sim_time,
    else ``time.monotonic`` (steady: a step of the system clock moves no window)."""
    if not uses_sim_time(node):
        return time.monotonic
    clock = node.get_clock()
    return lambda: clock.now().nanoseconds * 1e-9


def clock_ns(node):
    """A function returning the node's time as integer ns since the epoch (what stamps are
    compared with): its ROS clock under use_sim_time, else ``time.time_ns``."""
    if not uses_sim_time(node):
        return time.time_ns
    clock = node.get_clock()
    return lambda: clock.now().nanoseconds


CHECK_S = 0.01  # how often periodic() reads the node's clock under use_sim_time (steady s)


def periodic(node, period_s: float, callback):
    """A timer calling ``callback`` every ``period_s`` of the node's time: ``create_timer``
    without use_sim_time; with it, a steady timer that reads the node's clock every CHECK_S and
    calls ``callback`` once each time it has passed the next period (periods the clock jumped
    over are not made up; nothing before the first /clock; a clock that went back starts the
    periods again). rclpy's own ROS-time timers under its EventsExecutor (the nodes' executor,
    node_main) were not usable on /clock: measured here, a 0.25 s timer ran 45 times in 3 s of
    the clock, 6 ms apart, with a subscription callback busy 30 ms every 25 ms; in
    tests/ros/test_sim_time.py on the loaded 2-core machine the MMAE node's statuses came in
    pairs and, with those dropped, 5 or 6 of 11 were left (the single-threaded executor, right,
    is too slow for the sensor streams there). Returns the Timer (``cancel()`` stops it)."""
    if not uses_sim_time(node):
        return node.create_timer(period_s, callback)
    now = clock_s(node)
    due = [None]

    def check():
        t = now()
        if t <= 0:
            return  # no /clock yet
        if due[0] is None or t < due[0] - 2 * period_s:  # the first reading, or it went back
            due[0] = t + period_s
            return
        if t >= due[0]:
            due[0] += period_s * (1 + int((t - due[0]) // period_s))
            callback()
    return node.create_timer(min(period_s, CHECK_S), check, clock=steady_clock())


def steady_clock():
    """A steady clock for the timers that must not follow /clock (``create_timer(...,
    clock=steady_clock())``): intake polling, a recorder's takes and flushes."""
    from rclpy.clock import Clock, ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)
