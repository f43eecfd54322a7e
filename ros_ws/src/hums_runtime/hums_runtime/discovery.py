"""Waiting on DDS endpoints: until publishers and subscriptions are matched (no sample is
published before its subscribers can receive it), until everything published is acknowledged."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence


class StartupInterrupted(Exception):
    """SIGINT / SIGTERM arrived while a node waited for its peers at start-up (e.g. the
    launcher died): the node exits 0 at once instead of waiting out its discovery timeout."""


def wait_for_matched(node, executor, checks: Sequence[tuple], timeout_s: float,
                     what: str = "", stop: Callable[[], bool] | None = None) -> bool:
    """Spin until every (publisher_or_subscription, n) has at least n matched endpoints.

    Returns True when matched, False on timeout (the caller decides whether that is fatal);
    raises StartupInterrupted as soon as ``stop()`` is true (a shutdown was asked).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        if stop is not None and stop():
            raise StartupInterrupted(f"stop requested while waiting for {what or 'endpoints'}")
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
