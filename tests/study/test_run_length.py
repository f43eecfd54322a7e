"""The single run's length is a parameter (issue 27 item 4): cells of 5 and 50 revolutions never
share a cache key or truth runs, the paper's 5-revolution cells keep the keys they had, runs fly
the requested length, and the bank cell, the classical cell, the CLI and the calibration's
Monte Carlo all take it."""
import numpy as np
import pytest

from hums_mmae.cli import build_parser
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.study import cells, rigid
from hums_mmae.study import classical as study_classical
from hums_mmae.study.cells import CellSpec
from hums_mmae.study.rigid import sensor_set
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS, check_run_revs
from hums_truth.rigid import truth as truth_module
from hums_truth.rigid.faults import CASE3_SEVERITY


def test_a_50_rev_cell_and_a_5_rev_cell_have_different_keys_and_truth_runs():
    five, fifty = CellSpec(sensors='hub', severities='case3', level=None), \
        CellSpec(sensors='hub', severities='case3', level=None, revs=50)
    assert five.revs == DEFAULT_RUN_REVS == 5
    assert five.key != fifty.key
    assert five.truth_group != fifty.truth_group
    assert five.truth_seed != fifty.truth_seed
    realistic = dict(sensors='hub', truth_model='light_100ft', aircraft=4)
    assert CellSpec(**realistic).key != CellSpec(**realistic, revs=50).key
    assert CellSpec(**realistic).truth_seed != CellSpec(**realistic, revs=50).truth_seed
    # the paper's cells: the field is left out of the key, seed and truth group at its default
    assert 'revs' not in five.as_dict() and fifty.as_dict()['revs'] == 50
    assert CellSpec(**five.as_dict()) == five and CellSpec(**fifty.as_dict()) == fifty


@pytest.mark.parametrize('bad', [0, MAX_RUN_REVS + 1, 2.5, '5', True])
def test_a_run_length_outside_1_to_max_is_refused(bad):
    with pytest.raises(ValueError, match='revs'):
        CellSpec(revs=bad)
    with pytest.raises(ValueError):
        check_run_revs(bad)


def _record_revs(monkeypatch, module):
    calls = []
    original = truth_module.simulate_truth

    def simulate(params, fault, sensors, **kw):
        calls.append(kw['n_revs'])
        return original(params, fault, sensors, **kw)

    monkeypatch.setattr(module, 'simulate_truth', simulate)
    return calls


def test_cells_fly_runs_of_the_requested_length(monkeypatch, tmp_path):
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path))
    flown = _record_revs(monkeypatch, rigid)
    spec = CellSpec(sensors='hub', severities='case3', level=None, truth='none', runs=2,
                    min_runs=2, revs=3)
    result = cells.run_cell(spec.as_dict())
    assert flown == [3] and result['revs_per_run'] == 3 and result['n_runs'] == 2
    assert cells.cell_path(spec).exists() and result['spec']['revs'] == 3
    assert not cells.cell_path(CellSpec(**{**spec.as_dict(), 'revs': 5})).exists()
    single = rigid.single_run(spec.bank_setup(), 'none', revs=2)
    assert np.asarray(single['fitness_per_revolution']).shape[0] == 2
    assert len(single['time_s']) == 2 * spec.samples_per_rev


def test_the_classical_cell_trains_and_decides_on_runs_of_the_requested_length(monkeypatch):
    flown = _record_revs(monkeypatch, truth_module)
    setup = BankSetup(sensor_set('hub', None), level=None, severities=CASE3_SEVERITY)
    cell = study_classical.classical_study_cell(setup, 'none', runs=2, min_runs=2,
                                                training_runs=4, revs=3)
    assert set(flown) == {3} and cell['revs_per_run'] == 3


def test_the_cli_takes_the_run_length():
    parser = build_parser()
    assert parser.parse_args(['study', 'cell', '--revs', '50']).revs == 50
    assert parser.parse_args(['study', 'cell']).revs == DEFAULT_RUN_REVS
    assert parser.parse_args(['run', '--revs', '7']).revs == 7
    for flag in ('--revs', '--revs-per-run'):   # calibrate: both spellings, one destination
        assert parser.parse_args(['calibrate', '--out', 'c.json', flag, '50']).revs == 50
    with pytest.raises(SystemExit):
        parser.parse_args(['study', 'cell', '--revs', '0'])
