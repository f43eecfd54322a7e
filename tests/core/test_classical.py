"""The classical HUMS detector (core/classical.py) on synthetic tacho-locked periodic data with
known signatures and a known, correlated disturbance covariance: the projection is the
least-squares harmonic fit, the thresholds reach the design p_FA within binomial error, a fault
with a large d' is detected and identified, the free-amplitude rule survives a severity the
fixed one does not, a known regressor is taken out, and bad input is refused by name."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hums_mmae.core import classical as CL
from hums_mmae.core.calibration import project_harmonics
from hums_mmae.core.errors import DimensionError, NotPositiveDefiniteError, ParameterError

N, M, REVS, H = 16, 3, 5, 2
NOISE_SD = 0.5              # white sensor noise per sample
P = M * (2 * H + 1)


def smooth_pattern(rng, harmonics=H, scale=1.0):
    """A random (N, M) periodic signal on harmonics 0..harmonics."""
    return scale * CL.harmonic_basis(N, harmonics) @ rng.standard_normal((2 * harmonics + 1, M))


class Aircraft:
    """Healthy periodic output, two between-run disturbance patterns (correlated features), an
    optional speed pattern (a known regressor) and white sensor noise."""

    def __init__(self, rng, speed_gain=0.0):
        self.y0 = smooth_pattern(rng, 4, 3.0)
        self.patterns = np.stack([smooth_pattern(rng) for _ in range(2)])
        self.amp_sd = np.array([0.4, 0.25])
        self.speed_pattern = smooth_pattern(rng) * speed_gain
        self.speed_sd = 1.0

    def runs(self, rng, k, signature=None, speed=None):
        a = rng.standard_normal((k, 2)) * self.amp_sd
        speed = rng.standard_normal(k) * self.speed_sd if speed is None else speed
        periodic = (self.y0 + np.einsum('kq,qnm->knm', a, self.patterns)
                    + speed[:, None, None] * self.speed_pattern)
        if signature is not None:
            periodic = periodic + signature
        z = np.tile(periodic, (1, REVS, 1)) + NOISE_SD * rng.standard_normal((k, REVS * N, M))
        return z, speed[:, None]

    def feature_covariance(self, with_speed=True):
        """The exact covariance of a run's features (the regressor left in when with_speed)."""
        coef = lambda y: CL.harmonic_coefficients(y, H).ravel()
        cov = sum(sd ** 2 * np.outer(coef(p), coef(p)) for sd, p in zip(self.amp_sd, self.patterns))
        if with_speed:
            cov = cov + self.speed_sd ** 2 * np.outer(coef(self.speed_pattern), coef(self.speed_pattern))
        # TSA noise of a phase: NOISE_SD^2 / REVS; mean: / N; cos, sin: 2 / N
        white = np.tile(np.r_[1.0, np.full(2 * H, 2.0)], M) * NOISE_SD ** 2 / (REVS * N)
        return cov + np.diag(white)


def signatures(rng, scales=(1.0, 1.0)):
    return {f'fault{j + 1}': smooth_pattern(rng, H, s) for j, s in enumerate(scales)}


def detector(sigs, **kw):
    kw.setdefault('harmonics', H)
    return CL.ClassicalDetector(sigs, N, channels=('a', 'b', 'c'), **kw)


# ------------------------------------------------------------------------------- projection
@settings(max_examples=40, deadline=None, database=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.sampled_from([5, 8, 16, 33, 128]),
       h=st.integers(0, 6), m=st.integers(1, 4))
def test_harmonic_coefficients_are_the_least_squares_fit(seed, n, h, m):
    h = min(h, (n - 1) // 2)
    y = np.random.default_rng(seed).standard_normal((n, m)) * 10.0 ** np.random.default_rng(seed).uniform(-3, 3)
    basis = CL.harmonic_basis(n, h)
    direct = np.linalg.lstsq(basis, y, rcond=None)[0].T                  # (m, 2h+1)
    coef = CL.harmonic_coefficients(y, h)
    scale = np.abs(y).max()
    np.testing.assert_allclose(coef, direct, atol=1e-12 * scale * n)
    # the signal the coefficients represent is the calibration's projection on 0..H
    np.testing.assert_allclose(basis @ coef.T, project_harmonics(y, h), atol=1e-12 * scale * n)


def test_features_average_the_window_of_last_revolutions(rng):
    z = rng.standard_normal((4, REVS * N, M))
    for w in (1, 3, None):
        f = CL.run_features(z, N, H, w)
        last = REVS if w is None else w
        tsa = z[:, (REVS - last) * N:].reshape(4, last, N, M).mean(axis=1)
        np.testing.assert_allclose(f, CL.harmonic_coefficients(tsa, H).reshape(4, -1), atol=1e-12)
    # a partial revolution at the end is left out; the window counts whole revolutions only
    np.testing.assert_allclose(CL.run_features(np.concatenate([z, z[:, :5]], axis=1), N, H),
                               CL.run_features(z, N, H), atol=1e-12)
    # a pure 2/rev cosine of amplitude 3 on channel 1 is exactly that feature
    psi = 2 * np.pi * np.arange(REVS * N) / N
    z2 = np.zeros((1, REVS * N, M))
    z2[0, :, 1] = 3.0 * np.cos(2 * psi) + 0.5
    f2 = CL.run_features(z2, N, H).reshape(M, 2 * H + 1)
    expected = np.zeros((M, 2 * H + 1))
    expected[1, 0], expected[1, 3] = 0.5, 3.0
    np.testing.assert_allclose(f2, expected, atol=1e-12)


def test_mean_rotor_speed_from_tacho_pulses():
    omega = np.array([34.0, 33.5])
    pulses = np.arange(5)[None, :] * 2 * np.pi / omega[:, None] + 0.01
    np.testing.assert_allclose(CL.mean_rotor_speed(pulses), omega, rtol=1e-12)
    with pytest.raises(ParameterError):
        CL.mean_rotor_speed(pulses[:, ::-1])


# ------------------------------------------------------------------------------ false alarms
def _binomial_band(p, n, k=4.0):
    return k * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize('shrinkage', [0.0, 'auto'])
def test_chi_square_threshold_reaches_the_design_p_fa_with_many_training_runs(rng, shrinkage):
    air = Aircraft(rng)
    det = detector(signatures(rng), p_fa=0.05, shrinkage=shrinkage).fit(air.runs(rng, 4000)[0])
    n_test = 4000
    p_fa = det.decide(air.runs(rng, n_test)[0]).detected.mean()
    # 4000 training runs for 15 features: the estimation error of mu, C adds ~0.5 % to E[d^2]
    assert abs(p_fa - 0.05) <= _binomial_band(0.05, n_test) + 0.005
    assert det.threshold == pytest.approx(24.9958, rel=1e-4)     # chi2(15) upper 5 %


def test_few_training_runs_chi_square_misses_the_design_but_empirical_thresholds_hold(rng):
    """K = 30 runs for 15 features: without shrinkage d^2 of a new run is far heavier-tailed than
    chi2(15) (the estimation error of C); with it, the shrinkage inflates the small-variance
    directions of these low-rank disturbances and p_FA falls below the design. A held-out
    quantile measures the law instead."""
    air = Aircraft(rng)
    sigs = signatures(rng)
    train = air.runs(rng, 30)[0]
    fresh = air.runs(rng, 4000)[0]
    assert detector(sigs, p_fa=0.05, shrinkage=0.0).fit(train).decide(fresh).detected.mean() > 0.3
    assert detector(sigs, p_fa=0.05).fit(train).decide(fresh).detected.mean() < 0.03
    held = detector(sigs, p_fa=0.05).fit(train)
    held.calibrate_threshold(air.runs(rng, 399)[0])
    assert held.threshold_rule == 'held_out'
    # conformal: P(exceed) <= p_FA on average; one threshold of 399 runs scatters by ~0.011
    assert abs(held.decide(fresh).detected.mean() - 0.05) <= 0.035


def test_leave_one_out_threshold_reaches_the_design_p_fa(rng):
    air = Aircraft(rng)
    sigs = signatures(rng)
    det = detector(sigs, p_fa=0.1).fit(air.runs(rng, 300)[0], threshold='leave_one_out')
    assert det.threshold_rule == 'leave_one_out'
    p_fa = det.decide(air.runs(rng, 4000)[0]).detected.mean()
    assert abs(p_fa - 0.1) <= 0.05     # one threshold from 300 runs: sd ~0.017, plus binomial
    # the chi-square threshold of the same fit is a different number
    chi2 = detector(sigs, p_fa=0.1).fit(air.runs(rng, 300)[0]).threshold
    assert abs(det.threshold - chi2) > 0.5


# --------------------------------------------------------------------- detection, identification
def test_large_separability_fault_is_detected_and_identified(rng):
    air = Aircraft(rng)
    sigs = signatures(rng, (0.6, 0.6))
    det = detector(sigs).fit(air.runs(rng, 2000)[0])
    true_cov = air.feature_covariance()
    for j, (name, sig) in enumerate(sigs.items(), start=1):
        s = CL.harmonic_coefficients(sig, H).ravel()
        d_true = np.sqrt(s @ np.linalg.solve(true_cov, s))
        assert det.separability()[name] == pytest.approx(d_true, rel=0.1)
        assert d_true > 8.0
        dec = det.decide(air.runs(rng, 500, signature=sig)[0])
        assert dec.detected.mean() > 0.98
        assert np.mean(dec.identified == j) > 0.97
        assert dec.distances.shape == (500, 3) and np.allclose(dec.distances[:, 0], dec.d2)
        assert np.median(dec.amplitudes[:, j]) == pytest.approx(1.0, abs=0.1)
    healthy = det.decide(air.runs(rng, 500)[0])
    assert np.all(healthy.identified[~healthy.detected] == 0)


def test_free_amplitude_identifies_a_fault_beyond_its_modelled_severity(rng):
    """fault2's signature is 2.5 fault1's plus a little of another direction: a fault1 at 2.5x
    its modelled severity is nearest fault2's fixed signature, but keeps fault1's direction."""
    air = Aircraft(rng)
    s1 = smooth_pattern(rng, H, 0.5)
    other = smooth_pattern(rng, H, 0.5)
    sigs = {'fault1': s1, 'fault2': 2.5 * s1 + 0.35 * other}
    train = air.runs(rng, 2000)[0]
    test = air.runs(rng, 400, signature=2.5 * s1)[0]
    glrt = detector(sigs, identification='glrt').fit(train).decide(test)
    fixed = detector(sigs, identification='fixed').fit(train).decide(test)
    assert glrt.detected.mean() > 0.98 and fixed.detected.mean() > 0.98
    assert np.mean(glrt.identified == 1) > 0.9
    assert np.mean(fixed.identified == 2) > 0.9
    assert np.median(glrt.amplitudes[:, 1]) == pytest.approx(2.5, rel=0.1)
    # at its modelled severity the fixed rule is right too
    assert np.mean(detector(sigs, identification='fixed').fit(train).decide(
        air.runs(rng, 400, signature=s1)[0]).identified == 1) > 0.9


def test_known_regressor_is_taken_out(rng):
    air = Aircraft(rng, speed_gain=1.5)
    # fault1 looks partly like a speed change (a thrust-like fault), fault2 does not
    sigs = {'fault1': 0.1 * air.speed_pattern + smooth_pattern(rng, H, 0.05),
            'fault2': smooth_pattern(rng, H, 0.3)}
    train, speed = air.runs(rng, 1000)
    plain = detector(sigs, shrinkage=0.0).fit(train)
    with_speed = detector(sigs, shrinkage=0.0).fit(train, speed)
    b_true = CL.harmonic_coefficients(air.speed_pattern, H).ravel()
    assert np.linalg.norm(with_speed._stats['b'][0] - b_true) < 0.05 * np.linalg.norm(b_true)
    # the speed's share of the disturbance is gone: each fault stands out as much as the
    # covariance without it says, more than with it
    for name, sig in sigs.items():
        s = CL.harmonic_coefficients(sig, H).ravel()
        d_with, d_without = (np.sqrt(s @ np.linalg.solve(air.feature_covariance(with_speed=w), s))
                             for w in (True, False))
        assert d_without > (2.0 if name == 'fault1' else 1.0) * d_with
        assert with_speed.separability()[name] == pytest.approx(d_without, rel=0.08)
        assert plain.separability()[name] == pytest.approx(d_with, rel=0.08)
    # a run flown at an unusual speed is no alarm when its speed is known
    fast, fast_speed = air.runs(rng, 400, speed=np.full(400, 6.0))
    assert with_speed.decide(fast, fast_speed).detected.mean() < 0.1
    assert plain.decide(fast).detected.mean() > 0.8
    # a regressor that does not vary (the ideal truth's speed) is dropped: the plain fit
    const = detector(sigs, shrinkage=0.0).fit(train, np.full((1000, 1), 34.0))
    assert const.regressors_used.size == 0
    np.testing.assert_allclose(const.decide(fast, fast_speed).d2, plain.decide(fast).d2, rtol=1e-10)


def test_auto_shrinkage_grows_as_training_runs_get_few(rng):
    air = Aircraft(rng)
    sigs = signatures(rng)
    lam = [detector(sigs).fit(air.runs(rng, k)[0])._stats['shrinkage'] for k in (20, 200, 4000)]
    assert lam[0] > lam[1] > lam[2]
    assert 0.0 < lam[2] < 0.02


def test_covariance_is_invertible_with_fewer_runs_than_features(rng):
    air = Aircraft(rng)
    det = detector(signatures(rng)).fit(air.runs(rng, 8)[0])        # 8 runs, 15 features
    assert det.summary()['degrees_of_freedom'] == 7
    assert np.all(np.isfinite(det.decide(air.runs(rng, 5)[0]).d2))
    with pytest.raises(NotPositiveDefiniteError):
        detector(signatures(rng), shrinkage=0.0).fit(air.runs(rng, 8)[0])


# ------------------------------------------------------------------------------- validation
def test_incomplete_runs_are_dropped_from_the_fit_and_refused_for_a_decision(rng):
    air = Aircraft(rng)
    sigs = signatures(rng)
    z = air.runs(rng, 40)[0]
    z[3, 10, 1] = np.nan
    z[7, -1, 0] = np.nan
    det = detector(sigs).fit(z)
    assert det.n_incomplete_dropped == 2 and det.n_runs_fit == 38
    np.testing.assert_allclose(det._stats['mu'], detector(sigs).fit(np.delete(z, [3, 7], 0))._stats['mu'])
    # a NaN before the window does not count
    assert CL.complete_runs(z, N, window_revs=1).tolist().count(False) == 1
    with pytest.raises(CL.ClassicalDetectorError, match='missing'):
        det.decide(z[:8])
    with pytest.raises(CL.ClassicalDetectorError, match='at least'):
        detector(sigs).fit(np.full((5, REVS * N, M), np.nan))


def test_bad_input_is_refused_by_name(rng):
    air = Aircraft(rng)
    sigs = signatures(rng)
    z, speed = air.runs(rng, 30)
    with pytest.raises(DimensionError):
        detector({'f': np.zeros((N + 1, M))})
    with pytest.raises(DimensionError):
        detector(sigs).fit(z[:, :, :2])
    with pytest.raises(DimensionError):
        detector(sigs).fit(z, speed[:10])
    with pytest.raises(ParameterError):
        detector(sigs, p_fa=1.5)
    with pytest.raises(ParameterError):
        detector(sigs, harmonics=8)                  # N/2: the basis is no longer orthogonal
    with pytest.raises(ParameterError):
        detector(sigs, identification='nearest')
    with pytest.raises(ParameterError):
        detector(sigs).fit(z, threshold='magic')
    with pytest.raises(ParameterError):
        detector(sigs, window_revs=REVS + 1).fit(z)
    with pytest.raises(CL.ClassicalDetectorError, match='not fitted'):
        detector(sigs).decide(z)
    det = detector(sigs).fit(z, speed)
    with pytest.raises(DimensionError, match='regressors'):
        det.decide(z)
    with pytest.raises(CL.ClassicalDetectorError, match='at least 19'):
        det.calibrate_threshold(z[:10], speed[:10])
    flat = z.copy()
    flat[:, :, 2] = 1.0                              # a channel without healthy spread
    with pytest.raises(NotPositiveDefiniteError, match='c:mean'):
        detector(sigs).fit(flat)
