"""The model check of issue 2: spec frequency ranges, Floquet stability, trim, linearization."""
import pytest

from hums_truth.rigid.check import SPEC_RANGES, model_check


@pytest.fixture(scope='module')
def check(params):
    return model_check(params, level=3)


def test_model_check_passes_for_baseline_and_every_fault(check):
    assert check['passed'], check['failures']
    assert [h['hypothesis'] for h in check['hypotheses']] == [
        'baseline', 'pitch_link -20%', 'lag_damper -68%', 'pitch_bearing x6', 'moisture +3.0%']


@pytest.mark.parametrize('dof', sorted(SPEC_RANGES))
def test_rotating_frequencies_in_spec_ranges(check, dof):
    low, high = SPEC_RANGES[dof]
    for h in check['hypotheses']:
        for value in h['natural_frequency_per_rev'][dof]:
            assert low <= value <= high, (h['hypothesis'], dof, value)


def test_faults_change_only_their_own_blade_frequency(check):
    base = check['hypotheses'][0]['natural_frequency_per_rev']
    pitch_link = check['hypotheses'][1]['natural_frequency_per_rev']
    assert pitch_link['pitch'][0] < base['pitch'][0] - 0.2      # softer link, blade 1
    assert pitch_link['pitch'][1] == pytest.approx(base['pitch'][1], rel=1e-9)


def test_floquet_stable_and_trim_met(check):
    for h in check['hypotheses']:
        assert h['floquet_max_multiplier'] < 1.0
        assert h['trim']['residual'] < 1e-8
        assert h['trim']['thrust_N'] == pytest.approx(h['trim_targets']['lift_N'], rel=1e-8)


def test_linearization_error_small_and_shrinking(check):
    for h in check['hypotheses']:
        err = h['linearization_error']
        assert err['0.001'] < 0.01
        assert err['0.001'] < 0.3 * err['0.01']     # first-order: ~10x smaller for 10x smaller
        assert h['linearization_error_zoh_1e-3'] < 0.02
