"""CPU scheduling classes for the background work of a node (the recorder's writer, the truth's
simulation worker): batch or idle, so it never delays the sample stream."""

from __future__ import annotations

import os


def run_as_batch_job(nice_increment: int) -> None:
    """Make the calling process (and the threads it starts from now on) a batch job: SCHED_BATCH
    (never preempts others on wake-up, still gets its CPU share) and a higher nice value. Both are
    allowed without privileges; elsewhere (no SCHED_BATCH) they are skipped. Plain syscalls, so
    it is safe as a Popen preexec_fn."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(nice_increment)
    except OSError:
        pass


def run_as_idle_job() -> bool:
    """SCHED_IDLE for the calling thread and the threads it starts from now on: it runs only when
    a CPU has nothing else to do, and any other task preempts it at once. Allowed without
    privileges (an unprivileged thread cannot leave SCHED_IDLE again). False where it is missing."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return True
    except (AttributeError, OSError):
        return False
