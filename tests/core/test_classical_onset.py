"""core/classical_onset.py: the classical detector one revolution at a time (its ratios l_j,n,
a CUSUM on them) and E41, the separability bound of the onset delay (docs/method.md 4.4)."""

import math

import numpy as np
import pytest

from hums_mmae.core import onset as onset_core
from hums_mmae.core.classical import run_features
from hums_mmae.core.classical_onset import (
    ClassicalOnsetDetector,
    arl_threshold,
    lag1_autocorrelation,
    onset_delay_bound,
    revolution_features,
    revolution_rotor_speeds,
)
from hums_mmae.core.errors import DimensionError, ParameterError

N, M, SIGMA = 32, 2, 1.0          # samples per revolution, channels, white sensor noise
PSI = 2 * np.pi * np.arange(N) / N


def _signatures(amplitude):
    """Two faults: a 1/rev cosine on channel 0 and a 2/rev sine on channel 1, the first of
    separability d' = amplitude sqrt(N / 2) / sigma per revolution (white noise: the cos
    coefficient's variance is 2 sigma^2 / N), the second half of it."""
    a = np.zeros((N, M))
    a[:, 0] = amplitude * np.cos(PSI)
    b = np.zeros((N, M))
    b[:, 1] = 0.5 * amplitude * np.sin(2 * PSI)
    return {'fault_a': a, 'fault_b': b}


def _runs(rng, runs, revs, shift=None, onset_rev=0):
    orbit = np.stack([3.0 + np.sin(PSI), -1.0 + 0.5 * np.cos(3 * PSI)], axis=1)   # (N, M)
    z = np.tile(orbit, (revs, 1))[None] + rng.normal(0.0, SIGMA, (runs, revs * N, M))
    if shift is not None:
        z[:, onset_rev * N:] += np.tile(shift, (revs - onset_rev, 1))[None]
    return z


def _fitted(rng, amplitude, runs=60, revs=5):
    det = ClassicalOnsetDetector(_signatures(amplitude), N, channels=('c0', 'c1'))
    return det.fit(_runs(rng, runs, revs), np.full((runs, revs), 34.0))


def test_features_and_rotor_speeds_per_revolution():
    rng = np.random.default_rng(4101)
    z = rng.normal(size=(3, 4 * N + 5, M))          # 4 whole revolutions, a partial one
    got = revolution_features(z, N)
    assert got.shape == (3, 4, M * 5)
    np.testing.assert_allclose(got[1, 2], run_features(z[1:2, 2 * N:3 * N], N)[0])
    # a rotor at 30 rad/s, then 32: each revolution's own first-to-last sample
    period = [2 * np.pi / 30.0, 2 * np.pi / 32.0]
    t = np.concatenate([np.arange(N) * period[0] / N,
                        period[0] + np.arange(N) * period[1] / N])[None]
    np.testing.assert_allclose(revolution_rotor_speeds(t, N), [[30.0, 32.0]])
    with pytest.raises(ParameterError):
        revolution_rotor_speeds(t[:, ::-1], N)
    with pytest.raises(DimensionError):
        revolution_rotor_speeds(t[0], N)


def test_the_ratio_is_the_gaussian_log_likelihood_ratio_of_the_known_shift():
    """On healthy revolutions l_j has mean -d'^2/2 and sd d' (d' the signature's separability),
    on damaged ones mean +d'^2/2; the detector's d' is the one the noise gives."""
    rng = np.random.default_rng(4102)
    amplitude = 1.0
    det = _fitted(rng, amplitude, runs=80)
    d_true = amplitude * math.sqrt(N / 2) / SIGMA                          # 4.0
    d = det.separability()
    assert d['fault_a'] == pytest.approx(d_true, rel=0.1)
    assert d['fault_b'] == pytest.approx(d_true / 2, rel=0.1)
    healthy = det.log_likelihood_ratios(_runs(rng, 40, 20), np.full((40, 20), 34.0))
    assert healthy.shape == (40, 20, 2)
    assert healthy[..., 0].mean() == pytest.approx(-d['fault_a'] ** 2 / 2, abs=0.5)
    assert healthy[..., 0].std() == pytest.approx(d['fault_a'], rel=0.1)
    shift = _signatures(amplitude)['fault_a']
    damaged = det.log_likelihood_ratios(_runs(rng, 40, 20, shift), np.full((40, 20), 34.0))
    assert damaged[..., 0].mean() == pytest.approx(d['fault_a'] ** 2 / 2, abs=0.5)
    # a revolution with a missing sample carries no evidence
    z = _runs(rng, 2, 3)
    z[0, N + 3, 1] = np.nan
    got = det.log_likelihood_ratios(z, np.full((2, 3), 34.0))
    assert np.all(got[0, 1] == 0.0) and np.all(got[0, [0, 2]] != 0.0)
    assert abs(lag1_autocorrelation(healthy)).max() < 0.1              # white revolutions


def test_a_synthetic_onset_is_found_with_the_bound_s_delay():
    """A step of fault_a's signature at revolution 4 (d' 4 per revolution): the CUSUM on the
    detector's l_j at E41's threshold alarms at E41's delay (the median over the runs), and the
    first fault to alarm is the true one."""
    rng = np.random.default_rng(4103)
    det = _fitted(rng, 1.0, runs=80)
    rate, rph = 0.1, 19480.0
    h = arl_threshold(rate, rph)
    d_a = det.separability()['fault_a']
    expected = onset_delay_bound(d_a, rate, rph, 1, 8)
    assert expected == 2                            # 12.2 nats at d'^2/2 = 8 a revolution
    z = _runs(rng, 200, 12, _signatures(1.0)['fault_a'], onset_rev=4)
    ratios = det.log_likelihood_ratios(z, np.full((200, 12), 34.0))
    ll = np.concatenate([np.zeros((200, 12, 1)), ratios], axis=2)
    path = onset_core.cusum_path(ll[:, 4:], 0, h)   # from the onset (no earlier evidence)
    assert np.all(path.alarm_revolution >= 0)
    assert np.median(path.alarm_revolution + 1) == expected
    assert np.mean(path.hypothesis == 0) > 0.95


def test_healthy_revolutions_keep_the_design_rate():
    """The threshold designed (core/onset.design_threshold) on the Gaussian fit of healthy l_j
    for a rate countable in the check revolutions: the alarms counted there (the CUSUM
    restarted after each) within Poisson tolerance of the design's count."""
    from hums_mmae.study.onset import cusum_alarms
    rng = np.random.default_rng(4104)
    det = _fitted(rng, 0.6, runs=80)
    speed = np.full((50, 200), 34.0)
    design = det.log_likelihood_ratios(_runs(rng, 50, 200), speed).reshape(-1, 2)
    check = det.log_likelihood_ratios(_runs(rng, 50, 200), speed)
    rph = 1000.0                      # revolutions per "hour": 10 hours of check revolutions
    means, sds = design.mean(axis=0), design.std(axis=0, ddof=1)
    h = onset_core.design_threshold(means, sds, 6.0, revs_per_hour=rph)
    predicted = onset_core.false_alarms_per_hour(h, means, sds, revs_per_hour=rph) * 10.0
    counted = cusum_alarms(check, h)
    assert predicted == pytest.approx(60.0, rel=0.01)
    assert abs(counted - predicted) < 4 * math.sqrt(predicted)


def test_e41_against_a_simulated_optimal_cusum():
    """E41 on i.i.d. Gaussian increments of the known shift (N(-+d'^2/2, d'^2) healthy /
    damaged): the threshold log(R / F) meets the rate (its healthy ARL, Brook-Evans, at least
    R / F), and the simulated CUSUM's median delay from the onset is E41's, for a step and a
    ramp (the truth at a_n of the change: mean (2 a_n - 1) d'^2/2), or one revolution after it
    for a weak fault."""
    rate, rph = 0.1, 19480.0
    h = arl_threshold(rate, rph)
    assert h == pytest.approx(math.log(194800.0))
    rng = np.random.default_rng(4105)
    for d, ramp, expected in ((11.0, 1, 1), (4.0, 1, 2), (2.0, 1, 7), (5.0, 4, 4)):
        D = d * d / 2
        assert onset_core.cusum_arl(h, -D, d) >= rph / rate
        assert onset_delay_bound(d, rate, rph, ramp, 40) == expected
        a = onset_core.ramp_fractions(ramp, 40)
        inc = (2 * a - 1) * D + rng.normal(0.0, d, (4000, 40))
        g, first = np.zeros(4000), np.full(4000, 99)
        for n in range(40):
            g = np.maximum(0.0, g + inc[:, n])
            first = np.where((g >= h) & (first == 99), n + 1, first)
        # the mean path's crossing is the simulated median or one revolution after it (the
        # noise carries a weak fault's statistic over h sooner: d' 2, 7 against 6)
        assert 0 <= expected - np.median(first) <= 1, (d, ramp, np.median(first))
        if d >= 4:
            assert np.median(first) == expected


def test_e41_limits_and_errors():
    assert onset_delay_bound(30.0, 0.1, 19480.0) == 1                 # at least 1 revolution
    assert onset_delay_bound(0.5, 0.1, 19480.0, 1, 8) is None         # beyond the run
    assert onset_delay_bound(0.5, 0.1, 19480.0) == math.ceil(2 * math.log(194800.0) / 0.25)
    assert onset_delay_bound(0.0, 0.1, 19480.0) is None               # invisible
    for bad in (dict(d_prime=-1.0), dict(d_prime=float('nan')), dict(rate_per_hour=0.0),
                dict(rate_per_hour=1e5)):
        kw = dict(d_prime=1.0, rate_per_hour=0.1, revs_per_hour=19480.0) | bad
        with pytest.raises(ParameterError):
            onset_delay_bound(**kw)
    with pytest.raises(DimensionError):
        lag1_autocorrelation(np.zeros((2, 1, 3)))
    x = np.repeat(np.arange(4.0)[:, None, None], 10, axis=1)           # flight-constant offsets
    assert lag1_autocorrelation(x)[0] == pytest.approx(0.9)      # 9 products of 10 squares
    assert lag1_autocorrelation(x + np.random.default_rng(4106).normal(0, 1e-3, x.shape),
                                within_runs=True)[0] < 0.5
