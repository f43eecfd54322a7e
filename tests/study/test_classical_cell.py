"""The classical detector's cell (study/classical.py) on the rotor: it flies the bank cell's own
truth runs (common random numbers), learns from other healthy runs of the same aircraft, takes
the tacho-measured rotor speed as its regressor only where it varies, and identifies a fault
whose signature stands far out of the healthy spread."""
import dataclasses

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.montecarlo import batch_seed
from hums_mmae.study import classical as study_classical
from hums_mmae.study import rigid
from hums_mmae.study.rigid import sensor_set
from hums_truth.rigid import truth as truth_module
from hums_truth.rigid.faults import CASE3_SEVERITY

RUNS, TRAINING = 8, 12


@pytest.fixture(scope='module')
def hub_setup():
    return BankSetup(sensor_set('hub', None), level=None, severities=CASE3_SEVERITY)


def _recording(monkeypatch, module):
    """Record the (fault, seed, n_runs) of every truth flight made through `module`."""
    calls = []
    original = truth_module.simulate_truth

    def simulate(params, fault, sensors, **kw):
        calls.append((None if fault is None else fault.name, kw['seed'], kw['n_runs']))
        return original(params, fault, sensors, **kw)

    monkeypatch.setattr(module, 'simulate_truth', simulate)
    return calls


def test_classical_cell_flies_the_bank_cells_runs_and_learns_from_others(hub_setup, monkeypatch):
    bank_calls = _recording(monkeypatch, rigid)
    bank = rigid.study_cell(hub_setup, 'moisture', runs=RUNS, seed=7, batch=5,
                            severity=CASE3_SEVERITY['moisture'], min_runs=RUNS)
    classical_calls = _recording(monkeypatch, truth_module)
    cell = study_classical.classical_study_cell(
        hub_setup, 'moisture', runs=RUNS, seed=7, batch=5, severity=CASE3_SEVERITY['moisture'],
        min_runs=RUNS, training_runs=TRAINING)
    training = [c for c in classical_calls if c[0] is None]
    flown = [c for c in classical_calls if c[0] is not None]
    # the same truth runs: the bank cell's batches, seeds and sizes
    assert flown == bank_calls == [('moisture', batch_seed(7, 0), 5), ('moisture', batch_seed(7, 1), 3)]
    assert cell['seeds'] == bank['seeds']
    # trained on healthy runs of the case-9 calibration stream of aircraft 0, another seed
    assert training == [(None, 90_000, TRAINING)]
    assert cell['classical']['training_seed'] not in cell['seeds']
    # the JSON shape of study_cell where the keys mean the same
    shared = {'names', 'true_index', 'baseline_index', 'n_runs', 'identified_counts',
              'confusion_row', 'p_fa', 'p_d', 'p_i', 'identification_prob', 'std_error',
              'converged', 'seeds', 'sensors', 'true', 'truth_fidelity', 'aircraft',
              'identified_model'}
    assert shared <= set(cell) and shared <= set(bank)
    assert cell['names'] == bank['names'] and cell['n_runs'] == RUNS
    assert sum(cell['identified_counts']) == RUNS and cell['p_fa'] is None
    # the ideal truth flies at constant speed: the tacho regressor carries nothing, dropped
    assert cell['classical']['regressors_used'] == []
    # moisture (+0.5 % blade mass) moves the hub loads' mean and 1/rev far out of the healthy
    # spread of the ideal truth: detected and identified in every run
    assert cell['classical']['separability']['moisture'] > 20
    assert cell['p_d'] == 1.0 and cell['p_i'] == 1.0


def test_realistic_cell_uses_the_tacho_speed_and_names_its_threshold(hub_setup):
    cell = study_classical.classical_study_cell(
        hub_setup, 'none', runs=RUNS, seed=3, truth='realistic', aircraft=4,
        training_runs=TRAINING, threshold='leave_one_out', p_fa=0.1, min_runs=RUNS)
    summary = cell['classical']
    # the realistic rotor speed varies from run to run: the tacho regressor is used
    assert summary['regressors_used'] == [0]
    assert summary['regressors'] == [study_classical.SPEED_REGRESSOR]
    assert summary['threshold_rule'] == 'leave_one_out' and summary['training_runs'] == TRAINING
    assert summary['training_seed'] == 90_004
    assert cell['p_fa'] is not None and 0.0 <= cell['p_fa'] <= 1.0 and cell['p_d'] is None
    assert np.isfinite(summary['mean_d2']) and summary['features'] == 6 * 5


def test_tacho_speed_from_the_records_sample_times(hub_setup):
    params = hub_setup.params()
    rec = truth_module.simulate_truth(params, None, hub_setup.sensors, n_runs=2, n_revs=3, seed=1)
    np.testing.assert_allclose(study_classical.tacho_speed_deviation(rec, params.rotor_speed),
                               0.0, atol=1e-12)
    rec = dataclasses.replace(rec, t_run_s=np.stack([rec.t_s * 1.01, rec.t_s / 1.02]))  # slower, faster
    np.testing.assert_allclose(study_classical.tacho_speed_deviation(rec, params.rotor_speed)[:, 0],
                               [1 / 1.01 - 1, 0.02], rtol=1e-9)
