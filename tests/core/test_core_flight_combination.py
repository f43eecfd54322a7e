"""A flight's profile from its runs' (docs/method.md 4.3, E49 against E21's sum): an outlying
run among agreeing ones is tempered by its Huber weight and the flight's estimate moves toward
the others; runs that agree give E21's sum; a 2-run flight is E21's sum; bad inputs are named
errors. Pure core, synthetic quadratic profiles (a signature linear in c), seeded."""
import numpy as np
import pytest

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_mmae.core.errors import ParameterError

LIMIT = 0.68
GRID = np.linspace(0.0, 1.25 * LIMIT, 11)     # the campaign's lag-damper grid
SD = 0.4 * LIMIT                              # a single run's profile sd (the hub's lag damper)


def _runs(peaks, sd=SD):
    """(runs, G) quadratic profiles peaking at `peaks` with sd `sd` (E38 reads them exactly)."""
    peaks = np.asarray(peaks, dtype=float)
    return -0.5 * ((GRID[None, :] - peaks[:, None]) / sd) ** 2


def _fit(profile):
    return sv.likelihood_fit(profile, GRID)[0].change


def test_an_outlying_run_is_tempered_and_the_estimate_moves_toward_the_others():
    rng = np.random.default_rng(49)
    for _ in range(40):
        # five runs that scatter as their sd says about 0.1 L, one 2.5 L above them
        peaks = np.append(0.1 * LIMIT + SD * rng.standard_normal(5), 0.1 * LIMIT + 10 * SD)
        ll = _runs(peaks)
        fc = sv.huber_flight_profile(ll, GRID)
        assert np.argmin(fc.weights) == 5 and fc.weights[5] < 0.6
        assert fc.down_weighted >= 1
        np.testing.assert_allclose(fc.profile, fc.weights @ ll, rtol=1e-12)
        others = _fit(ll[:5].sum(axis=0))
        robust, summed = _fit(fc.profile), _fit(ll.sum(axis=0))
        assert abs(robust - others) < 0.7 * abs(summed - others)
        # E23's flight estimate moves the same way
        e_sum, e_rob = (sv.estimate('lag_damper', p, GRID)[0].change
                        for p in (ll.sum(axis=0), fc.profile))
        assert e_rob < e_sum


def test_agreeing_runs_give_the_sums_estimate():
    rng = np.random.default_rng(21)
    untouched, moved = 0, []
    for _ in range(300):
        ll = _runs(0.3 * LIMIT + SD * rng.standard_normal(6))   # Gaussian runs, sd as stated
        fc = sv.huber_flight_profile(ll, GRID)
        untouched += fc.down_weighted == 0
        if fc.down_weighted == 0:
            np.testing.assert_array_equal(fc.profile, ll.sum(axis=0))   # E21's sum exactly
        moved.append(_fit(fc.profile) - _fit(ll.sum(axis=0)))
    assert untouched / 300 > 0.75
    # where a run was tempered, by chance, the flight moves little against its sd (SD / sqrt 6)
    assert np.mean(np.abs(moved)) < 0.05 * SD / np.sqrt(6)


def test_a_two_run_flight_is_the_sum_however_its_runs_disagree():
    for gap in (0.0, 0.5, 2.0, 8.0):
        ll = _runs([0.1 * LIMIT, 0.1 * LIMIT + gap * SD])
        fc = sv.huber_flight_profile(ll, GRID)
        assert fc.down_weighted == 0
        np.testing.assert_array_equal(fc.profile, ll.sum(axis=0))
        assert fc.residuals[0] == pytest.approx(-fc.residuals[1])


def test_combine_flight_runs_sum_and_huber():
    rng = np.random.default_rng(5)
    runs = np.stack([_runs(0.2 * LIMIT + SD * rng.standard_normal(6)) for _ in range(4)])
    runs[2, 3] = _runs([3.0 * LIMIT])[0]            # flight 2's run 3 an outlier
    summed, down = tr.combine_flight_runs(runs, GRID)            # the default: E21's sum
    np.testing.assert_array_equal(summed, runs.sum(axis=1))
    assert down == [0, 0, 0, 0]
    huber = tr.TrendSettings(flight_combination='huber')
    robust, down = tr.combine_flight_runs(runs, GRID, huber)
    assert down[2] >= 1
    assert _fit(robust[2]) < _fit(summed[2])
    # flights of different run counts (the ground station's): a 1-run flight is its run
    ragged = [runs[0, :1], runs[1, :3], runs[2]]
    out, down = tr.combine_flight_runs(ragged, GRID, huber)
    assert out.shape == (3, GRID.size) and down[0] == 0
    np.testing.assert_array_equal(out[0], runs[0, 0])


def test_a_larger_threshold_tempers_less():
    ll = _runs([0.0, 0.05, -0.05, 0.1, 0.02, 2.0 * LIMIT])
    w = [sv.huber_flight_profile(ll, GRID, h).weights[5] for h in (1.0, 2.0, 4.0)]
    assert w[0] < w[1] < w[2] <= 1.0


def test_bad_inputs_are_named_errors():
    ll = _runs([0.1, 0.2, 0.3])
    with pytest.raises(ParameterError, match='1 run'):
        sv.huber_flight_profile(ll[:1], GRID)
    with pytest.raises(ParameterError, match='shape'):
        sv.huber_flight_profile(ll[0], GRID)
    with pytest.raises(ParameterError, match='shape'):
        sv.huber_flight_profile(ll[:, :-1], GRID)
    bad = ll.copy()
    bad[1, 4] = np.nan
    with pytest.raises(ParameterError, match='NaN'):
        sv.huber_flight_profile(bad, GRID)
    for h in (0.5, np.nan, 11.0):
        with pytest.raises(ParameterError, match='threshold'):
            sv.huber_flight_profile(ll, GRID, h)
    with pytest.raises(ParameterError, match='flight_combination'):
        tr.TrendSettings(flight_combination='median')
    with pytest.raises(ParameterError, match='huber_threshold'):
        tr.TrendSettings(flight_combination='huber', huber_threshold=0.0)
    with pytest.raises(ParameterError, match='flight 1'):
        tr.combine_flight_runs([ll, ll[:, :-1]], GRID)
    with pytest.raises(ParameterError, match='flight 0'):
        tr.combine_flight_runs([ll[:0]], GRID)
