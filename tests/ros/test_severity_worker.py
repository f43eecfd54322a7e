"""The MMAE node's severity worker (nodes/severity_worker.py, issue 31, E21-E23) and its start-up
cost (issue 28.15, docs/mmae.md "The MMAE node's cost"): the worker reads and keeps the periodic
Riccati solutions of its grid filters in the node's disk cache, the numbers it then gives being
those of a fresh solve, bit for bit."""

import numpy as np
import pytest

from hums_mmae.core import riccati
from hums_mmae.core import severity as sv
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.nodes import severity_worker as sw
from hums_sensors import SensorSet
from hums_truth.cache import cache_dir
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

GRID = (0.0, 0.1, 0.2)   # the pitch link's changes: a small grid, the bank's 0.2 among them


@pytest.fixture
def worker_state():
    """The worker's module state and the Riccati caches as a fresh worker process has them (the
    node's cache directory: the model cache's, hums_truth.cache.cache_dir); all restored
    afterwards."""
    saved = dict(sw._SETUPS), dict(sw._ESTIMATORS)
    sw._SETUPS.clear()
    sw._ESTIMATORS.clear()
    riccati.clear_cache()
    yield cache_dir()
    riccati.set_disk_cache(None)
    riccati.clear_cache()
    sw._SETUPS.clear()
    sw._ESTIMATORS.clear()
    sw._SETUPS.update(saved[0])
    sw._ESTIMATORS.update(saved[1])


def _job(setup, seed):
    rec = simulate_truth(setup.params(), Fault("pitch_link", severity=0.2), setup.sensors, n_runs=1,
                         n_revs=2, samples_per_rev=setup.samples_per_rev, seed=seed)
    return sw.SeverityJob(0, 0, "pitch_link", ("pitch_link",), rec.z[0], None, None)


def test_the_worker_reads_its_grid_filters_riccati_solutions_from_the_node_cache(worker_state):
    setup = BankSetup(SensorSet(["tip"]), level=3)
    job = _job(setup, seed=3)

    def start_and_estimate(disk: bool):
        """A worker's start (its module state and Riccati caches new) and one estimate."""
        riccati.clear_cache()
        sw._ESTIMATORS.clear()
        sw._init_worker({None: setup}, 0)
        if not disk:
            riccati.set_disk_cache(None)
        sw._ESTIMATORS[None] = sv.SeverityEstimator(   # what _estimator builds, on GRID
            setup, sv.bank_references(setup), grids={"pitch_link": GRID})
        return sw._estimate(job)[0], riccati.cache_info()

    _, kept = start_and_estimate(disk=True)      # solved, or read as an earlier start kept them
    assert kept["disk_dir"] == str(worker_state)
    assert kept["solves"] + kept["disk_hits"] == len(GRID)
    solved, info = start_and_estimate(disk=False)   # what the worker did before: solve them
    assert info["solves"] == len(GRID) and info["disk_hits"] == 0
    read, info = start_and_estimate(disk=True)    # a worker started again: nothing solved
    assert info["solves"] == 0 and info["disk_hits"] == len(GRID)
    np.testing.assert_array_equal(read.profile, solved.profile)   # bit for bit
    assert (read.estimate.change, read.estimate.low, read.estimate.high) == \
        (solved.estimate.change, solved.estimate.low, solved.estimate.high)
    assert read.samples_used == solved.samples_used == job.z.shape[0]


def test_a_fault_is_built_on_its_first_estimate_when_not_warmed(worker_state):
    """severity_estimates 'identified' warms no sub-bank (mmae_node._start_severity): the first
    estimate of a fault builds it, and only it."""
    setup = BankSetup(SensorSet(["tip"]), level=3)
    sw._init_worker({None: setup}, 0)
    sw._start()
    sw._ESTIMATORS[None] = est = sv.SeverityEstimator(
        setup, sv.bank_references(setup), grids={f: GRID for f in sv.bank_references(setup)})
    assert est._banks == {}
    out = sw._estimate(_job(setup, seed=4))
    assert [r.fault for r in out] == ["pitch_link"] and list(est._banks) == ["pitch_link"]
    assert out[0].estimate is not None and 0.0 <= out[0].estimate.change <= GRID[-1]


def test_the_worker_process_starts_at_once_without_building_a_sub_bank():
    """The node's worker with nothing to warm ('identified'): its process started and its imports
    done (wait_started), nothing pending, and stopped at once when idle."""
    setup = BankSetup(SensorSet(["tip"]), level=3)
    worker = sw.SeverityWorker({None: setup}, warm=())
    try:
        assert worker.wait_started(120.0)
        assert worker.pending() == 0 and worker.done() == [] and worker.failures == 0
    finally:
        worker.close()
