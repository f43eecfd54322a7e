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


def steady_clock():
    """A steady clock for the timers that must not follow /clock (``create_timer(...,
    clock=steady_clock())``): intake polling, a recorder's takes and flushes."""
    from rclpy.clock import Clock, ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)
