"""The classical trend's per-run severity (E43), the bound's per-flight measurement (E44) and
the innovation trend's per-run severity (E46), core/classical_trend.py, on synthetic Gaussian
features: E43 and E46 are unbiased with their stated sds, scaled to the bank's change; a
flight's estimate is the precision-weighted mean of its runs'; the bound's noise has the
Cramer-Rao sd of the flight's runs."""

import numpy as np
import pytest

from hums_mmae.core.classical import ClassicalDetector
from hums_mmae.core.classical_trend import ClassicalSeverity, InnovationSeverity, cramer_rao_measurements, flight_means
from hums_mmae.core.errors import DimensionError, ParameterError

N, M = 16, 3        # samples per revolution, channels: 3 x 5 = 15 features (H = 2)


def signatures(rng) -> dict:
    psi = 2 * np.pi * np.arange(N) / N
    a = np.stack([np.cos(psi + 0.3), 0.5 * np.sin(2 * psi), 0.2 + 0.1 * np.cos(psi)], axis=1)
    b = np.stack([0.3 * np.sin(psi), np.cos(2 * psi + 1.0), -0.1 * np.ones(N)], axis=1)
    return {'f1': 0.4 * a, 'f2': 0.25 * b + 0.05 * rng.standard_normal((N, M))}


def healthy_features(rng, n, cov_chol, mu):
    return mu + rng.standard_normal((n, mu.size)) @ cov_chol.T


@pytest.fixture(scope='module')
def fitted():
    rng = np.random.default_rng(431)
    det = ClassicalDetector(signatures(rng), N, shrinkage=0.0)
    p = det.n_features
    mixing = np.eye(p) + 0.3 * rng.standard_normal((p, p)) / np.sqrt(p)
    chol = np.linalg.cholesky(0.04 * mixing @ mixing.T)
    mu = rng.standard_normal(p)
    # many healthy runs: C_s the features' covariance (the test is E43's, not C's estimate)
    det.fit_features(healthy_features(rng, 20000, chol, mu))
    return det, chol, mu


def test_e43_is_unbiased_with_its_stated_sd(fitted):
    det, chol, mu = fitted
    rng = np.random.default_rng(432)
    sev = ClassicalSeverity(det, {'f1': 0.2, 'f2': 0.5})
    n = 20000
    for j, (name, true_change) in enumerate([('f1', 0.13), ('f2', 0.8)]):
        shift = (true_change / sev.bank_changes[name]) * det.signatures[j]
        runs = healthy_features(rng, n, chol, mu + shift)
        est, sd = sev.run_estimates(runs)
        assert est.shape == (n, 2) and sd.shape == (2,)
        # E43's stated sd: c_j / d'_j, the measured scatter within 3 % (n = 20000: se 0.5 %)
        assert sd[j] == pytest.approx(sev.bank_changes[name] / det.separability()[name])
        assert np.std(est[:, j]) == pytest.approx(sd[j], rel=0.03)
        # unbiased: the mean within 4 standard errors of the true change
        assert abs(np.mean(est[:, j]) - true_change) < 4 * sd[j] / np.sqrt(n)
    # a healthy run's amplitudes centre on 0 for every fault
    est, sd = sev.run_estimates(healthy_features(rng, n, chol, mu))
    assert np.all(np.abs(est.mean(axis=0)) < 4 * sd / np.sqrt(n))


def test_e43_fisher_and_mean_estimate(fitted):
    det = fitted[0]
    sev = ClassicalSeverity(det, {'f1': 0.2, 'f2': 0.5})
    d = det.separability()
    fisher = sev.fisher_per_run()
    assert fisher['f1'] == pytest.approx((d['f1'] / 0.2) ** 2)
    assert fisher['f2'] == pytest.approx((d['f2'] / 0.5) ** 2)
    # the mean of E43 for features shifted by twice f1's signature: twice f1's bank change;
    # a shift along another direction moves f1's estimate by its projection only
    got = sev.mean_estimate(np.stack([2.0 * det.signatures[0], det.signatures[1]]))
    assert got[0, 0] == pytest.approx(0.4)
    assert got[1, 1] == pytest.approx(0.5)
    # the mean is linear in the shift (what signature_linearity reads a bias from)
    assert sev.mean_estimate(0.5 * det.signatures[0] + 0.5 * det.signatures[1])[0] == \
        pytest.approx(0.5 * got[0] / 2 + 0.5 * got[1])


def test_fit_features_is_fit(fitted):
    rng = np.random.default_rng(433)
    sig = signatures(np.random.default_rng(431))
    z = rng.standard_normal((40, 5 * N, M)) * 0.1 + np.tile(sig['f1'], (5, 1))[None]
    speed = rng.standard_normal((40, 1)) * 1e-3
    a = ClassicalDetector(sig, N).fit(z, speed)
    b = ClassicalDetector(sig, N).fit_features(a.features(z), speed)
    assert a.separability() == pytest.approx(b.separability())
    assert a.threshold == b.threshold
    runs = a.features(z[:5])
    np.testing.assert_allclose(a.signature_amplitudes(runs, speed[:5])[0],
                               b.signature_amplitudes(runs, speed[:5])[0])
    with pytest.raises(DimensionError, match=r'\(runs, 15\)'):
        b.fit_features(np.zeros((40, 14)))
    with pytest.raises(ParameterError, match='finite'):
        b.fit_features(np.full((40, 15), np.nan))


def test_flight_means_weighted():
    m, s = flight_means([1.0, 3.0, 2.0, 2.0], [1.0, 2.0, 1.0, 1.0], 2)
    # weights 1 and 1/4: (1 + 3/4) / 1.25 = 1.4, sd 1 / sqrt(1.25)
    assert m == pytest.approx([1.4, 2.0])
    assert s == pytest.approx([1 / np.sqrt(1.25), 1 / np.sqrt(2.0)])
    with pytest.raises(DimensionError, match='whole flights of 2'):
        flight_means([1.0, 2.0, 3.0], 1.0, 2)
    with pytest.raises(ParameterError, match='> 0'):
        flight_means([1.0, 2.0], 0.0, 2)


def test_e44_noise_has_the_cramer_rao_sd():
    rng = np.random.default_rng(441)
    k, info = 2, 49.0                          # a run's information: sd 1/7 a run
    changes = np.repeat(np.linspace(0.0, 1.0, 20000), k) * (1 + 0.25 * rng.uniform(-1, 1, 40000))
    meas, sd = cramer_rao_measurements(changes, info, k, rng)
    truth = changes.reshape(-1, k).mean(axis=1)
    assert sd == pytest.approx(np.full(20000, 1.0 / np.sqrt(k * info)))
    err = meas - truth
    assert np.std(err) == pytest.approx(1.0 / np.sqrt(k * info), rel=0.03)
    assert abs(np.mean(err)) < 4 * sd[0] / np.sqrt(err.size)
    with pytest.raises(ParameterError, match='Fisher'):
        cramer_rao_measurements(changes, 0.0, k, rng)


def test_classical_severity_refuses_missing_or_bad_changes(fitted):
    with pytest.raises(ParameterError, match='no bank change for f2'):
        ClassicalSeverity(fitted[0], {'f1': 0.2})
    with pytest.raises(ParameterError, match='must be > 0'):
        ClassicalSeverity(fitted[0], {'f1': 0.2, 'f2': 0.0})


# E46: E43's GLS amplitude on E36's innovation features, with E37's mu and shrunk covariance
P46 = 15                                     # 3 channels x harmonics 0..2, as E36's with H = 2


@pytest.fixture(scope='module')
def innovation_runs():
    rng = np.random.default_rng(461)
    mixing = np.eye(P46) + 0.4 * rng.standard_normal((P46, P46)) / np.sqrt(P46)
    scales = np.linspace(0.5, 2.0, P46)                  # features of unequal spread
    chol = np.linalg.cholesky(np.diag(scales) @ (0.05 * mixing @ mixing.T) @ np.diag(scales))
    mu = rng.standard_normal(P46)
    signatures = np.stack([0.3 * np.cos(np.arange(P46)), 0.2 * np.sin(0.7 * np.arange(P46))])
    return rng, chol, mu, signatures


def test_e46_is_unbiased_with_its_stated_sd(innovation_runs):
    rng, chol, mu, signatures = innovation_runs
    # many healthy runs: C_s the features' covariance (the test is E46's, not C's estimate)
    sev = InnovationSeverity.learn(healthy_features(rng, 20000, chol, mu), signatures,
                                   ('f1', 'f2'), {'f1': 0.2, 'f2': 0.5})
    white = np.linalg.solve(chol, signatures.T).T        # d'_j = |chol^-1 s_j|
    d = np.sqrt(np.sum(white ** 2, axis=1))
    assert [sev.separability['f1'], sev.separability['f2']] == pytest.approx(d, rel=0.02)
    assert sev.fisher_per_run()['f1'] == pytest.approx((sev.separability['f1'] / 0.2) ** 2)
    n = 20000
    for j, (name, true_change) in enumerate([('f1', 0.13), ('f2', 0.8)]):
        shift = (true_change / sev.bank_changes[name]) * signatures[j]
        est, sd = sev.run_estimates(healthy_features(rng, n, chol, mu + shift))
        assert est.shape == (n, 2) and sd.shape == (2,)
        # E46's stated sd: c_j / d'_j, the measured scatter within 3 % (n = 20000: se 0.5 %)
        assert sd[j] == pytest.approx(sev.bank_changes[name] / sev.separability[name])
        assert np.std(est[:, j]) == pytest.approx(sd[j], rel=0.03)
        assert abs(np.mean(est[:, j]) - true_change) < 4 * sd[j] / np.sqrt(n)
    est, sd = sev.run_estimates(healthy_features(rng, n, chol, mu))
    assert np.all(np.abs(est.mean(axis=0)) < 4 * sd / np.sqrt(n))


def test_e46_from_e37_and_refusals(innovation_runs):
    from hums_mmae.core.innovation_decision import InnovationTSADecision, _projections, _shrunk_fit
    rng, chol, mu, signatures = innovation_runs
    healthy = healthy_features(rng, 30, chol, mu)        # a calibration's 30 runs: shrunk
    sev = InnovationSeverity.learn(np.vstack([healthy, np.full(P46, np.nan)]), signatures,
                                   ('f1', 'f2'), {'f1': 0.2, 'f2': 0.5})   # the NaN run left out
    m, s, c, lam = _shrunk_fit(healthy)
    assert 0.0 < lam < 1.0
    learnt = InnovationTSADecision(None, signatures, m, s, c, lam, 0.0, 2, 16)
    again = InnovationSeverity.from_decision(learnt, ('f1', 'f2'), {'f1': 0.2, 'f2': 0.5})
    # E46 is E37's projection T_j rescaled: c_j T_j / d'_j, and E36's d'
    runs = np.vstack([healthy_features(rng, 4, chol, mu + signatures[0]), np.full(P46, np.nan)])
    est, sd = sev.run_estimates(runs)
    proj = _projections(runs[:4], signatures, m, s, c)
    np.testing.assert_allclose(est[:4], proj * sd)       # c_j T_j / d'_j, sd = c_j / d'_j
    np.testing.assert_allclose(est[:4], again.run_estimates(runs)[0][:4])
    assert np.all(np.isnan(est[4]))                      # a run whose average misses a phase
    assert [sev.separability[f] for f in ('f1', 'f2')] == pytest.approx(learnt.separability)
    with pytest.raises(ParameterError, match='no bank change for f2'):
        InnovationSeverity.learn(healthy, signatures, ('f1', 'f2'), {'f1': 0.2})
    with pytest.raises(ParameterError, match='must be > 0'):
        InnovationSeverity.learn(healthy, signatures, ('f1', 'f2'), {'f1': 0.2, 'f2': -1.0})
    with pytest.raises(ParameterError, match='at least 3'):
        InnovationSeverity.learn(healthy[:2], signatures, ('f1', 'f2'), {'f1': 0.2, 'f2': 0.5})
    with pytest.raises(DimensionError, match='signatures'):
        InnovationSeverity.learn(healthy, signatures[:, :10], ('f1', 'f2'),
                                 {'f1': 0.2, 'f2': 0.5})
    with pytest.raises(DimensionError, match='learnt on 15'):
        sev.run_estimates(np.zeros((2, 14)))
    with pytest.raises(ParameterError, match='signature is zero'):
        InnovationSeverity.learn(healthy, np.zeros_like(signatures), ('f1', 'f2'),
                                 {'f1': 0.2, 'f2': 0.5})
