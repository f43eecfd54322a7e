"""The bank on the real rotor: nonlinear truth against the filters' own linearizations."""
import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.decisions import single_run_decision
from hums_mmae.study.rigid import sensor_set, study_cell
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth


def tip_setup(noise, level=3, p_min=5e-4):
    return BankSetup(sensor_set('tip', noise), level=level, p_min=p_min)


def test_large_pitch_link_fault_identified_at_low_noise():
    result = study_cell(tip_setup(1e-4, level=5), 'pitch_link', runs=20, batch=20, min_runs=20)
    assert result['identified_model'] == 'pitch_link'
    assert result['p_i'] >= 0.95 and result['n_runs'] == 20


def test_undamaged_rotor_not_flagged_at_low_noise():
    result = study_cell(tip_setup(1e-4), 'none', runs=20, batch=20, min_runs=20)
    assert result['p_fa'] <= 0.05


def test_probabilities_stay_near_equal_when_noise_swamps_the_signatures():
    setup = tip_setup(5.0)       # 5 m / 5 rad of tip noise: no signature survives
    rec = simulate_truth(setup.params(), Fault('pitch_link', level=3), setup.sensors, n_runs=10,
                         n_revs=1, seed=3)
    bank = setup.bank()
    bank.reset(10)
    prob = bank.run(rec.z).prob
    assert np.all(np.abs(prob[:, -1] - 0.2) < 0.1)
    np.testing.assert_allclose(prob.sum(axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize('p_min, recovers', [(5e-4, True), (0.0, False)])
def test_floor_lets_the_bank_follow_a_change_of_the_truth(p_min, recovers):
    """3 revolutions of the undamaged rotor, then 1 of a heavier blade (moisture +3 %)."""
    setup = tip_setup(1e-3, p_min=p_min)
    params = setup.params()
    before = simulate_truth(params, None, setup.sensors, n_runs=4, n_revs=3, seed=11).z
    after = simulate_truth(params, Fault('moisture', level=3), setup.sensors, n_runs=4, n_revs=1,
                           seed=12).z
    bank = setup.bank()
    bank.reset(4)
    prob = bank.run(np.concatenate([before, after], axis=1)).prob
    names = setup.names
    assert np.all(prob[:, 3 * 128 - 1, names.index('baseline')] > 0.9)
    last = single_run_decision(prob, 128, revolution=4)
    moved = np.mean(np.asarray(last.identified) == names.index('moisture'))
    assert (moved == 1.0) if recovers else (moved < 1.0)
    assert np.all(np.isfinite(np.log(prob[:, -1, :] + 1e-300)))
