"""E36, E37 (core/innovation_decision.py) on synthetic innovations: a run-constant periodic
misfit of the healthy runs (the flight condition's, case 10) and coloured noise must not
inflate the design p_FA, and a fault whose bank ratio that misfit buries must be found."""

import numpy as np
import pytest

from hums_mmae.core.decisions import EvidenceDecision
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.innovation_decision import (
    InnovationTSADecision,
    conformal_threshold,
    innovation_features,
    innovation_signatures,
    realized_pfa_cdf,
    realized_pfa_interval,
)

N, REVS, M = 16, 20, 3
PSI = 2.0 * np.pi * np.arange(N) / N
MISFIT = np.zeros((N, M))
MISFIT[:, 0] = np.cos(PSI)                  # the healthy runs' offset direction (1/rev, ch 0)
SIGNATURES = np.zeros((2, N, M))            # the faults' periodic means in the innovations
SIGNATURES[0, :, 0] = 0.5 * np.cos(PSI)     # fault 1: along the misfit ...
SIGNATURES[0, :, 1] = 1.0 * np.cos(2 * PSI)  # ... and off it (2/rev, ch 1)
SIGNATURES[1, :, 1] = -0.5 * np.cos(2 * PSI)
SIGNATURES[1, :, 2] = 0.8 * np.sin(PSI)
MISFIT_SD = 2.0                             # per run, in the innovations' units
AR_PHI, AR_SD = 0.8, 0.5                    # the coloured (non-periodic) part


def runs(rng, n, fault=None):
    """(log_lik (n, samples, 3), innovations (n, samples, M), phase): each hypothesis j a
    periodic mean s_j in the baseline's whitened innovations, ln f_j = -|nu - s_j|^2 / 2."""
    samples = REVS * N
    phase = np.arange(samples) % N
    nu = rng.standard_normal((n, samples, M))
    ar = np.zeros((n, M))
    e = AR_SD * rng.standard_normal((n, samples, M))
    for t in range(samples):
        ar = AR_PHI * ar + e[:, t]
        nu[:, t] += ar
    nu += MISFIT_SD * rng.standard_normal(n)[:, None, None] * MISFIT[phase][None]
    if fault is not None:
        nu += SIGNATURES[fault][phase][None]
    means = np.concatenate([np.zeros((1, N, M)), SIGNATURES])            # (3, N, M)
    log_lik = -0.5 * np.sum((nu[:, :, None, :] - means[:, phase].transpose(1, 0, 2)[None]) ** 2,
                            axis=-1)
    return log_lik, nu, phase


def feature_signatures():
    """(2, M (2H + 1)) s_j: the features of each fault's mean shift of the innovations."""
    phase = np.arange(REVS * N) % N
    return innovation_features(SIGNATURES[:, phase], phase, N)


@pytest.fixture(scope='module')
def learnt():
    rng = np.random.default_rng(3601)
    log_lik, nu, phase = runs(rng, 30)
    return InnovationTSADecision.learn(log_lik, nu, phase, N, feature_signatures(), 0.05)


def test_correlated_healthy_misfit_does_not_inflate_p_fa(learnt):
    rng = np.random.default_rng(3602)
    log_lik, nu, phase = runs(rng, 400)
    # the premise: the misfit dominates fault 1's summed ratio (its healthy spread many times
    # the one of the samples' noise alone)
    ratio = log_lik.sum(axis=1)[:, 1] - log_lik.sum(axis=1)[:, 0]
    noise_only = np.sqrt(np.sum(SIGNATURES[0] ** 2) * REVS)   # white part of sum s_1 . nu
    assert ratio.std() > 5 * noise_only
    p_fa = np.mean(learnt.decide(log_lik, nu, phase) != 0)
    assert p_fa <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 400)


def test_shift_buried_in_the_ratio_is_found(learnt):
    rng = np.random.default_rng(3603)
    log_lik, nu, phase = runs(rng, 200, fault=0)
    p_i = np.mean(learnt.decide(log_lik, nu, phase) == 1)
    e31 = np.mean(learnt.evidence.decide_sums(log_lik.sum(axis=1)) == 1)
    assert p_i >= 0.9 and e31 <= 0.6     # E31's standardised ratio misses most of them
    log_lik, nu, phase = runs(rng, 200, fault=1)
    assert np.mean(learnt.decide(log_lik, nu, phase) == 2) >= 0.9


def test_round_trip_and_rejected_samples(learnt):
    again = InnovationTSADecision.from_dict(learnt.to_dict())
    rng = np.random.default_rng(3604)
    log_lik, nu, phase = runs(rng, 20, fault=0)
    np.testing.assert_array_equal(again.decide(log_lik, nu, phase),
                                  learnt.decide(log_lik, nu, phase))
    used = np.ones(nu.shape[:2], bool)
    used[0, 5::N] = False                    # run 0 never sees phase 5: E31 decides it
    got = learnt.decide(log_lik, nu, phase, used)
    assert np.isnan(learnt.projections(nu, phase, used)[0]).all()
    assert got[0] == learnt.evidence.decide_sums(
        np.where(used[..., None], log_lik, 0).sum(axis=1))[0]
    used[1, 100:110] = False                 # a gap that every phase survives: still E37's
    assert np.isfinite(learnt.projections(nu, phase, used)[1]).all()


def test_conformal_threshold_puts_the_expected_p_fa_at_the_design():
    """E47: with K = 30 held-out healthy scores the integer rank ceil(0.95 x 31) = 30 is their
    largest, an expected p_FA of 1 / 31; the interpolated rank 29.45 puts it at 0.05 for uniform
    scores exactly (E[U_(r)] = r / (K + 1)) and near it for smooth ones, never above."""
    rng = np.random.default_rng(4701)
    u = rng.random((20000, 30))
    thr = np.array([conformal_threshold(row, 0.05) for row in u])
    assert abs(np.mean(1.0 - thr) - 0.05) < 0.002
    from scipy.stats import norm
    z = rng.standard_normal((20000, 30))
    p_fa = np.mean(norm.sf([conformal_threshold(row, 0.05) for row in z]))
    old = np.mean(norm.sf(np.sort(z, axis=1)[:, 29]))
    assert 0.040 < p_fa < 0.052 and abs(old - 1 / 31) < 0.003
    # an integer rank (K = 19 and 39 at 0.05) is that order statistic itself, as before
    for k in (19, 39):
        row = rng.standard_normal(k)
        assert conformal_threshold(row, 0.05) == np.sort(row)[k - 1 if k == 19 else 37]
    with pytest.raises(ParameterError, match='cannot set a threshold'):
        conformal_threshold(rng.standard_normal(10), 0.05)
    with pytest.raises(ParameterError, match='finite'):
        conformal_threshold([1.0, np.nan, 2.0], 0.05)


def test_realized_pfa_of_one_calibration_follows_e48():
    """E48: one calibration's realized p_FA q = 1 - F(c_LOO) over 20 000 calibrations of K
    uniform scores (E47's threshold, exactly E48's case) has E48's distribution; smooth
    (Gaussian) scores come close; an integer rank is the order statistic's Beta."""
    from scipy.stats import beta, norm
    rng = np.random.default_rng(4801)
    for k_runs in (30, 60):
        u = rng.random((20000, k_runs))
        q = 1.0 - np.array([conformal_threshold(row, 0.05) for row in u])
        for x in (0.01, 0.03, 0.05, 0.08, 0.12):
            assert abs(np.mean(q <= x) - realized_pfa_cdf(x, k_runs, 0.05)) < 0.012
        low, high = realized_pfa_interval(k_runs, 0.05)
        assert abs(np.mean((q >= low) & (q <= high)) - 0.90) < 0.01
        z = rng.standard_normal((20000, k_runs))
        qz = norm.sf([conformal_threshold(row, 0.05) for row in z])
        assert abs(np.mean((qz >= low) & (qz <= high)) - 0.90) < 0.03
    # K = 30 at 0.05: 0.009-0.118 (the docs' figures); K = 100 narrows it to 0.020-0.090;
    # K = 19 (rank 19, an integer) is Beta(1, 19)
    assert realized_pfa_interval(30, 0.05) == pytest.approx((0.0089, 0.1183), abs=5e-4)
    assert realized_pfa_interval(100, 0.05) == pytest.approx((0.0204, 0.0897), abs=5e-4)
    assert realized_pfa_interval(19, 0.05) == pytest.approx(
        (beta(1, 19).ppf(0.05), beta(1, 19).ppf(0.95)), abs=1e-6)
    with pytest.raises(ParameterError, match='cannot set a threshold'):
        realized_pfa_cdf(0.05, 10, 0.05)
    with pytest.raises(ParameterError, match='level'):
        realized_pfa_interval(30, 0.05, level=1.0)


def test_the_decision_reports_its_calibrations_spread(learnt):
    """The learnt decision keeps its K; its E48 interval round-trips; a decision stored before
    E48 (no K) has none rather than a made-up one."""
    k_runs = learnt.calibration_runs
    assert k_runs is not None and k_runs >= 19
    doc = learnt.to_dict()
    assert doc['realized_p_fa_90'] == pytest.approx(list(realized_pfa_interval(k_runs, 0.05)))
    assert InnovationTSADecision.from_dict(doc).realized_p_fa_interval() == pytest.approx(
        realized_pfa_interval(k_runs, 0.05))
    old = {key: v for key, v in doc.items() if key not in ('calibration_runs', 'realized_p_fa_90')}
    assert InnovationTSADecision.from_dict(old).realized_p_fa_interval() is None


def test_features_are_the_tsa_harmonics():
    rng = np.random.default_rng(3605)
    nu = np.tile(0.3 + 0.7 * np.cos(PSI)[:, None] - 0.2 * np.sin(2 * PSI)[:, None], (REVS, M))
    nu = nu[None] + 1e-12 * rng.standard_normal((1, REVS * N, M))
    f = innovation_features(nu, np.arange(REVS * N) % N, N, 2).reshape(M, 5)
    np.testing.assert_allclose(f, np.tile([0.3, 0.7, 0.0, 0.0, -0.2], (M, 1)), atol=1e-9)


def test_bad_inputs_are_named_errors():
    rng = np.random.default_rng(3606)
    log_lik, nu, phase = runs(rng, 10)
    with pytest.raises(ParameterError, match='at least 19'):
        InnovationTSADecision.learn(log_lik, nu, phase, N, feature_signatures(), 0.05)
    with pytest.raises(ParameterError, match='tacho-aligned'):
        innovation_features(nu, (phase + 3) % N * 0, N)
    with pytest.raises(ParameterError, match='E37'):
        InnovationTSADecision.from_dict(EvidenceDecision.learn(log_lik).to_dict())


class _MeanBank:
    """A stand-in for core.bank.FilterBank whose baseline predicts its own y*_0 and nothing
    else (innovation = z - y*_0): innovation_signatures' plumbing without a Kalman filter."""

    inputs = ()

    def __init__(self, y0):
        self.models = [type('Model', (), {'y0': y})() for y in y0]

    def run(self, z, store_residuals, u, u_history):
        assert store_residuals and u is None and u_history is None
        nu = z - np.tile(self.models[0].y0, (z.shape[1] // N, 1))[None]
        return type('History', (), {'norm_residual': nu[:, :, None, :],
                                    'phase': np.arange(z.shape[1]) % N,
                                    'rejected': np.zeros(z.shape[:2], np.uint8)})()


def test_signatures_are_the_baseline_innovations_of_the_hypotheses_outputs():
    rng = np.random.default_rng(3607)
    y0 = rng.standard_normal((1, N, M))
    bank = _MeanBank(np.concatenate([y0, y0 + SIGNATURES]))
    np.testing.assert_allclose(innovation_signatures(bank, N, REVS), feature_signatures(),
                               atol=1e-12)
