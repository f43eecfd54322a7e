"""Reading subscription queues without an executor's dispatch (``take_raw``), and draining what is
still queued before a node stops."""

from __future__ import annotations

import time
from collections.abc import Callable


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
