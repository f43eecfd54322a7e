"""The innovation-average decision of a long run (docs/method.md section 4, E36, E37).

E31 (core/decisions.EvidenceDecision) thresholds each fault's summed log-likelihood ratio
l_j at its healthy spread. Over a run of 50 revolutions that spread is not the samples' noise
summed: each healthy run's ratio carries a run-constant offset (the flight condition's
periodic misfit about the one calibrated baseline), so its spread grows with the run like the
fault's own shift and the standardised ratio of a fault whose signature shares that direction
(the lag damper on the accelerometers) stays below the threshold (measured in case 10).

E36 works on the baseline filter's whitened innovations nu_t (the bank's own output) the way the
classical detector (5.1) works on the raw signals: per channel, the harmonics 0..H of their
time-synchronous average over the run's complete revolutions, f, against the calibration runs'
mean mu and shrunk covariance C_s (C_s = (1 - lam) C + lam diag(C), lam the Schaefer-Strimmer
estimate, as 5.1's), projected on each fault's signature in the same features, s_j: the
features of the baseline's innovations when its input is hypothesis j's periodic output
instead of its own (y*_j - y*_0 through the baseline filter: the filter is linear, so that is
the mean shift fault j gives a run's f, the part its states absorb taken out),

    f = harmonics_0..H( TSA_r nu_r[k] ),   T_j = s_j^T C_s^-1 (f - mu) / d'_j,
    d'_j = sqrt(s_j^T C_s^-1 s_j)                                                           (E36)

The TSA averages the innovations' non-periodic misfit out (it falls as 1 / revolutions), and
C_s learns the directions of the healthy runs' periodic spread (the flight conditions), which
the projection discounts, where a fault's periodic signature off those directions stands out.
T_j is the matched filter of fault j with a free amplitude (the classical detector's GLRT with
one degree of freedom per fault, not its 30-feature distance).

E37 decides: detected when max_j T_j exceeds the design p_FA's empirical quantile of the
calibration runs' leave-one-out maxima (each run's max_j T_j under the fit of mu, C_s without it:
the estimated C_s makes a held-out T_j spread wider than N(0, 1)) at the fractional rank
r* = (1 - p_FA)(K + 1) of the K sorted maxima m_(1) <= ... <= m_(K), interpolated between its
neighbours,

    c_LOO = m_(floor r*) + (r* - floor r*) (m_(floor r*  + 1) - m_(floor r*))             (E47)

(a new healthy run is above m_(r) with probability (K + 1 - r) / (K + 1) when the runs are
exchangeable, whatever their distribution, so the interpolated rank puts the expected p_FA at
the design where the maxima's density is smooth between the two; the integer rank
ceil(r*) alone, E37's rule before, is the largest of K = 30 maxima at p_FA 0.05: an expected
p_FA of 1 / 31 = 0.032, measured 0.00-0.033 in case 10, paid in p_I); a detected run is
named by the nearest signature at its modelled amplitude, the bank's own hypotheses (whose
likelihoods take each fault at its modelled severity; the free amplitude of T_j cannot tell two
faults apart whose signatures are near parallel, as the hub's bearing and pitch link):

    detected if max_j T_j > c_LOO,   j* = argmin_j (f - mu - s_j)^T C_s^-1 (f - mu - s_j),
    else the baseline                                                                       (E37)

The design p_FA is the mean over calibrations. One aircraft's realized p_FA, the probability
q = P(m > c_LOO | its K calibration runs) that one of its new healthy runs is detected, is a
random variable of its calibration: with the integer rank k, 1 - F(m_(k)) of K exchangeable
continuous maxima is the Beta(K + 1 - k, k) variable of an order statistic's coverage, whatever
F; with E47's interpolation between m_(k) and m_(k+1) (r* = k + g), and F linear between them
(exact for uniform maxima),

    P(q <= x) = E_u[ P(W >= (1 - x - u) / (g (1 - u))) ],   u ~ Beta(k, K + 1 - k),
    W ~ Beta(1, K - k), P(W >= w) = (1 - w)^(K - k) on [0, 1]                               (E48)

(given m_(k)'s coverage u, m_(k+1)'s is u + (1 - u) W: the smallest of the K - k maxima above
it). At p_FA 0.05 the 90 % interval of q is 0.009-0.118 for K = 30 (sd 0.035) and 0.020-0.090
for K = 100: a calibration of 30 runs sets one aircraft's p_FA anywhere from 0.01 to 0.12, and
that spread, not a bias, is what a cell of a few aircraft shows (case 10, aircraft 543-545 at
1000 ft: 0.00 / 0.06 / 0.10 on 240 new runs each, mean 0.05).

A run whose average misses a phase (rejected samples) is decided by E31 instead.

ROS-free (numpy, scipy).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from hums_mmae.core.classical import harmonic_coefficients, shrunk_correlation
from hums_mmae.core.decisions import EvidenceDecision, revolution_layout
from hums_mmae.core.errors import DimensionError, ParameterError

INNOVATION_HARMONICS = 2    # mean, 1/rev, 2/rev: the classical detector's (core/classical.py)


def innovation_features(norm_residual, phase, samples_per_rev: int,
                        harmonics: int = INNOVATION_HARMONICS, used=None) -> np.ndarray:
    """E36's f: (runs, samples, m) whitened innovations of the baseline filter -> (runs,
    m (2H + 1)) harmonics 0..H per channel (channel major) of their TSA over the run's complete
    revolutions. phase (samples,): each sample's tacho phase (BankHistory.phase); used (runs,
    samples) bool: the samples that updated the bank (the others are left out of the average).
    A phase that no used sample covers makes the run's features NaN."""
    nu = np.asarray(norm_residual, dtype=float)
    if nu.ndim != 3:
        raise DimensionError(f'norm_residual must be (runs, samples, m), got shape {nu.shape}')
    n = int(samples_per_rev)
    if not (isinstance(harmonics, (int, np.integer)) and 0 <= harmonics < n / 2):
        raise ParameterError(f'harmonics = {harmonics!r}: an integer in 0..{(n - 1) // 2}')
    phase = np.asarray(phase)
    if phase.shape != (nu.shape[1],):
        raise DimensionError(f'phase must be (samples,) = ({nu.shape[1]},), got {phase.shape}')
    layout = revolution_layout(nu.shape[1], n, int(phase[0]) if phase.size else 0)
    if layout.n_revs < 1:
        raise ParameterError(f'{nu.shape[1]} samples hold no complete revolution of {n}')
    stop = layout.first_sample + layout.n_revs * n
    if not np.array_equal(phase[layout.first_sample:stop], np.arange(stop - layout.first_sample) % n):
        raise ParameterError('the samples are not tacho-aligned: the phases must count 0..N-1 '
                             'per revolution')
    part = nu[:, layout.first_sample:stop]
    if used is not None:
        used = np.asarray(used, bool)
        if used.shape != nu.shape[:2]:
            raise DimensionError(f'used must be (runs, samples) = {nu.shape[:2]}, got {used.shape}')
        part = np.where(used[:, layout.first_sample:stop, None], part, np.nan)
    revs = part.reshape(nu.shape[0], layout.n_revs, n, nu.shape[2])
    counts = np.isfinite(revs).sum(axis=1)
    tsa = np.where(counts > 0, np.nansum(revs, axis=1) / np.maximum(counts, 1), np.nan)
    coef = harmonic_coefficients(np.nan_to_num(tsa), int(harmonics))      # (runs, m, 2H+1)
    complete = (counts > 0).all(axis=(1, 2))
    return np.where(complete[:, None], coef.reshape(nu.shape[0], -1), np.nan)


def _shrunk_fit(f: np.ndarray) -> tuple:
    """(mu, sd, Cholesky factor of the shrunk correlation, lam) of healthy features f (K, p):
    the classical detector's covariance (5.1, core/classical.shrunk_correlation: the
    correlation shrunk toward the identity by Schaefer-Strimmer's lam)."""
    k = f.shape[0]
    mu = f.mean(axis=0)
    e = f - mu
    sd = np.sqrt(np.sum(e ** 2, axis=0) / (k - 1))
    if np.any(sd <= 0.0):
        raise ParameterError(f'{int(np.sum(sd <= 0.0))} innovation features have no healthy '
                             'spread: their covariance cannot be inverted')
    shrunk, lam = shrunk_correlation(e / sd, k - 1)
    return mu, sd, np.linalg.cholesky(shrunk), lam


def innovation_signatures(bank, samples_per_rev: int, revs: int, harmonics: int = INNOVATION_HARMONICS,
                          warm_start_revs: int = 0) -> np.ndarray:
    """(J - 1, m (2H + 1)) E36's s_j: the features of the baseline filter's innovations over a
    run of `revs` revolutions whose data are hypothesis j's periodic output y*_j, less those of
    its own y*_0 (the filter is linear: the difference is its response to y*_j - y*_0 alone,
    from the start a real run has: zero inputs and, with the warm start, a zero history).
    bank: a core.bank.FilterBank, index 0 the baseline."""
    n = int(samples_per_rev)
    y = np.stack([np.asarray(model.y0, dtype=float) for model in bank.models])   # (J, N, m)
    if y.shape[1] != n:
        raise DimensionError(f'the models\' periodic outputs have {y.shape[1]} phases, not {n}')
    z = np.tile(y, (1, int(revs), 1))
    p = len(bank.inputs)
    u = np.zeros(z.shape[:2] + (p,)) if p else None
    history = np.zeros((len(y), int(warm_start_revs) * n, p)) if p and warm_start_revs else None
    hist = bank.run(z, store_residuals=True, u=u, u_history=history)
    f = innovation_features(hist.norm_residual[:, :, 0, :], hist.phase, n, harmonics,
                            hist.rejected == 0)
    if not np.isfinite(f).all():
        raise ParameterError('the bank rejected samples of its own periodic outputs: no '
                             'innovation signatures')
    return f[1:] - f[0]


def conformal_threshold(scores, p_fa: float) -> float:
    """E47: the K held-out healthy scores' order statistic at the fractional rank
    r* = (1 - p_fa)(K + 1), interpolated linearly between its two neighbours (an integer r* is
    that order statistic itself). r* must lie in [1, K]."""
    m = np.sort(np.asarray(scores, dtype=float).ravel())
    if m.size == 0 or not np.all(np.isfinite(m)):
        raise ParameterError('conformal threshold: the held-out scores must be finite and not empty')
    if not (0.0 < p_fa < 1.0):
        raise ParameterError(f'conformal threshold: p_FA {p_fa!r} must lie in (0, 1)')
    rank = (1.0 - p_fa) * (m.size + 1)
    if not (1.0 <= rank <= m.size + 1e-9):
        raise ParameterError(f'{m.size} held-out scores cannot set a threshold at p_FA {p_fa:g} '
                             f'(rank {rank:.3g} outside 1..{m.size})')
    low = min(int(np.floor(rank + 1e-9)), m.size)     # 1-based; an integer rank is itself
    frac = min(max(rank - low, 0.0), 1.0)
    high = min(low + 1, m.size)
    return float(m[low - 1] + frac * (m[high - 1] - m[low - 1]))


def realized_pfa_cdf(x, n_scores: int, p_fa: float) -> float:
    """E48: P(q <= x) of one calibration's realized p_FA q under E47's threshold from n_scores
    exchangeable continuous healthy maxima (exact for a score distribution linear between
    neighbouring order statistics; the integer rank's Beta for any)."""
    import scipy.integrate
    import scipy.stats
    k_runs = int(n_scores)
    rank = (1.0 - p_fa) * (k_runs + 1)
    if not (0.0 < p_fa < 1.0 and 1.0 <= rank <= k_runs + 1e-9):
        raise ParameterError(f'{k_runs} healthy scores cannot set a threshold at p_FA {p_fa!r}')
    low = min(int(np.floor(rank + 1e-9)), k_runs)
    frac = rank - low
    x = float(x)
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    coverage = scipy.stats.beta(low, k_runs + 1 - low)   # F(m_(k)), 1 - its p_FA
    if frac < 1e-9 or low == k_runs:                      # an integer rank: the Beta itself
        return float(coverage.sf(1.0 - x))
    above = k_runs - low

    def given(u):   # P(u + g (1 - u) W >= 1 - x | u)
        w = min(max((1.0 - x - u) / (frac * (1.0 - u)), 0.0), 1.0)
        return (1.0 - w) ** above * coverage.pdf(u)

    # u >= 1 - x: already m_(k) leaves at most x above it; u <= (1 - x - g) / (1 - g): even
    # m_(k+1) at its largest leaves more than x
    never = min(max((1.0 - x - frac) / (1.0 - frac), 0.0), 1.0)
    always = 1.0 - x
    part, _ = scipy.integrate.quad(given, never, always, limit=200)
    return float(min(max(part + coverage.sf(always), 0.0), 1.0))


# kept: a call is 0.1-0.4 s (root finding on a quadrature), and the MMAE node's diagnostics ask
# for its calibration's interval at every update
@functools.lru_cache(maxsize=64)
def realized_pfa_interval(n_scores: int, p_fa: float, level: float = 0.9) -> tuple:
    """E48: the central `level` interval of one calibration's realized p_FA under E47 with
    n_scores healthy maxima: where a single aircraft's p_FA lies (module docstring)."""
    import scipy.optimize
    if not (0.0 < level < 1.0):
        raise ParameterError(f'interval level {level!r} must lie in (0, 1)')
    tail = 0.5 * (1.0 - level)

    def quantile(prob):
        return float(scipy.optimize.brentq(
            lambda x: realized_pfa_cdf(x, n_scores, p_fa) - prob, 1e-12, 1.0 - 1e-12,
            xtol=1e-7))
    return quantile(tail), quantile(1.0 - tail)


def _whiten(v, sd, chol) -> np.ndarray:
    """L^-1 (v / sd) for rows v: |L^-1 (v / sd)|^2 = (v / sd)^T R_s^-1 (v / sd)."""
    import scipy.linalg
    return scipy.linalg.solve_triangular(chol, (np.atleast_2d(v) / sd).T, lower=True).T


def _projections(f, signatures, mu, sd, chol) -> np.ndarray:
    """(runs, J - 1) T_j of E36."""
    s = _whiten(signatures, sd, chol)
    norm = np.sqrt(np.sum(s ** 2, axis=1))
    if np.any(norm <= 0.0):
        raise ParameterError('a fault signature is zero in the innovation features: it cannot '
                             'be detected there')
    return (_whiten(f - mu, sd, chol) @ s.T) / norm


@dataclasses.dataclass(frozen=True)
class InnovationTSADecision:
    """E36 and E37 (module docstring), learnt from healthy calibration runs."""

    evidence: EvidenceDecision   # E31's mu_j, s_j of the ratios: the runs E36 cannot average
    signatures: np.ndarray       # (J - 1, p) s_j of E36
    mean: np.ndarray             # (p,) mu of E36's features over the healthy runs
    scale: np.ndarray            # (p,) their standard deviations
    chol: np.ndarray             # (p, p) Cholesky factor of their shrunk correlation
    shrinkage: float             # lam
    threshold: float             # c_LOO of E37
    harmonics: int
    samples_per_rev: int
    calibration_runs: int | None = None   # K of E47's maxima (None: a decision stored before E48)

    @property
    def design_p_fa(self) -> float:
        return self.evidence.design_p_fa

    def realized_p_fa_interval(self, level: float = 0.9) -> tuple | None:
        """E48: where this calibration's realized p_FA lies (its K's spread about the design),
        None when K is unknown."""
        if self.calibration_runs is None:
            return None
        return realized_pfa_interval(self.calibration_runs, self.design_p_fa, level)

    @property
    def separability(self) -> np.ndarray:
        """(J - 1,) d'_j of E36: each fault's mean shift of T_j in healthy (in-sample) units."""
        return np.sqrt(np.sum(_whiten(self.signatures, self.scale, self.chol) ** 2, axis=1))

    @classmethod
    def learn(cls, log_lik, norm_residual, phase, samples_per_rev: int, signatures,
              design_p_fa: float = 0.05, used=None,
              harmonics: int = INNOVATION_HARMONICS) -> InnovationTSADecision:
        """From K healthy runs: the bank's per-sample log-likelihoods (K, samples, J), the
        baseline filter's whitened innovations (K, samples, m), the samples' phases and the
        faults' signatures (J - 1, p) (innovation_signatures)."""
        evidence = EvidenceDecision.learn(log_lik, design_p_fa, 0, used)
        signatures = np.asarray(signatures, dtype=float)
        f = innovation_features(norm_residual, phase, samples_per_rev, harmonics, used)
        if signatures.shape != (len(evidence.mean), f.shape[1]):
            raise DimensionError(f'signatures must be (J - 1, p) = ({len(evidence.mean)}, '
                                 f'{f.shape[1]}), got {signatures.shape}')
        f = f[np.isfinite(f).all(axis=1)]
        k = f.shape[0]
        if (1.0 - design_p_fa) * (k + 1) > k or k < 4:
            raise ParameterError(f'{k} complete healthy runs cannot set the innovation '
                                 f'threshold at p_FA {design_p_fa:g}: at least '
                                 f'{max(4, int(np.ceil(1.0 / design_p_fa)) - 1)}')
        mu, sd, chol, lam = _shrunk_fit(f)
        loo = np.empty(k)
        for i in range(k):   # each run's largest projection under the fit without it
            m_i, s_i, c_i, _ = _shrunk_fit(np.delete(f, i, axis=0))
            loo[i] = _projections(f[i:i + 1], signatures, m_i, s_i, c_i).max()
        return cls(evidence, signatures, mu, sd, chol, lam, conformal_threshold(loo, design_p_fa),
                   int(harmonics), int(samples_per_rev), int(k))

    def projections(self, norm_residual, phase, used=None) -> np.ndarray:
        """(runs, J - 1) E36's T_j (NaN rows for a run whose average misses a phase)."""
        f = innovation_features(norm_residual, phase, self.samples_per_rev, self.harmonics, used)
        if f.shape[1] != self.mean.size:
            raise DimensionError(f'{f.shape[1]} innovation features, the decision was learnt '
                                 f'on {self.mean.size}')
        out = np.full((f.shape[0], self.signatures.shape[0]), np.nan)
        ok = np.isfinite(f).all(axis=1)
        if ok.any():
            out[ok] = _projections(f[ok], self.signatures, self.mean, self.scale, self.chol)
        return out

    def statistics(self, norm_residual, phase, used=None) -> tuple:
        """(T, nearest, ok) per run: E37's detection statistic max_j T_j, the nearest modelled
        signature's hypothesis index (1..J-1) and whether the run's average has every phase
        (T is NaN where it has not). A run is detected when T > threshold; a study sets its own
        thresholds on them to compare detectors at an equal p_FA (study/disturbance.py)."""
        f = innovation_features(norm_residual, phase, self.samples_per_rev, self.harmonics, used)
        if f.shape[1] != self.mean.size:
            raise DimensionError(f'{f.shape[1]} innovation features, the decision was learnt '
                                 f'on {self.mean.size}')
        ok = np.isfinite(f).all(axis=1)
        f = np.where(ok[:, None], f, self.mean)
        t = _projections(f, self.signatures, self.mean, self.scale, self.chol).max(axis=1)
        e = _whiten(f - self.mean, self.scale, self.chol)
        s = _whiten(self.signatures, self.scale, self.chol)
        nearest = 1 + np.argmin(np.sum((e[:, None, :] - s[None]) ** 2, axis=-1), axis=1)
        return np.where(ok, t, np.nan), nearest, ok

    def decide(self, log_lik, norm_residual, phase, used=None, statistics=None) -> np.ndarray:
        """(runs,) E37: the identified hypothesis index, the baseline when not detected; E31's
        decision for a run whose innovation average misses a phase. ``statistics``: this
        run set's ``statistics()``, when the caller has them already."""
        from hums_mmae.core.sequential import run_evidence
        t, nearest, ok = statistics or self.statistics(norm_residual, phase, used)
        named = np.where(ok & (t > self.threshold), nearest, 0)
        if ok.all():
            return named
        fallback = self.evidence.decide_sums(run_evidence(log_lik, used, 0)[0])
        return np.where(ok, named, fallback)

    def decide_sums(self, log_lik_sums):
        raise ParameterError('the innovation-average decision (E37) needs the run\'s innovations, '
                             'not only its summed log-likelihoods: decide(log_lik, innovations, '
                             'phase)')

    def to_dict(self) -> dict:
        interval = self.realized_p_fa_interval()   # E48, for the reader (recomputed on load)
        return {'rule': 'E37', 'evidence': self.evidence.to_dict(),
                'signatures': self.signatures.tolist(), 'mean': self.mean.tolist(),
                'scale': self.scale.tolist(), 'chol': self.chol.tolist(),
                'shrinkage': self.shrinkage, 'threshold': self.threshold,
                'harmonics': self.harmonics, 'samples_per_rev': self.samples_per_rev,
                'design_p_fa': self.design_p_fa, 'separability': self.separability.tolist(),
                'calibration_runs': self.calibration_runs,
                'realized_p_fa_90': (None if interval is None else list(interval))}

    @classmethod
    def from_dict(cls, doc: dict) -> InnovationTSADecision:
        if doc.get('rule') != 'E37':
            raise ParameterError(f"not an innovation-average decision (rule {doc.get('rule')!r}, "
                                 "expected 'E37')")
        return cls(EvidenceDecision.from_dict(doc['evidence']),
                   np.asarray(doc['signatures'], float), np.asarray(doc['mean'], float),
                   np.asarray(doc['scale'], float), np.asarray(doc['chol'], float),
                   float(doc['shrinkage']), float(doc['threshold']), int(doc['harmonics']),
                   int(doc['samples_per_rev']),
                   None if doc.get('calibration_runs') is None else int(doc['calibration_runs']))
