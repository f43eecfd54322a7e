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


def _lag(modes, form):
    return [m for m in modes if m['mode'].startswith(f'blade lag {form}')]


def test_floquet_modes_are_named_by_their_states(check):
    """Issue 15: every multiplier carries its frequency, damping and the states taking part; the
    largest one is a slow fuselage (flight-dynamics) mode, and the two lag modes are there, the
    collective one with the fuselage yaw it reacts on."""
    for h in check['hypotheses']:
        modes = h['floquet_modes']
        mults = [m['multiplier'] for m in modes]
        assert mults == sorted(mults, reverse=True)
        assert mults[0] == pytest.approx(h['floquet_max_multiplier'], rel=1e-9)
        for m in modes:
            assert set(m) >= {'multiplier', 'frequency_per_rev', 'damping_ratio', 'mode'}
            assert m['mode'] and 0.0 <= m['frequency_per_rev'] < 30
            assert -1.0 <= m['damping_ratio'] <= 1.0
        assert modes[0]['mode'].startswith('fuselage') and modes[0]['frequency_per_rev'] < 0.1
        (collective,), (differential,) = _lag(modes, 'collective'), _lag(modes, 'differential')
        assert 'fuselage yaw' in collective['mode']
        assert 0.2 < collective['frequency_per_rev'] < 0.5
        assert 0.2 < differential['frequency_per_rev'] < 0.6 and differential['damping_ratio'] > 0
    locked = check['hypotheses'][0]['lag_modes_hub_locked']
    assert sorted(m['mode'] for m in locked) == ['blade lag collective', 'blade lag differential']
    assert locked[0]['frequency_per_rev'] == pytest.approx(0.276, abs=0.01)   # hub fixed: 0.28/rev


def test_airframe_hold_leaves_the_lag_modes_to_the_rotor(check):
    """Issue 15: the low-bandwidth hold does not damp the in-plane modes: the coupled differential
    lag multiplier is the hub-locked one (with the old 0.5 Hz / 0.7 hold on every DOF it was
    0.829 against 0.842, the collective 0.734); the collective lag keeps the reaction of the free
    yaw inertia (a physical coupling), so it stays lower, but closer than with the old hold."""
    h = check['hypotheses'][0]
    locked = h['lag_modes_hub_locked'][0]['multiplier']
    (differential,) = _lag(h['floquet_modes'], 'differential')
    (collective,) = _lag(h['floquet_modes'], 'collective')
    assert differential['multiplier'] == pytest.approx(locked, abs=0.01)
    assert locked - collective['multiplier'] < 0.5 * (0.842 - 0.734)
    base, fault = check['hypotheses'][0], check['hypotheses'][2]
    # the weaker lag damper raises the coupled lag multipliers (less damping)
    for form in ('collective', 'differential'):
        assert _lag(fault['floquet_modes'], form)[0]['multiplier'] > \
            _lag(base['floquet_modes'], form)[0]['multiplier'] + 0.02
