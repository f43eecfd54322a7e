"""Machine stall probe: how long this machine's CPUs go missing while a flight is measured.

One small process per CPU, pinned to it, asks to wake every ``period_ms`` and records every gap
between two wake-ups longer than ``threshold_ms``. It runs SCHED_FIFO when that is allowed:
then no task of this machine can hold it off, and a gap means the CPU itself was not running
(a virtual CPU held by the hypervisor, or the kernel busy with interrupts). Without the
privilege it runs at normal priority and a gap may also be ordinary load (``fifo`` says which).
Cost: ~500 wake-ups/s per CPU of a few microseconds each.

On the 2-core VM this project is developed on, such gaps of 6-12 ms happen about 0.4 times a
second per CPU with the machine idle or busy alike, sometimes several in a row on both CPUs:
each one delays every sample that falls into it, which is what the 1x latency p99 is up
against (``attribute`` counts the late samples that overlap a stall).

With a short period and threshold (0.5 ms) the same probe measures the machine's wake-up
latency: an idle virtual CPU that halted waits for the hypervisor to run it again (0.5-3 ms
here, several times a second per CPU), unless idle CPUs are kept polling (``cpu_latency``);
``gap_histogram`` bins the gaps per CPU-minute.

Run one probe by hand: ``python -m hums_mmae.bench.stall_probe CPU SECONDS [PERIOD_MS THRESHOLD_MS]``
(prints JSON; when its stdin is a pipe it also ends as the pipe closes).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time

import numpy as np


def probe(cpu: int, seconds: float, period_ms: float = 2.0, threshold_ms: float = 5.0,
          stop=None) -> dict:
    """Measure on ``cpu`` for ``seconds`` or until ``stop`` (a threading.Event) is set."""
    try:
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError):
        pass
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        fifo = True
    except (AttributeError, OSError):
        fifo = False
    gaps = []
    period, limit = period_ms / 1e3, threshold_ms / 1e3
    wakeups = 0
    start = time.monotonic()
    end = start + seconds
    prev = start
    while prev < end and not (stop is not None and stop.is_set()):
        time.sleep(period)
        now = time.monotonic()
        wakeups += 1
        if now - prev - period > limit:  # the time it was not allowed to run, beyond its sleep
            gaps.append([time.time_ns(), (now - prev - period) * 1e3])
        prev = now
    return {"cpu": cpu, "fifo": fifo, "seconds": prev - start, "wakeups": wakeups,
            "period_ms": period_ms, "threshold_ms": threshold_ms, "gaps": gaps}


class Probes:
    """One probe process per CPU, from construction until ``results()`` (at most
    ``max_seconds``): closing a probe's stdin ends its measurement."""

    def __init__(self, max_seconds: float = 900.0, cpus=None, env=None, period_ms: float = 2.0,
                 threshold_ms: float = 5.0):
        cpus = sorted(os.sched_getaffinity(0)) if cpus is None else list(cpus)
        self.procs = [subprocess.Popen([sys.executable, "-m", "hums_mmae.bench.stall_probe", str(c),
                                        str(max_seconds), str(period_ms), str(threshold_ms)],
                                       stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, text=True, env=env)
                      for c in cpus]

    def results(self, timeout_s: float = 10.0) -> list[dict]:
        out = []
        for p in self.procs:
            try:
                stdout, _ = p.communicate(timeout=timeout_s)  # closes its stdin: the end
                out.append(json.loads(stdout))
            except (subprocess.TimeoutExpired, ValueError):
                p.kill()
                p.wait()
        return out


def summarize(results: list[dict]) -> dict:
    """Per machine: stalls per minute and per CPU, the longest, their total."""
    if not results:
        return {"error": "no probe result"}
    gaps = [g[1] for r in results for g in r["gaps"]]
    minutes = sum(r["seconds"] for r in results) / 60.0
    return {"cpus": len(results), "fifo": all(r["fifo"] for r in results),
            "threshold_ms": results[0]["threshold_ms"], "stalls": len(gaps),
            "stalls_per_cpu_minute": len(gaps) / minutes if minutes else None,
            "max_ms": max(gaps) if gaps else 0.0, "total_ms": float(sum(gaps))}


WAKEUP_BINS_MS = (0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 50.0, float("inf"))


def gap_histogram(results: list[dict], edges=WAKEUP_BINS_MS) -> dict:
    """Gaps per CPU-minute by length (ms bins ``"a-b"``), and the share of the time lost: with
    a short period and threshold (0.5 ms) this is the machine's wake-up latency profile."""
    if not results:
        return {"error": "no probe result"}
    gaps = np.array([g[1] for r in results for g in r["gaps"]], dtype=float)
    minutes = sum(r["seconds"] for r in results) / 60.0
    counts = np.histogram(gaps, bins=np.array(edges))[0] if gaps.size else \
        np.zeros(len(edges) - 1, dtype=int)
    return {"cpus": len(results), "fifo": all(r["fifo"] for r in results),
            "period_ms": results[0].get("period_ms"), "threshold_ms": results[0]["threshold_ms"],
            "per_cpu_minute": {f"{a:g}-{b:g}_ms": round(float(n) / minutes, 1)
                               for a, b, n in zip(edges, edges[1:], counts)},
            "time_lost_percent": float(100.0 * gaps.sum() / 1e3 / (minutes * 60.0))}


def attribute(due_ns, latency_ms, results: list[dict], over_ms: float = 5.0) -> dict:
    """Of the samples later than ``over_ms``, how many overlap a stall: a sample is due at
    ``due_ns`` and done ``latency_ms`` later; a stall of g ms ends at its wall time."""
    due = np.asarray(due_ns, dtype=np.int64)
    lat = np.asarray(latency_ms, dtype=float)
    late = lat > over_ms
    stalls = np.array([(g[0] - round(g[1] * 1e6), g[0]) for r in results for g in r["gaps"]],
                      dtype=np.int64).reshape(-1, 2)
    hit = np.zeros(due.size, dtype=bool)
    done = due + np.round(lat * 1e6).astype(np.int64)
    for start, end in stalls:  # overlap of [due, done] with [start, end]
        hit |= (due <= end) & (done >= start)
    return {"over_ms": over_ms, "samples_late": int(late.sum()),
            "late_overlapping_a_stall": int((late & hit).sum()),
            "p99_ms_of_samples_clear_of_stalls": (float(np.percentile(lat[~hit], 99))
                                                  if (~hit).any() else None)}


def main(argv=None) -> int:
    import threading

    argv = sys.argv[1:] if argv is None else argv
    stop = threading.Event()

    def wait_for_eof():  # the parent closes our stdin when the measurement is over
        try:
            sys.stdin.read()
        finally:
            stop.set()

    if stat.S_ISFIFO(os.fstat(0).st_mode):
        threading.Thread(target=wait_for_eof, daemon=True).start()
    extra = [float(a) for a in argv[2:4]]  # period_ms, threshold_ms
    print(json.dumps(probe(int(argv[0]), float(argv[1]), *extra, stop=stop)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
