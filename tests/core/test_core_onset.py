"""core/onset.py: Page's CUSUM per fault on the revolution's log-likelihood ratio (E28), the
onset estimate (E29), the Brook-Evans ARL against a simulation, the threshold design, and the
named errors of bad input. Seeded; property tests with hypothesis."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hums_mmae.core.errors import DimensionError, MMAEError, ParameterError
from hums_mmae.core.onset import (
    OnsetDetector,
    OnsetEstimate,
    cusum_arl,
    cusum_path,
    design_threshold,
    false_alarms_per_hour,
    revolution_log_likelihoods,
    revolutions_per_hour,
)

NAMES = ("baseline", "pitch_link", "lag_damper")
SETTINGS = settings(max_examples=60, deadline=None, database=None)


def _reference(ll, healthy, h, drift):
    """E28/E29 written out as a plain loop over one run: (alarm, fault index, onset) or None."""
    faults = [j for j in range(ll.shape[1]) if j != healthy]
    g = [0.0] * len(faults)
    start = [-1] * len(faults)
    for n in range(ll.shape[0]):
        for i, j in enumerate(faults):
            new = max(0.0, g[i] + ll[n, j] - ll[n, healthy] - drift)
            if g[i] <= 0.0 < new:
                start[i] = n
            g[i] = new
        over = [i for i in range(len(faults)) if g[i] >= h]
        if over:
            best = max(over, key=lambda i: (g[i], -i))
            return n, best, start[best]
    return None


def test_step_change_is_found_at_its_revolution():
    rng = np.random.default_rng(9101)
    ll = rng.normal(0.0, 1.0, (40, 3))
    ll[:, 0] += 5.0   # healthy fits better before the change
    ll[20:, 0] -= 10.0
    ll[20:, 2] += 8.0   # the lag damper after it
    det = OnsetDetector(NAMES, "baseline", threshold=20.0)
    out = None
    for n in range(40):
        est = det.update(n, 1000 + n * 184_800_000, ll[n])
        if est is not None and out is None:
            out = est
            assert n >= 20
    assert isinstance(out, OnsetEstimate)
    assert out.hypothesis == "lag_damper"
    assert out.onset_revolution == 20
    assert out.onset_stamp_ns == 1000 + 20 * 184_800_000
    assert out.alarm_revolution in (21, 22, 23)
    assert out.statistic >= 20.0
    assert det.estimate is out   # latched
    assert det.update(40, 10**13, ll[0]) is out


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_hyp=st.integers(2, 5), healthy=st.integers(0, 4),
       h=st.floats(0.1, 30.0), drift=st.sampled_from([0.0, 0.5, 2.0]),
       revs=st.integers(1, 30), shift=st.floats(-3.0, 3.0))
def test_streaming_batch_and_reference_agree(seed, n_hyp, healthy, h, drift, revs, shift):
    healthy %= n_hyp
    rng = np.random.default_rng(seed)
    ll = rng.normal(0.0, 3.0, (2, revs, n_hyp))
    ll[..., healthy] += shift
    path = cusum_path(ll, healthy, h, drift)
    names = tuple(f"h{j}" for j in range(n_hyp))
    faults = [j for j in range(n_hyp) if j != healthy]
    for r in range(2):
        det = OnsetDetector(names, names[healthy], h, drift)
        first = None
        for n in range(revs):
            est = det.update(n, 10 * n, ll[r, n])
            np.testing.assert_allclose(list(det.statistics.values()), path.statistic[r, n],
                                       rtol=0, atol=0)
            if est is not None and first is None:
                first = est
        ref = _reference(ll[r], healthy, h, drift)
        if ref is None:
            assert first is None and path.alarm_revolution[r] == -1
            continue
        alarm, k, onset = ref
        assert (first.alarm_revolution, first.hypothesis, first.onset_revolution) == (
            alarm, names[faults[k]], onset)
        assert (path.alarm_revolution[r], path.hypothesis[r], path.onset_revolution[r]) == (
            alarm, k, onset)
        assert 0 <= first.onset_revolution <= first.alarm_revolution
        assert first.onset_stamp_ns == 10 * first.onset_revolution
        assert first.statistic >= h
        assert (path.statistic >= 0).all()


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), revs=st.integers(2, 20))
def test_reset_forgets_and_gaps_are_allowed(seed, revs):
    rng = np.random.default_rng(seed)
    ll = rng.normal(0.0, 5.0, (revs, 3))
    det = OnsetDetector(NAMES, "pitch_link", 4.0)
    for n in range(revs):
        det.update(3 * n, 7 * n, ll[n])   # gaps of two revolutions
    det.reset()
    assert det.estimate is None and det.last_revolution is None
    assert all(v == 0.0 for v in det.statistics.values())
    det.update(0, 0, ll[0])  # revolution 0 again after the reset


def test_bad_input_raises_named_errors():
    with pytest.raises(ParameterError):
        OnsetDetector(NAMES, "healthy", 5.0)   # not a hypothesis
    with pytest.raises(ParameterError):
        OnsetDetector(("a", "a"), "a", 5.0)
    with pytest.raises(ParameterError):
        OnsetDetector(("a",), "a", 5.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParameterError):
            OnsetDetector(NAMES, "baseline", bad)
    for bad in (-0.1, math.nan):
        with pytest.raises(ParameterError):
            OnsetDetector(NAMES, "baseline", 5.0, drift=bad)
    det = OnsetDetector(NAMES, "baseline", 5.0)
    with pytest.raises(DimensionError):
        det.update(0, 0, np.zeros(2))
    with pytest.raises(DimensionError):
        det.update(0, 0, np.zeros((3, 1)))
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ParameterError):
            det.update(0, 0, [0.0, bad, 0.0])
    with pytest.raises(ParameterError):
        det.update(-1, 0, np.zeros(3))
    with pytest.raises(ParameterError):
        det.update(1.5, 0, np.zeros(3))
    det.update(4, 100, np.zeros(3))
    for rev, stamp in ((4, 200), (3, 200), (5, 100), (5, 50)):
        with pytest.raises(ParameterError) as err:
            det.update(rev, stamp, np.zeros(3))
        assert isinstance(err.value, MMAEError)
    det.update(5, 101, np.zeros(3))   # a bad update changed nothing
    with pytest.raises(DimensionError):
        cusum_path(np.zeros((2, 3)), 0, 1.0)
    with pytest.raises(ParameterError):
        cusum_path(np.full((1, 2, 3), np.nan), 0, 1.0)
    with pytest.raises(ParameterError):
        cusum_path(np.zeros((1, 2, 3)), 3, 1.0)
    with pytest.raises(ParameterError):
        cusum_arl(5.0, -1.0, 0.0)
    with pytest.raises(DimensionError):
        false_alarms_per_hour(5.0, [-1.0, -2.0], [1.0])
    with pytest.raises(ParameterError):
        design_threshold([1.0], [1.0], 0.1, h_max=50.0)   # a positive mean never gets there


def test_revolution_sums_follow_the_tacho_layout():
    ll = np.arange(2 * 11 * 2, dtype=float).reshape(2, 11, 2)
    sums = revolution_log_likelihoods(ll, 4, phase0=2)   # samples 2..9 are two revolutions
    np.testing.assert_array_equal(sums, ll[:, 2:10].reshape(2, 2, 4, 2).sum(axis=2))
    with pytest.raises(DimensionError):
        revolution_log_likelihoods(np.zeros((3, 2)), 4)


@pytest.mark.parametrize("h, mean, sd", [(3.0, -0.5, 1.0), (5.0, -1.0, 1.5), (4.0, 0.3, 1.0)])
def test_brook_evans_arl_matches_a_simulation(h, mean, sd):
    rng = np.random.default_rng(9102)
    n_runs, lengths = 4000, []
    g = np.zeros(n_runs)
    alive = np.ones(n_runs, dtype=bool)
    length = np.zeros(n_runs)
    n = 0
    while alive.any():
        n += 1
        g[alive] = np.maximum(0.0, g[alive] + rng.normal(mean, sd, alive.sum()))
        done = alive & (g >= h)
        length[done] = n
        alive &= ~done
    lengths = length
    se = lengths.std() / np.sqrt(n_runs)
    arl = cusum_arl(h, mean, sd)
    assert abs(arl - lengths.mean()) < 4 * se + 0.01 * arl
    assert cusum_arl(h, mean, sd, drift=0.5) > arl
    assert cusum_arl(h + 1.0, mean, sd) > arl


def test_threshold_design_meets_its_rate():
    means, sds = [-2.0, -3.0], [2.0, 2.5]
    h = design_threshold(means, sds, 0.1)
    assert false_alarms_per_hour(h, means, sds) <= 0.1
    assert false_alarms_per_hour(0.99 * h, means, sds) > 0.1 * 0.98
    assert design_threshold(means, sds, 0.01) > h
    # one hypothesis is one CUSUM: rate = revolutions per hour / ARL
    rate = false_alarms_per_hour(h, means[:1], sds[:1])
    assert math.isclose(rate, revolutions_per_hour() / cusum_arl(h, means[0], sds[0]))
    assert math.isclose(revolutions_per_hour(34.0), 3600 * 34 / (2 * math.pi))
    assert math.isclose(false_alarms_per_hour(h, means[:1], sds[:1], revs_per_hour=1000.0),
                        1000.0 / cusum_arl(h, means[0], sds[0]))


def test_threshold_design_of_far_separated_hypotheses_is_small_and_quick():
    """Increments ~ -300 +- 20 nats (an ideal truth's tip sensors): any h > 0 meets the rate, and
    the design returns one of the order of its resolution (it used to bisect towards 0)."""
    h = design_threshold([-300.0, -250.0], [20.0, 25.0], 0.1)
    assert 0 < h <= 2e-3
    assert false_alarms_per_hour(h, [-300.0, -250.0], [20.0, 25.0]) <= 0.1
