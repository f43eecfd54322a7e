"""The ground station's run length (issue 27 item 4): `revs_per_run` is a declared parameter with
its range; the final decision it counts is the last revolution of such a run, and a calibration
file of runs of another length is refused at start-up, naming both lengths."""
import json

import pytest

from hums_mmae.nodes import ground_station_node, ground_station_store
from hums_mmae.nodes.ground_station_params import PARAMS
from hums_runtime import parameters
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS


def _params(**kw):
    return parameters.validate_params(PARAMS, {"verdict_mode": "n_of_nd", **kw})


def test_revs_per_run_is_declared_with_its_range():
    assert _params()['revs_per_run'] == DEFAULT_RUN_REVS
    assert _params(revs_per_run=50)['revs_per_run'] == 50
    for bad in (0, MAX_RUN_REVS + 1):
        with pytest.raises(parameters.ParameterError, match="'revs_per_run'"):
            _params(revs_per_run=bad)


def test_the_final_decision_is_the_last_revolution_of_the_run():
    assert ground_station_node.is_final_of_run(4, 5)
    assert ground_station_node.is_final_of_run(49, 50)
    assert not ground_station_node.is_final_of_run(4, 50)


def _cells(path, revs):
    cell = {'names': ['baseline', 'moisture'], 'true_index': 0, 'p_fa': 0.1, 'p_d': None}
    damaged = {'names': ['baseline', 'moisture'], 'true_index': 1, 'p_fa': None, 'p_d': 0.9}
    if revs is not None:
        cell['revs_per_run'] = damaged['revs_per_run'] = revs
    path.write_text(json.dumps({'none': cell, 'moisture': damaged}))
    return str(path)


def test_a_calibration_of_another_run_length_is_refused(tmp_path):
    fifty = _cells(tmp_path / 'fifty.json', 50)
    old = _cells(tmp_path / 'old.json', None)           # made before the length was recorded
    assert ground_station_store.calibration_run_revs(fifty) == 50
    assert ground_station_store.calibration_run_revs(old) == DEFAULT_RUN_REVS
    design = ground_station_node.design_from_params(_params(design_file=fifty, revs_per_run=50))
    assert (design.p_fa, design.p_d) == (0.1, 0.9)
    with pytest.raises(parameters.ParameterError, match='50-revolution runs.*5-revolution runs'):
        ground_station_node.design_from_params(_params(design_file=fifty))
    with pytest.raises(parameters.ParameterError, match="'revs_per_run'"):
        ground_station_node.design_from_params(_params(design_file=old, revs_per_run=50))
    cal = tmp_path / 'cal.json'    # a `hums calibrate --monte-carlo` file records it once
    cal.write_text(json.dumps({'format': 'hums-calibration',
                               'monte_carlo': {'revs_per_run': 50, 'cells': {}}}))
    assert ground_station_store.calibration_run_revs(cal) == 50
