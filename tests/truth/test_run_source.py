"""The truth node's run source: the same runs as simulate_truth, the worker's in-flight
scheduling, bounded read-ahead and a clear error when the worker dies (no ROS)."""
import os
import time

import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.rigid.truth import simulate_truth
from hums_truth.run_source import IDLE_MAX_CPU_FRACTION, RunSource, in_flight_policy

TIP = SensorSet.from_names(['tip'], noise={'tip': 1e-3})


def flight(**kw):
    p = {'batch_runs': 1, 'n_runs': 3, 'revs_per_run': 2, 'samples_per_rev': 128, 'seed': 7,
         'scatter': 0.0, 'real_time_factor': 1.0, 'simulation_priority': 'auto'}
    p.update(kw)
    return p


def test_auto_policy_is_idle_only_for_a_light_simulation():
    assert in_flight_policy('auto', 0.1, 7.4) == 'idle'  # 1x: ~10 % of a core
    assert in_flight_policy('auto', IDLE_MAX_CPU_FRACTION * 2.0, 2.0) == 'idle'
    assert in_flight_policy('auto', 0.8, 1.5) == 'batch'  # 5x: half a core
    assert in_flight_policy('idle', 10.0, 1.0) == 'idle'
    assert in_flight_policy('batch', 0.0, 1.0) == 'batch'


def test_runs_equal_simulate_truth_and_a_short_flight_is_all_simulated_before_it_starts(params):
    src = RunSource(params, None, TIP, flight())
    try:
        assert src.proc is not None and src.runs_ready == 3 and sorted(src._cache) == [0, 1, 2]
        runs = [src.get(r) for r in range(3)]
        assert all(t is None for _, t in runs)   # the ideal truth: the nominal sample grid
    finally:
        src.close()
    ref = simulate_truth(params, None, TIP, n_runs=3, n_revs=2, seed=7)
    for r in range(3):
        np.testing.assert_allclose(runs[r][0], ref.z[r], rtol=0, atol=1e-12)
    assert not src.proc.is_alive()


def test_the_worker_outlives_its_last_batch_until_the_flight_ends(params):
    """Its teardown must not land inside the flight: it exits when stopped, not when done."""
    src = RunSource(params, None, TIP, flight(n_runs=4, batch_runs=1))
    try:
        deadline = time.monotonic() + 20
        while len(src._cache) < 4 and time.monotonic() < deadline:  # every run read ahead
            time.sleep(0.05)
        assert len(src._cache) == 4
        time.sleep(1.0)
        assert src.proc.is_alive()
    finally:
        src.close()
    assert not src.proc.is_alive()


@pytest.mark.skipif(not hasattr(os, 'SCHED_IDLE'), reason='no SCHED_IDLE here')
def test_a_light_simulation_makes_the_worker_an_idle_job(params):
    """"auto" runs the worker SCHED_IDLE when its first batch needed at most a tenth of a core at
    the flight's rate. At 1x a batch costs 0.1-0.25 s of CPU per 1.85 s of flight depending on
    the machine (5-14 % of a core: either side of the threshold), so the flight here is flown at
    a quarter of real time: 1-3.5 % of a core on any machine this runs on."""
    # endless: the worker stays alive; 2 runs of 5 revolutions = 7.4 s of flight at rtf 0.25
    src = RunSource(params, None, TIP, flight(n_runs=0, batch_runs=2, revs_per_run=5,
                                              real_time_factor=0.25))
    try:
        assert os.sched_getscheduler(src.proc.pid) == os.SCHED_IDLE
    finally:
        src.close()


@pytest.mark.skipif(not hasattr(os, 'SCHED_BATCH'), reason='no SCHED_BATCH here')
def test_a_heavy_simulation_keeps_the_worker_a_batch_job(params):
    """Ten times faster than real time the simulation needs a real share of a core: batch."""
    src = RunSource(params, None, TIP, flight(n_runs=0, batch_runs=2, revs_per_run=5,
                                              real_time_factor=10.0))
    try:
        assert os.sched_getscheduler(src.proc.pid) == os.SCHED_BATCH
    finally:
        src.close()


@pytest.mark.skipif(not hasattr(os, 'SCHED_BATCH'), reason='no SCHED_BATCH here')
def test_batch_policy_is_a_niced_batch_job(params):
    src = RunSource(params, None, TIP, flight(n_runs=0, simulation_priority='batch'))
    try:
        assert os.sched_getscheduler(src.proc.pid) == os.SCHED_BATCH
        assert os.getpriority(os.PRIO_PROCESS, src.proc.pid) >= 10
    finally:
        src.close()


def test_read_ahead_is_bounded_on_an_endless_flight(params, monkeypatch):
    from hums_truth import run_source

    monkeypatch.setattr(run_source, "READ_AHEAD_BYTES", 1)  # at least one batch, then stop
    src = RunSource(params, None, TIP, flight(n_runs=0, batch_runs=2))
    try:
        time.sleep(3.0)  # the worker would run far ahead without back-pressure
        assert len(src._cache) <= 2 * 2
        for r in range(6):
            assert src.get(r)[0].shape == (256, len(TIP.channels))
    finally:
        src.close()


def test_a_dead_worker_is_a_clear_error_not_a_hang(params):
    src = RunSource(params, None, TIP, flight(n_runs=0))
    try:
        src.proc.kill()
        src.proc.join(5)
        t = time.monotonic()
        with pytest.raises(RuntimeError, match='worker exited without run'):
            for r in range(50):
                src.get(r)
        assert time.monotonic() - t < 10
    finally:
        src.close()


def test_a_realistic_truth_hands_over_each_runs_own_sample_times(params):
    """A varying rotor speed: the runs (batch 0 here, the rest from the worker) are
    simulate_truth's with the fidelity and aircraft, with their sample times."""
    from hums_truth.fidelity import truth_spec

    fid = truth_spec('realistic')
    src = RunSource(params, None, TIP, flight(n_runs=3, aircraft=2), fid)
    try:
        runs = [src.get(r) for r in range(3)]
    finally:
        src.close()
    ref = simulate_truth(params, None, TIP, n_runs=3, n_revs=2, seed=7, fidelity=fid, aircraft=2)
    nominal = 2 * np.pi / (params.rotor_speed * 128)
    assert src.dt_s == nominal
    for r, (z, t) in enumerate(runs):
        np.testing.assert_array_equal(z, ref.z[r])
        np.testing.assert_array_equal(t, ref.t_run_s[r])
        assert t[0] == 0.0 and 1e-5 < np.abs(np.diff(t) / nominal - 1).max() < 0.03
