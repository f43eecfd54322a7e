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


def take_sent_before(subs, sent_before_ns: int, caught_up_by=None, idle_s: float = 0.3,
                     max_s: float = 10.0):
    """What a stopping node still has to process: every message its publishers sent before
    ``sent_before_ns`` (wall clock: the signal), taken straight from the subscriptions (no
    executor), without waiting for what they keep sending after it.

    ``subs``: (subscription, raw) pairs (raw: CDR bytes, else the message deserialized).
    Returns (messages, left): messages as (subscription index, message, rmw message info) in
    the order DDS received them (``received_timestamp``, then by subscription), and how many
    messages sent after the instant were taken and left unprocessed. A subscription among
    ``caught_up_by`` (indices; all by default) is done with its first message sent after the
    instant (a reliable reader receives each writer's messages in order: nothing sent before
    it is still to come); the taking ends when all of those are done, or when nothing sent
    before the instant arrived for ``idle_s`` (a stopped publisher, the launched flight's
    case: a node that is behind still gets its backlog, as ``drain`` did), bounded by
    ``max_s``; then one last pass over every queue."""
    waiting = set(range(len(subs)) if caught_up_by is None else caught_up_by)
    done: set = set()
    kept: list = []
    left = 0
    start = t_last = time.monotonic()

    def take_from(i, stop_at_first_after):
        nonlocal left
        sub, raw = subs[i]
        got, take, typ = False, sub.handle.take_message, sub.msg_type
        with sub.handle:
            while (m := take(typ, raw)) is not None:
                msg, info = m
                if info.get("source_timestamp", 0) > sent_before_ns:
                    left += 1
                    done.add(i)
                    if stop_at_first_after:
                        break
                    continue
                kept.append((info.get("received_timestamp", 0), len(kept), i, msg, info))
                got = True
        return got

    while True:
        got = False
        for i in range(len(subs)):
            if i not in done:
                got = take_from(i, True) or got
        now = time.monotonic()
        if got:
            t_last = now
        if waiting <= done or now - t_last >= idle_s or now - start >= max_s:
            break
        time.sleep(0.005)
    for i in range(len(subs)):
        take_from(i, False)
    kept.sort(key=lambda k: (k[0], k[1]))
    return [(i, msg, info) for _, _, i, msg, info in kept], left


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
