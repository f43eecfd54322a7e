"""Runs of the truth flight, simulated ahead of the publishing thread (no ROS in here).

``RunSource.get(r)`` -> z (R N, m): the noisy measurements of single run r. Runs are simulated in
batches of ``batch_runs``: batch 0 in the truth node's process, every later batch in a spawned
worker process (the numpy work then never holds the publishing thread's GIL).

Why it is arranged like this (1x, all sensors, 2 cores, measured with ``hums bench --ros``):

* The worker is spawned first and hands over its first batch before the flight starts (every
  batch, when the whole flight fits in ``READ_AHEAD_BYTES``: a few hundred runs, ~0.04 s of CPU
  each). Its interpreter start-up and first batch (about 2 s of one core) used to land in the
  first seconds of the flight, where they starved the MMAE node: sample-to-probability p99
  50-220 ms there; later batches computed and handed over in the first seconds still gave 20-28 ms.
* In flight the worker runs SCHED_IDLE when the simulation needs little CPU at the flight's rate
  (``priority`` "auto": at most a tenth of one core, measured on the first batch): it then uses
  only CPU time no other process wants. As a SCHED_BATCH, nice 10 job it still took a whole core
  for ~0.8 s per batch, and the latency p99 rose to 10-50 ms in those windows. Faster than real
  time the simulation needs a real share of the machine, so it stays a SCHED_BATCH job (an idle
  job could be starved and the truth would fall behind).
* A receiver thread moves each finished batch from the pipe into memory as soon as it is there
  (up to ``READ_AHEAD_BYTES`` ahead): the publishing thread never reads the pipe itself (a 0.7 MB
  batch goes through a 64 KB pipe, written by the low-priority worker), and a flight of a few
  hundred runs has every batch in memory within its first seconds.
* The worker stays alive until the flight ends: its interpreter's teardown (~0.3 s of CPU,
  ~200 MB freed) and the hand-over of a batch held back by a short read-ahead used to come in the
  middle of the flight, and with them 50-110 ms stalls of the truth and of the recorder's
  reception (measured at the same point, 21.3 s into 40-run flights, in several of them).
"""

from __future__ import annotations

import math
import os
import queue
import threading
import time

import numpy as np

from hums_runtime.scheduling import run_as_batch_job, run_as_idle_job
from hums_truth.record import TACHO_HISTORY_REVS

PRIORITIES = ("auto", "idle", "batch")
READ_AHEAD_BYTES = 64 * 2**20  # runs held in memory ahead of publishing (~700 runs, every sensor)
IDLE_MAX_CPU_FRACTION = 0.1  # "auto": SCHED_IDLE when the simulation needs at most this much CPU
WORKER_GONE_S = 2.0  # a worker dead this long has handed over everything it will (pipe drained)


def simulate_batch(params, fault, sensors, p, r0, fidelity=None):
    """Runs r0 .. r0 + batch_runs - 1 (fewer at the end of a finite flight) ->
    (r0, z, t, dt_s, states, before).

    t: (runs, samples) each run's sample times from its first tacho pulse [s] when they differ
    from the nominal grid k dt (a realistic truth's varying rotor speed), else None. states:
    (runs, 2) each run's flight state as the HUMS measures it (indicated airspeed [kt], gross-
    weight estimate [kg]: the record's, hums_truth/flight_state.py), NaN where not measured.
    before: (runs, P) the tacho pulses a HUMS saw before each run [s from its first sample,
    negative, increasing]: the record's (TruthRecord.tacho_pulses: a varying speed's own
    history, else TACHO_HISTORY_REVS revolutions at the run's first revolution's speed).
    fidelity: the truth's (hums_truth.fidelity; None = ideal), flown on aircraft
    ``p["aircraft"]``."""
    from hums_truth.rigid.truth import simulate_truth
    from hums_truth.truth_params import fault_onset

    n = p["batch_runs"]
    if p["n_runs"]:
        n = min(n, p["n_runs"] - r0)
    onset = fault_onset(p, params.rotor_speed) if "onset_s" in p else None
    rec = simulate_truth(params, fault, sensors, n_runs=n, n_revs=p["revs_per_run"],
                         samples_per_rev=p["samples_per_rev"], seed=p["seed"], first_run=r0,
                         scatter=p["scatter"], fidelity=fidelity, aircraft=p.get("aircraft", 0),
                         onset=onset)
    states = np.full((rec.z.shape[0], 2), np.nan)
    if rec.airspeed_kt is not None:
        states[:, 0] = rec.airspeed_kt
    if rec.gross_weight_kg is not None:
        states[:, 1] = rec.gross_weight_kg
    if rec.tacho_before_s is not None or rec.z.shape[1] > p["samples_per_rev"]:
        pulses = rec.tacho_pulses()
        before = pulses[:, :pulses.shape[1] - rec.tacho_times().shape[1]]
    else:  # one-revolution runs of a constant speed: N sample intervals a revolution
        t = rec.sample_times()
        before = -(p["samples_per_rev"] * (t[:, 1:2] - t[:, :1])) * np.arange(
            TACHO_HISTORY_REVS, 0, -1)[None]
    if rec.t_run_s is None:
        return r0, rec.z, None, float(rec.t_s[1] - rec.t_s[0]), states, before
    # the nominal sample interval 2 pi / (Omega N): the runs' own intervals vary about it
    return (r0, rec.z, rec.t_run_s, 2 * math.pi / (params.rotor_speed * p["samples_per_rev"]),
            states, before)


def pre_roll_pulses(before_s, revs: int, first_stamp_ns: int):
    """The tacho pulses the truth node publishes before the flight's first sample (its
    pre-roll, docs/ros.md): the last ``revs`` of run 0's pulses before it (before_s (P,) [s
    from its first sample, negative, increasing], simulate_batch's ``before``), stamped
    ``first_stamp_ns`` plus their (negative) times, integer ns, in stamp order -> (stamps_ns
    (revs,) int64, rotor speeds (revs,) [rad/s]: each pulse's revolution's mean speed, the last
    one's up to the run's first pulse, as a flight pulse carries). Pulses that would be stamped
    at or before 0 ns (a t0_ns too early for the whole pre-roll) are left out: the caller says
    so. ValueError if the record has fewer than ``revs`` pulses before the run."""
    before = np.asarray(before_s, dtype=float).ravel()
    revs = int(revs)
    if revs < 0 or revs > before.size:
        raise ValueError(f"pre-roll of {revs} revolutions: the truth has {before.size} tacho "
                         "pulses before the flight's first run")
    if revs == 0:
        return np.empty(0, np.int64), np.empty(0)
    t = before[before.size - revs:]
    if not (np.all(np.diff(t) > 0) and t[-1] < 0):
        raise ValueError("the tacho pulses before the flight's first run must be increasing "
                         "and before its first sample")
    speeds = 2 * math.pi / np.diff(np.append(t, 0.0))
    stamps = int(first_stamp_ns) + np.round(t * 1e9).astype(np.int64)
    keep = stamps > 0
    return stamps[keep], speeds[keep]


def warm_up(params, fault, sensors, p, fidelity=None) -> None:
    """One revolution of one run: loads the trim and the compiled integrator, so that the first
    batch's CPU time measures the simulation alone (the first call costs ~0.5 s more)."""
    from hums_truth.rigid.truth import simulate_truth

    simulate_truth(params, fault, sensors, n_runs=1, n_revs=1, samples_per_rev=p["samples_per_rev"],
                   seed=p["seed"], scatter=p["scatter"], fidelity=fidelity,
                   aircraft=p.get("aircraft", 0))


def in_flight_policy(priority: str, batch_cpu_s: float, batch_flight_s: float) -> str:
    """The worker's scheduling in flight: "idle" or "batch" (see the module docstring)."""
    if priority != "auto":
        return priority
    return "idle" if batch_cpu_s <= IDLE_MAX_CPU_FRACTION * batch_flight_s else "batch"


def _worker(params, fault, sensors, p, r0, q, stop, priority, fidelity):
    """Simulation process: its first batch at normal priority (before the flight), then batches
    ahead of the publisher as an idle or batch job."""
    parent = os.getppid()
    try:  # Linux: the kernel kills this worker when the truth node dies (even by kill -9)
        import ctypes
        import signal as _signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(_signal.SIGKILL))  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - elsewhere: the orphan check below
        pass
    if os.getppid() != parent:  # died before the prctl took effect
        return

    def orphaned():  # the truth node was killed (kill -9): do not outlive it
        return os.getppid() != parent

    first = True
    try:
        warm_up(params, fault, sensors, p, fidelity)
        while not stop.is_set() and not orphaned() and not (p["n_runs"] and r0 >= p["n_runs"]):
            cpu = time.process_time()
            item = simulate_batch(params, fault, sensors, p, r0, fidelity)
            if first:  # before its first put: the pipe's feeder thread inherits the policy
                first = False
                cpu = time.process_time() - cpu
                flight_s = (item[1].shape[0] * item[1].shape[1] * item[3]
                            / p["real_time_factor"])
                if in_flight_policy(priority, cpu, flight_s) == "idle":
                    if not run_as_idle_job():
                        run_as_batch_job(19)
                else:
                    run_as_batch_job(10)
            while not stop.is_set() and not orphaned():
                try:
                    q.put(item, timeout=0.1)
                    break
                except queue.Full:
                    continue
            r0 += item[1].shape[0]
        while not stop.is_set() and not orphaned():  # all runs simulated: exit with the flight
            stop.wait(0.5)
    except Exception as e:  # noqa: BLE001 - reported by the publisher
        q.put(("error", repr(e), None, 0.0, None, None))
    if orphaned() or stop.is_set():
        q.cancel_join_thread()  # nobody reads any more: do not block at exit on the pipe


class RunSource:
    """``get(r)`` -> (z (R N, m), t (R N,) or None) of run r (None once stopped): its noisy
    measurements and, when they are not the nominal grid k dt, its sample times from its first
    tacho pulse [s]. ``p``: the truth node's parameters (batch_runs, n_runs, revs_per_run,
    samples_per_rev, seed, scatter, aircraft, real_time_factor, simulation_priority);
    ``fidelity``: the truth's (None = ideal). Blocks until the worker's first batch is in, or every run of a flight
    that fits in the read-ahead (see the module docstring); ``sim_s`` is the time batch 0 took
    here."""

    def __init__(self, params, fault, sensors, p, fidelity=None, fill: bool = True):
        """``fill`` False: only the worker is started here, ``fill()`` simulates and waits
        (the truth node calls it on its build thread; the worker must be started by the main
        thread: its parent-death signal fires when the thread that started it ends)."""
        import multiprocessing as mp

        self.p = p
        n_batch = p["batch_runs"]
        ctx = mp.get_context("spawn")
        self.q = ctx.Queue(maxsize=2)
        self.stop = ctx.Event()
        self.proc = None
        self._cache: dict[int, object] = {}
        self._cond = threading.Condition()
        self._error = None
        self._worker_gone = False
        self._dead_since = None  # when the worker was first seen dead (_worker_dead)
        if not (p["n_runs"] and n_batch >= p["n_runs"]):  # started first: its start-up overlaps
            self.proc = ctx.Process(target=_worker, daemon=True, name="truth-sim",  # batch 0
                                    args=(params, fault, sensors, p, n_batch, self.q, self.stop,
                                          p["simulation_priority"], fidelity))
            self.proc.start()
        self._states: dict[int, tuple] = {}  # run -> measured flight state (flight_state)
        self._rx = None
        self._batch0 = (params, fault, sensors, fidelity)
        if fill:
            self.fill()

    def fill(self) -> None:
        """Batch 0 here, then the worker's first batch (or the whole flight) in memory."""
        params, fault, sensors, fidelity = self._batch0
        p, n_batch = self.p, self.p["batch_runs"]
        t = time.perf_counter()
        r0, z, times, self.dt_s, states, before = simulate_batch(params, fault, sensors, p, 0,
                                                                 fidelity)
        self.pre_run_pulses_s = before[0]  # run 0's: the truth node's pre-roll
        self.sim_s = time.perf_counter() - t
        self._store(r0, z, times, states)
        if self.proc is not None:
            self._rx = threading.Thread(target=self._receive, daemon=True, name="truth-sim-rx")
            self._rx.start()
            # before the flight: every run when the flight fits in the read-ahead (no simulation
            # work left for the flight at all), else the worker's first batch
            n_runs = p["n_runs"]
            fits = n_runs and n_runs * z[0].nbytes <= READ_AHEAD_BYTES
            want = n_runs if fits else min(2 * n_batch, n_runs or 2 * n_batch)
            with self._cond:
                while len(self._cache) < want and not (self._error or self._worker_gone
                                                       or self._worker_dead()):
                    self._cond.wait(0.1)
            if self._error or self._worker_gone or self._worker_dead():
                self.close()
                raise RuntimeError(f"truth simulation worker failed before the flight: "
                                   f"{self._error or self._exit_cause()}")

    def _worker_dead(self, grace_s: float = WORKER_GONE_S) -> bool:
        """The worker process has been dead for ``grace_s``, whatever the receiver thread is
        doing (it can be blocked for good in the middle of reading a batch the worker died
        while writing: the pipe's write end is also open here, so that read never ends)."""
        if self.proc is None or self.proc.is_alive():
            return False
        self._dead_since = self._dead_since or time.monotonic()
        return time.monotonic() - self._dead_since >= grace_s

    def _exit_cause(self) -> str:
        code = None if self.proc is None else self.proc.exitcode
        if code is not None and code < 0:
            import signal as _signal

            try:
                return f"it was killed by {_signal.Signals(-code).name}"
            except ValueError:
                return f"it was killed by signal {-code}"
        return "it exited" + (f" with code {code}" if code is not None else "")

    def _receive(self):
        """Receiver thread: batches from the pipe into memory, at most ``READ_AHEAD_BYTES`` (and
        one batch) ahead in hand: memory stays bounded on endless flights."""
        n_batch, n_runs = self.p["batch_runs"], self.p["n_runs"]
        run_bytes = max(sum(a.nbytes for a in next(iter(self._cache.values())) if a is not None), 1)
        ahead = max(n_batch, READ_AHEAD_BYTES // run_bytes)
        gone_since = None
        while not self.stop.is_set():
            with self._cond:
                while len(self._cache) > ahead and not self.stop.is_set():
                    self._cond.wait(0.1)
            try:
                r0, z, times, _, states, _ = self.q.get(timeout=0.1)
            except (OSError, EOFError, ValueError):  # the queue closed under us (close())
                return
            except queue.Empty:
                if self.proc.is_alive():
                    continue
                # it may have exited right after handing over a batch still in the pipe
                gone_since = gone_since or time.monotonic()
                if time.monotonic() - gone_since < WORKER_GONE_S:
                    continue
                with self._cond:
                    self._worker_gone = True
                    self._cond.notify_all()
                return
            with self._cond:
                if r0 == "error":
                    self._error = z
                else:
                    self._store(r0, z, times, states)
                self._cond.notify_all()
            if r0 == "error" or (n_runs and r0 + z.shape[0] >= n_runs):
                return  # failed, or the flight's last batch is in

    def _store(self, r0, z, times, states) -> None:
        self._cache.update({r0 + i: (z[i], None if times is None else times[i])
                            for i in range(z.shape[0])})
        self._states.update({r0 + i: (float(states[i, 0]), float(states[i, 1]))
                             for i in range(z.shape[0])})

    @property
    def runs_ready(self) -> int:
        """Runs simulated and in memory, not yet published."""
        with self._cond:
            return len(self._cache)

    def get(self, r):
        with self._cond:
            while r not in self._cache:
                if self._error:
                    raise RuntimeError(f"truth simulation failed: {self._error}")
                if self.stop.is_set():
                    return None
                if self._worker_gone or self.proc is None or self._worker_dead():
                    raise RuntimeError(f"truth simulation worker exited without run {r} "
                                       f"({self._exit_cause()})")
                self._cond.wait(0.1)
            run = self._cache.pop(r)
            self._cond.notify_all()  # room for the receiver's next batch
            return run

    def flight_state(self, r) -> tuple:
        """(indicated airspeed [kt], gross-weight estimate [kg]) of run r as the HUMS measures
        it (NaN: not measured); once per run, after ``get(r)``."""
        with self._cond:
            return self._states.pop(r, (math.nan, math.nan))

    def close(self):
        self.stop.set()
        if self._rx is not None and self._rx is not threading.current_thread():
            self._rx.join(2)
        if self.proc is not None:
            # a worker in the middle of a batch (about a second of CPU, at idle priority)
            # would see the stop only after it: nothing of it is wanted any more, so it is
            # terminated at once (the node's stop within a second of its SIGTERM)
            self.proc.join(0.1)
            if self.proc.is_alive():
                self.proc.terminate()
                self.proc.join(2)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join(2)
        # nothing more is read from the pipe: the queue's threads must not wait for it at exit
        self.q.cancel_join_thread()
        self.q.close()
