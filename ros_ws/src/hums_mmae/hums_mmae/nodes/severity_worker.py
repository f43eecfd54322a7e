"""The MMAE node's severity estimates (issue 31; docs/method.md 4.2, E21-E23), rclpy-free.

After a run's final decision the node hands the run's samples (the z and u its bank filtered,
OnlineMMAE.run_data) to a SeverityWorker, which runs the severity sub-bank of each fault asked
for (core/severity.py's SeverityEstimator over 0 .. 2 x the bank's change of the fault, the
grid `hums analyze --severity` uses offline, so both give the same numbers) in one worker
process: the live bank never waits for a sub-bank's build (seconds a fault on a cold model
cache) nor shares its interpreter lock with one. The node takes the finished estimates on its
poll timer and publishes them (SeverityEstimate.msg); at shutdown it waits a bounded time for
the ones still running (what does not finish is counted, not published).

Which faults: ``identified`` (the run's identified fault only; a healthy run gets none),
``all`` (every fault of the bank, every run: the trend's input for every fault, E24-E26) or
``none``.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses

import numpy as np

MODES = ("identified", "all", "none")


@dataclasses.dataclass(frozen=True)
class SeverityJob:
    """One run's data and what the node knows of it."""
    run: int
    stamp_ns: int            # the run's final decision
    identified: str          # the run's identified hypothesis name
    faults: tuple            # the faults to estimate
    z: np.ndarray            # (K, m) the run's samples as the bank got them
    u: np.ndarray | None     # (K, n_u) their known inputs, or None
    setup_key: object        # which set-up (the regime's) filtered the run
    first_sample: int = 0    # the samples from here on (the fault's onset, issue 32)


@dataclasses.dataclass
class SeverityResult:
    job: SeverityJob
    fault: str
    estimate: object | None  # core.severity.SeverityEstimate, None when not estimated
    grid: tuple
    profile: np.ndarray | None
    samples_used: int
    reason: str = ""


def faults_for(mode: str, identified: str, faults) -> tuple:
    """The faults a run's estimates are made for (module docstring)."""
    if mode == "all":
        return tuple(faults)
    if mode == "identified" and identified in faults:
        return (identified,)
    return ()


# ---------------------------------------------------------------- the worker process
_SETUPS: dict = {}
_ESTIMATORS: dict = {}


def _init_worker(setups: dict, niceness: int) -> None:
    """In the worker process: its set-ups, below the live nodes' CPU priority, and the node's
    on-disk cache of periodic Riccati solutions (core/riccati.set_disk_cache): without it the
    worker solved every grid filter's anew at each start (33 distinct models for the 4 faults'
    sub-banks of the every-sensor bank: 2.7-3.1 s of the warm-up's CPU against 1.9 s read from
    the files, docs/mmae.md "The MMAE node's cost"); the files hold the arrays solved, bit for
    bit."""
    import os

    from hums_mmae.core import riccati
    from hums_truth.cache import cache_dir

    riccati.set_disk_cache(cache_dir())
    _SETUPS.update(setups)
    if niceness:
        try:
            os.nice(niceness)
        except OSError:
            pass


def _estimator(key):
    from hums_mmae.core import severity as sv

    if key not in _ESTIMATORS:
        setup = _SETUPS[key]
        _ESTIMATORS[key] = sv.SeverityEstimator(setup, sv.bank_references(setup))
    return _ESTIMATORS[key]


def _faults_of(key) -> tuple:
    return tuple(_estimator(key).grids)


def _start() -> None:
    """The worker's imports (the core, the posterior's spline) at its start, not in the first
    run's estimate."""
    import scipy.interpolate  # noqa: F401 - E22's spline: imported here once

    from hums_mmae.core import severity  # noqa: F401


def _warm_up(key, fault) -> float:
    """A fault's sub-bank built and run once (every sample missing: no information, the compiled
    paths ready), so the first run's estimate does not wait for it."""
    import time

    t = time.perf_counter()
    est = _estimator(key)
    m = len(est.setup.sensors.channels)
    n_u = len(tuple(getattr(est.bank(fault), "inputs", ()) or ()))
    est.profile(fault, np.full((1, 2, m), np.nan), np.zeros((1, 2, n_u)) if n_u else None)
    return time.perf_counter() - t


def _estimate(job: SeverityJob) -> list:
    from hums_mmae.core import severity as sv

    est = _estimator(job.setup_key)
    z = job.z[job.first_sample:]
    u = None if job.u is None else job.u[job.first_sample:]
    used = int(np.count_nonzero(np.isfinite(z).any(axis=1)))
    out = []
    for fault in job.faults:
        grid = est.grids[fault]
        if used == 0:
            out.append(SeverityResult(job, fault, None, grid, None, 0, "no_samples"))
            continue
        ll = est.profile(fault, z[None], None if u is None else u[None])
        e = sv.estimate(fault, ll, grid, est.level, est.temperature)[0]
        out.append(SeverityResult(job, fault, e, grid, ll[0], used))
    return out


class SeverityWorker:
    """Severity sub-banks per set-up (``setups``: key -> BankSetup) in one worker process
    (spawned: no fork of the node's DDS threads; its own interpreter, so the sub-banks' builds
    never hold the live bank's GIL; niced below the nodes), started at once. ``warm``: faults
    whose sub-banks are built at once (the first set-up's); any other is built on its first
    estimate."""

    def __init__(self, setups: dict, warm=(), niceness: int = 10):
        import multiprocessing

        self._pool = concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("spawn"), initializer=_init_worker,
            initargs=(dict(setups), niceness))
        self._futures: list = []
        self.failures = 0
        self.last_error = ""
        first = next(iter(setups))
        self._warm = [self._pool.submit(_start)] + [self._pool.submit(_warm_up, first, f)
                                                     for f in warm]

    def submit(self, job: SeverityJob) -> None:
        self._futures.append(self._pool.submit(_estimate, job))

    def done(self) -> list:
        """The finished runs' results (SeverityResult), in submission order; a job that raised
        is counted in ``failures`` (its error in ``last_error``)."""
        out, keep = [], []
        for i, f in enumerate(self._futures):
            if not f.done():
                keep.extend(self._futures[i:])   # in order: nothing after a pending one
                break
            try:
                out.extend(f.result())
            except Exception as e:  # noqa: BLE001 - reported by the node, never raised there
                self.failures += 1
                self.last_error = f"{type(e).__name__}: {e}"
        self._futures = keep
        return out

    def wait_started(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the worker's start and warm-up; True when done."""
        done, _ = concurrent.futures.wait(self._warm, timeout)
        return len(done) == len(self._warm)

    def pending(self) -> int:
        return len(self._futures)

    def wait(self, timeout: float) -> list:
        """What finishes within ``timeout`` s (shutdown); the rest stays pending."""
        concurrent.futures.wait(self._futures, timeout)
        return self.done()

    def close(self) -> None:
        """Stop the worker process: at once when idle (a clean exit), else killed (a build or
        job still running is abandoned)."""
        busy = any(not f.done() for f in self._futures + self._warm)
        procs = list(getattr(self._pool, "_processes", {}).values())  # no public terminate
        self._pool.shutdown(wait=not busy, cancel_futures=True)
        for p in procs if busy else ():
            if p.is_alive():
                p.kill()
