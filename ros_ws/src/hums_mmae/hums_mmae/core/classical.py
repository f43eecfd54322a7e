"""The classical HUMS detector beside the bank: synchronous averages, Mahalanobis distances.

Fielded HUMS do not run Kalman filters: their condition indicators are time-synchronous
averages (TSA) of tacho-locked vibration, reduced to a few rotor harmonics, compared with the
aircraft's own healthy statistics, and thresholded at a design probability of false alarm.
This module is that detector, on the bank's own data, so the two can be compared run for run
(docs/method.md 5.1):

1. **Features of a run.** Per channel, the TSA over the last `window_revs` whole revolutions
   (sample k has phase k mod N, runs start at phase 0: core/calibration.revolutions), projected
   on the harmonics 0..H of the rotor speed: the mean and the cos / sin coefficients of
   1..H/rev, f = (a_0, a_1, b_1, ..., a_H, b_H) per channel, m (2H + 1) features in all. The
   coefficients are the least-squares fit of the harmonic basis to the TSA (orthogonal over a
   revolution), so the signal they represent is core/calibration.project_harmonics of the TSA.
2. **Known regressors** (optional, e.g. the run's tacho-measured mean rotor speed): the healthy
   features are fitted as f = a + B (r - r_mean) by least squares and the fitted part is taken
   out of every run's features before the distances. A regressor that does not vary over the
   healthy runs (the ideal truth's constant rotor speed) carries no information and is dropped.
3. **Disturbance covariance** C of the corrected healthy features (K - 1 - r degrees of
   freedom), shrunk toward its own diagonal: C_s = (1 - lam) C + lam diag(C). K ~ 30 runs and
   30-54 features make the sample covariance singular or nearly so; shrinking the correlation
   matrix toward the identity keeps every variance and damps the spurious correlations. lam is
   by default the Schaefer-Strimmer (2005, target "D": diagonal, unequal variances) estimate,
   the Ledoit-Wolf optimum for that target computed from the data, lam = sum_{i!=j} Var(r_ij) /
   sum_{i!=j} r_ij^2 (r_ij the sample correlations), clipped to [0, 1]; a fixed lam may be given.
   The diagonal target keeps the distance invariant to the channels' units (N, N m, g).
4. **Detection.** d^2 = (f - mu)^T C_s^-1 (f - mu) against a threshold set from the design
   p_FA: the chi-square quantile with p = m (2H + 1) degrees of freedom (the law of d^2 if mu and
   C were known), or the empirical one, the ceil((1 - p_FA)(n + 1))-th smallest d^2 of n
   held-out healthy runs (distribution-free: a new exchangeable healthy run exceeds it with
   probability <= p_FA), or of the training runs themselves, each left out of its own fit
   (`leave_one_out`). The chi-square law ignores the estimation error of mu and C and the bias
   of the shrinkage: with K not much above p the true p_FA is not the design one (above it
   without shrinkage, the heavy tails of an estimated C; often below it with shrinkage, which
   inflates the small-variance directions of a low-rank disturbance). The empirical thresholds
   measure the law of d^2 instead (with K = 30 and p_FA = 0.05 the leave-one-out threshold is
   the largest of 30 values: a noisy quantile).
5. **Identification** of a detected run among the fault hypotheses j = 1..J-1, whose expected
   feature shifts s_j the caller computes from the filters' own models (the hypothesis's trimmed
   periodic output minus the baseline's, projected the same way: this module knows no rotor).
   Default `glrt`: the generalised likelihood ratio with a free amplitude a_j >= 0,
   D_j = min_{a >= 0} (e - a s_j)^T C_s^-1 (e - a s_j), e = f - mu, identified j = argmin_j D_j
   (a matched filter on the direction of each signature). The alternative `fixed` takes the
   signature at its modelled amplitude, D_j = (e - s_j)^T C_s^-1 (e - s_j). The free amplitude
   is the default because the true severity is not the modelled one (the realistic truth spreads
   it, and a signature's amplitude is the part of a model that the model errors change most): a
   fault at 2.5x its modelled severity lies far from its own fixed signature and may lie nearer
   another fault's, but keeps its direction. The price: two faults whose signatures are parallel
   in the C_s metric cannot be told apart (the fixed rule would use their amplitudes).
6. **Separability** of fault j: d'_j = sqrt(s_j^T C_s^-1 s_j), the shift of its mean in units of
   the healthy spread.

ROS-free (numpy, scipy.stats for the chi-square quantile).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hums_mmae.core.calibration import revolutions
from hums_mmae.core.errors import DimensionError, NotPositiveDefiniteError, ParameterError

DEFAULT_HARMONICS = 2        # mean, 1/rev, 2/rev: 98-99.7 % of the realistic correction's
                             # energy (docs/calibration.md "Choice of H"), the usual rotor CIs
DEFAULT_P_FA = 0.05
IDENTIFICATION_RULES = ('glrt', 'fixed')
THRESHOLD_RULES = ('chi2', 'leave_one_out')     # and calibrate_threshold(held-out runs)
_CONSTANT_REGRESSOR = 1e-12  # relative spread below which a regressor is taken as constant


class ClassicalDetectorError(ParameterError):
    """The data cannot give or take a decision of the classical detector (too few complete
    healthy runs, incomplete runs to decide, too few held-out runs for the design p_FA)."""


@dataclasses.dataclass(frozen=True)
class ClassicalDecision:
    """Decisions of a batch of runs (index 0 of the hypotheses is the baseline)."""

    names: tuple
    identified: np.ndarray   # (runs,) identified hypothesis, 0 when not detected
    detected: np.ndarray     # (runs,) d^2 > threshold
    d2: np.ndarray           # (runs,) detection statistic
    distances: np.ndarray    # (runs, J) D_j (column 0: d^2, the baseline's own distance)
    amplitudes: np.ndarray   # (runs, J) a_j of each fault's fit (glrt: estimated >= 0; fixed: 1)
    threshold: float


def harmonic_labels(harmonics: int) -> tuple:
    return ('mean',) + tuple(f'{kind}{h}' for h in range(1, harmonics + 1) for kind in ('cos', 'sin'))


def harmonic_basis(samples_per_rev: int, harmonics: int) -> np.ndarray:
    """(N, 2H+1) columns 1, cos(psi), sin(psi), ..., cos(H psi), sin(H psi), psi = 2 pi k / N."""
    psi = 2.0 * np.pi * np.arange(samples_per_rev) / samples_per_rev
    cols = [np.ones_like(psi)]
    for h in range(1, harmonics + 1):
        cols += [np.cos(h * psi), np.sin(h * psi)]
    return np.stack(cols, axis=1)


def harmonic_coefficients(y: np.ndarray, harmonics: int) -> np.ndarray:
    """(..., N, m) periodic data -> (..., m, 2H+1) coefficients (a_0, a_1, b_1, ..., a_H, b_H) of
    y[k] = a_0 + sum_h a_h cos(h psi_k) + b_h sin(h psi_k): the least-squares fit over one
    revolution (exact for H < N/2, where the basis is orthogonal), through the FFT."""
    y = np.asarray(y, dtype=float)
    n = y.shape[-2]
    spectrum = np.fft.rfft(y, axis=-2)[..., :harmonics + 1, :] / n     # (..., H+1, m)
    coef = np.empty(y.shape[:-2] + (y.shape[-1], 2 * harmonics + 1))
    coef[..., 0] = spectrum[..., 0, :].real
    coef[..., 1::2] = np.moveaxis(2.0 * spectrum[..., 1:, :].real, -2, -1)
    coef[..., 2::2] = np.moveaxis(-2.0 * spectrum[..., 1:, :].imag, -2, -1)
    return coef


def mean_rotor_speed(tacho_times_s: np.ndarray) -> np.ndarray:
    """(runs, pulses) tacho pulse times [s] -> (runs,) each run's mean rotor speed [rad/s]
    between its first and last pulse (one revolution per pulse interval)."""
    t = np.asarray(tacho_times_s, dtype=float)
    if t.ndim != 2 or t.shape[1] < 2:
        raise DimensionError(f'tacho times must be (runs, pulses) with >= 2 pulses, got {t.shape}')
    span = t[:, -1] - t[:, 0]
    if not np.all(np.isfinite(span) & (span > 0)):
        raise ParameterError('tacho pulse times must increase within every run')
    return 2.0 * np.pi * (t.shape[1] - 1) / span


def complete_runs(z: np.ndarray, samples_per_rev: int, window_revs: int | None = None) -> np.ndarray:
    """(runs,) True where a run has every channel of every sample of its feature window."""
    z = np.asarray(z, dtype=float)
    if z.ndim != 3:
        raise DimensionError(f'runs must be (runs, samples, channels), got shape {z.shape}')
    lo, hi = _window(z.shape[1], samples_per_rev, window_revs)
    return np.all(np.isfinite(z[:, lo:hi]), axis=(1, 2))


def _window(n_samples: int, samples_per_rev: int, window_revs: int | None) -> tuple:
    revs = n_samples // samples_per_rev
    if revs < 1:
        raise ClassicalDetectorError(f'a run has {n_samples} samples: less than one revolution '
                                     f'of {samples_per_rev}')
    w = revs if window_revs is None else int(window_revs)
    if not 1 <= w <= revs:
        raise ParameterError(f'window_revs = {window_revs!r}: 1..{revs} (the run has {revs} whole '
                             'revolutions)')
    return (revs - w) * samples_per_rev, revs * samples_per_rev


def run_features(z: np.ndarray, samples_per_rev: int, harmonics: int = DEFAULT_HARMONICS,
                 window_revs: int | None = None) -> np.ndarray:
    """(runs, samples, m) tacho-aligned runs -> (runs, m (2H+1)) features: per channel (channel
    major) the harmonic coefficients of the TSA over the last window_revs whole revolutions."""
    z = np.asarray(z, dtype=float)
    if z.ndim != 3:
        raise DimensionError(f'runs must be (runs, samples, channels), got shape {z.shape}')
    lo, hi = _window(z.shape[1], samples_per_rev, window_revs)
    part = z[:, lo:hi]
    revs = revolutions(part, np.arange(part.shape[1]) % samples_per_rev, samples_per_rev)
    tsa = revs.mean(axis=1)                                         # (runs, N, m)
    return harmonic_coefficients(tsa, harmonics).reshape(z.shape[0], z.shape[2] * (2 * harmonics + 1))


def shrunk_correlation(x: np.ndarray, dof: int, shrinkage: float | str = 'auto') -> tuple:
    """(C_s, lam): the correlation of standardised healthy residuals x (K, p) on dof degrees of
    freedom, shrunk toward the identity, C_s = (1 - lam) R + lam I; lam 'auto' is Schaefer &
    Strimmer's (2005, target D) lam = sum Var(r_ij) / sum r_ij^2 over i != j, Var(r_ij) from the
    spread of the products w_kij = x_ki x_kj over the runs. The classical detector's (5.1) and
    E36's innovation features' (core/innovation_decision.py) covariance."""
    k, p = x.shape
    corr = x.T @ x / dof
    np.fill_diagonal(corr, 1.0)
    if shrinkage == 'auto':
        w = x[:, :, None] * x[:, None, :]
        var_r = k * np.sum((w - w.mean(axis=0)) ** 2, axis=0) / ((k - 1) * dof ** 2)
        off = ~np.eye(p, dtype=bool)
        denom = np.sum(corr[off] ** 2)
        lam = float(np.clip(np.sum(var_r[off]) / denom, 0.0, 1.0)) if denom > 0 else 1.0
    else:
        lam = float(shrinkage)
    return (1.0 - lam) * corr + lam * np.eye(p), lam


class ClassicalDetector:
    """TSA harmonics, Mahalanobis detection and nearest-signature identification (module doc).

    signatures: {fault name: (N, m) periodic output difference y*_j - y*_0}, in hypothesis order
    (index 0 is the baseline, `baseline_name`, not in the dict)."""

    def __init__(self, signatures: dict, samples_per_rev: int, *, channels=None,
                 harmonics: int = DEFAULT_HARMONICS, window_revs: int | None = None,
                 p_fa: float = DEFAULT_P_FA, shrinkage: float | str = 'auto',
                 identification: str = 'glrt', baseline_name: str = 'baseline'):
        n = int(samples_per_rev)
        if n < 4:
            raise ParameterError(f'samples_per_rev = {samples_per_rev!r}: at least 4')
        if not (isinstance(harmonics, (int, np.integer)) and 0 <= harmonics < n / 2):
            raise ParameterError(f'harmonics = {harmonics!r}: an integer in 0..{(n - 1) // 2} '
                                 '(below N/2, where the cos/sin basis is orthogonal)')
        if window_revs is not None and not (isinstance(window_revs, (int, np.integer))
                                            and window_revs >= 1):
            raise ParameterError(f'window_revs = {window_revs!r}: a positive integer or None (all)')
        if not (np.isfinite(p_fa) and 0.0 < p_fa < 1.0):
            raise ParameterError(f'p_fa = {p_fa!r}: a design false-alarm probability in (0, 1)')
        if not (shrinkage == 'auto' or (isinstance(shrinkage, (int, float))
                                        and 0.0 <= shrinkage <= 1.0)):
            raise ParameterError(f"shrinkage = {shrinkage!r}: 'auto' or a number in [0, 1]")
        if identification not in IDENTIFICATION_RULES:
            raise ParameterError(f'identification = {identification!r}: one of '
                                 f'{", ".join(IDENTIFICATION_RULES)}')
        if not signatures:
            raise ParameterError('signatures: at least one fault hypothesis')
        sig = {str(k): np.asarray(v, dtype=float) for k, v in dict(signatures).items()}
        m = next(iter(sig.values())).shape[-1] if next(iter(sig.values())).ndim == 2 else -1
        for name, s in sig.items():
            if s.shape != (n, m):
                raise DimensionError(f'signature {name!r} has shape {s.shape}: every signature '
                                     f'must be (N, m) = ({n}, {m}) periodic output differences')
            if not np.all(np.isfinite(s)):
                raise ParameterError(f'signature {name!r} is not finite')
        if baseline_name in sig:
            raise ParameterError(f'{baseline_name!r} is the baseline (index 0), not a signature')
        if channels is not None and len(channels) != m:
            raise DimensionError(f'{len(channels)} channel names for signatures of {m} channels')
        self.samples_per_rev, self.harmonics, self.window_revs = n, int(harmonics), window_revs
        self.p_fa, self.shrinkage_rule, self.identification = float(p_fa), shrinkage, identification
        self.names = (baseline_name, *sig)
        self.channels = tuple(channels) if channels is not None else tuple(f'ch{i}' for i in range(m))
        self.n_channels = m
        self.feature_names = tuple(f'{c}:{h}' for c in self.channels
                                   for h in harmonic_labels(self.harmonics))
        # the signatures as feature shifts: the coefficients of a difference are the difference
        # of the coefficients (linear), so s_j is projected exactly like a run's TSA
        self.signatures = np.stack([harmonic_coefficients(s, self.harmonics).ravel()
                                    for s in sig.values()])                    # (J-1, p)
        self._fitted = False

    @property
    def n_features(self) -> int:
        return self.n_channels * (2 * self.harmonics + 1)

    # -------------------------------------------------------------------------------- inputs
    def features(self, z) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if z.ndim != 3 or z.shape[2] != self.n_channels:
            raise DimensionError(f'runs must be (runs, samples, {self.n_channels}) with the '
                                 f'signatures\' channels, got shape {z.shape}')
        return run_features(z, self.samples_per_rev, self.harmonics, self.window_revs)

    def _regressors(self, regressors, n_runs: int, n_cols: int | None) -> np.ndarray:
        if regressors is None:
            if n_cols:
                raise DimensionError(f'the detector was fitted with {n_cols} regressors: give them')
            return np.zeros((n_runs, 0))
        r = np.asarray(regressors, dtype=float)
        if r.ndim == 1:
            r = r[:, None]
        if r.ndim != 2 or r.shape[0] != n_runs:
            raise DimensionError(f'regressors must be (runs, r) = ({n_runs}, r), got {r.shape}')
        if n_cols is not None and r.shape[1] != n_cols:
            raise DimensionError(f'{r.shape[1]} regressors, the detector was fitted with {n_cols}')
        if not np.all(np.isfinite(r)):
            raise ParameterError('regressors must be finite')
        return r

    # ---------------------------------------------------------------------------------- fit
    def fit(self, z, regressors=None, threshold: str = 'chi2') -> ClassicalDetector:
        """Learn mu, the regression on the regressors and C_s from healthy runs z (K, samples, m);
        runs with a missing (NaN) sample in the window are dropped (self.n_incomplete_dropped).
        threshold: 'chi2' (the design p_FA's chi-square quantile) or 'leave_one_out' (the
        empirical quantile of each training run's d^2 under the fit without it)."""
        z = np.asarray(z, dtype=float)
        if z.ndim != 3 or z.shape[2] != self.n_channels:
            raise DimensionError(f'healthy runs must be (runs, samples, {self.n_channels}), got '
                                 f'shape {z.shape}')
        r_all = self._regressors(regressors, z.shape[0], None)
        keep = complete_runs(z, self.samples_per_rev, self.window_revs)
        return self.fit_features(self.features(z[keep]), r_all[keep], threshold,
                                 incomplete_dropped=int(np.count_nonzero(~keep)))

    def fit_features(self, f, regressors=None, threshold: str = 'chi2',
                     incomplete_dropped: int = 0) -> ClassicalDetector:
        """fit() on the healthy runs' features (runs, p) (self.features of complete runs) and
        their regressors: the same mu, regression, C_s and threshold, for a caller that kept
        the features of its runs and not the runs (study/campaign_pool.py)."""
        if threshold not in THRESHOLD_RULES:
            raise ParameterError(f'threshold = {threshold!r}: one of {", ".join(THRESHOLD_RULES)} '
                                 '(or calibrate_threshold with held-out runs)')
        f = np.asarray(f, dtype=float)
        if f.ndim != 2 or f.shape[1] != self.n_features:
            raise DimensionError(f'healthy features must be (runs, {self.n_features}), got shape '
                                 f'{f.shape}')
        if not np.all(np.isfinite(f)):
            raise ParameterError('healthy features must be finite (features of complete runs)')
        r = self._regressors(regressors, f.shape[0], None)
        self.n_incomplete_dropped = int(incomplete_dropped)
        spread = r.std(axis=0) if r.shape[0] else np.zeros(r.shape[1])
        scale = np.maximum(np.abs(r).max(axis=0, initial=0.0), 1e-300)
        self.n_regressors_given = r.shape[1]
        self.regressors_used = np.flatnonzero(spread > _CONSTANT_REGRESSOR * scale)
        k, p = f.shape[0], f.shape[1]
        if k < self.regressors_used.size + 3:
            raise ClassicalDetectorError(
                f'{k} complete healthy runs ({self.n_incomplete_dropped} incomplete dropped): at '
                f'least {self.regressors_used.size + 3} needed with {self.regressors_used.size} '
                'regressors')
        self._stats = self._fit_stats(f, r[:, self.regressors_used])
        self.n_runs_fit = k
        self.threshold_rule = threshold
        if threshold == 'chi2':
            from scipy.stats import chi2
            self.threshold = float(chi2.isf(self.p_fa, p))
        else:
            d2 = np.array([self._d2(self._fit_stats(np.delete(f, i, 0),
                                                    np.delete(r[:, self.regressors_used], i, 0)),
                                    f[i:i + 1], r[i:i + 1, self.regressors_used])[0]
                           for i in range(k)])
            self.threshold = self._empirical_quantile(d2, 'leave-one-out training runs')
        self._fitted = True
        return self

    def _fit_stats(self, f: np.ndarray, r: np.ndarray) -> dict:
        k, p = f.shape
        dof = k - 1 - r.shape[1]
        mu = f.mean(axis=0)
        r_mean = r.mean(axis=0)
        fc, rc = f - mu, r - r_mean
        b = np.linalg.lstsq(rc, fc, rcond=None)[0] if r.shape[1] else np.zeros((0, p))
        e = fc - rc @ b
        sd = np.sqrt(np.sum(e ** 2, axis=0) / dof)
        if np.any(sd <= 0.0):
            bad = [self.feature_names[i] for i in np.flatnonzero(sd <= 0.0)[:5]]
            raise NotPositiveDefiniteError(f'features without healthy spread (zero variance): '
                                           f'{", ".join(bad)}: C cannot be inverted')
        shrunk, lam = shrunk_correlation(e / sd, dof, self.shrinkage_rule)
        try:
            chol = np.linalg.cholesky(shrunk)
        except np.linalg.LinAlgError:
            raise NotPositiveDefiniteError(
                f'the healthy feature correlation ({p} features, {dof} degrees of freedom) is '
                f'singular with shrinkage {lam:g}: use shrinkage > 0 or more healthy runs') from None
        return {'mu': mu, 'r_mean': r_mean, 'b': b, 'sd': sd, 'chol': chol, 'shrinkage': lam,
                'dof': dof}

    def _whiten(self, stats: dict, v: np.ndarray) -> np.ndarray:
        """L^-1 (v / sd) for rows v: (v / sd)^T C_s^-1 (v / sd) = |L^-1 (v / sd)|^2."""
        import scipy.linalg
        return scipy.linalg.solve_triangular(stats['chol'], (v / stats['sd']).T, lower=True).T

    def _residual(self, stats, f, r):
        return f - stats['mu'] - (r - stats['r_mean']) @ stats['b']

    def _d2(self, stats, f, r) -> np.ndarray:
        return np.sum(self._whiten(stats, self._residual(stats, f, r)) ** 2, axis=1)

    def _empirical_quantile(self, d2: np.ndarray, what: str) -> float:
        n = d2.size
        rank = int(np.ceil((1.0 - self.p_fa) * (n + 1)))
        if rank > n:
            raise ClassicalDetectorError(
                f'{n} {what} cannot set a threshold for p_FA = {self.p_fa:g}: at least '
                f'{int(np.ceil(1.0 / self.p_fa)) - 1} needed')
        return float(np.sort(d2)[rank - 1])

    def calibrate_threshold(self, z, regressors=None) -> float:
        """The empirical threshold from held-out healthy runs (not in the fit): the
        ceil((1 - p_FA)(n + 1))-th smallest of their d^2. Sets and returns it."""
        self._check_fitted()
        f, r = self._decision_inputs(z, regressors)
        self.threshold = self._empirical_quantile(self._d2(self._stats, f, r), 'held-out healthy runs')
        self.threshold_rule = 'held_out'
        return self.threshold

    # ----------------------------------------------------------------------------- decisions
    def _check_fitted(self):
        if not self._fitted:
            raise ClassicalDetectorError('the detector is not fitted: call fit(healthy runs) first')

    def _decision_inputs(self, z, regressors):
        z = np.asarray(z, dtype=float)
        if z.ndim != 3 or z.shape[2] != self.n_channels:
            raise DimensionError(f'runs must be (runs, samples, {self.n_channels}), got shape {z.shape}')
        r = self._regressors(regressors, z.shape[0], self.n_regressors_given or None)
        incomplete = np.flatnonzero(~complete_runs(z, self.samples_per_rev, self.window_revs))
        if incomplete.size:
            raise ClassicalDetectorError(
                f'{incomplete.size} runs have missing (NaN) samples in the feature window (first: '
                f'{incomplete[:5].tolist()}): decide complete runs only (complete_runs)')
        return self.features(z), r[:, self.regressors_used]

    def decide(self, z, regressors=None) -> ClassicalDecision:
        """Detection (d^2 > threshold) and, when detected, the identified fault (module doc)."""
        self._check_fitted()
        f, r = self._decision_inputs(z, regressors)
        stats = self._stats
        e = self._whiten(stats, self._residual(stats, f, r))            # (runs, p)
        s = self._whiten(stats, self.signatures)                         # (J-1, p)
        d2 = np.sum(e ** 2, axis=1)
        g = e @ s.T                                                      # s_j^T C^-1 e
        norm = np.sum(s ** 2, axis=1)                                    # d'_j^2
        visible = norm > 0.0
        if self.identification == 'glrt':
            amp = np.where(visible, np.maximum(g, 0.0) / np.where(visible, norm, 1.0), 0.0)
        else:
            amp = np.broadcast_to(visible.astype(float), g.shape)
        dist = d2[:, None] - 2.0 * amp * g + amp ** 2 * norm
        detected = d2 > self.threshold
        identified = np.where(detected, 1 + np.argmin(dist, axis=1), 0)
        return ClassicalDecision(
            names=self.names, identified=identified.astype(np.int64), detected=detected, d2=d2,
            distances=np.concatenate([d2[:, None], dist], axis=1),
            amplitudes=np.concatenate([np.zeros((d2.size, 1)), amp], axis=1),
            threshold=self.threshold)

    def signature_amplitudes(self, f, regressors=None) -> tuple:
        """(a, sd): per run and fault the generalised-least-squares amplitude of the run's
        features along the fault's signature, unconstrained (E43, docs/method.md 4.3),
        a_j = s_j^T C_s^-1 e / (s_j^T C_s^-1 s_j), e = f - mu with the regressors taken out,
        (runs, J-1), in units of the modelled signature (a_j = 1 at the hypothesis' own
        change), and its sd 1 / d'_j (J-1,): unbiased with that sd when e ~ N(a s_j, C_s).
        f: features (runs, p) (self.features of complete runs)."""
        self._check_fitted()
        f = np.asarray(f, dtype=float)
        if f.ndim != 2 or f.shape[1] != self.n_features:
            raise DimensionError(f'features must be (runs, {self.n_features}), got shape {f.shape}')
        r = self._regressors(regressors, f.shape[0], self.n_regressors_given or None)
        r = r[:, self.regressors_used]
        e = self._whiten(self._stats, self._residual(self._stats, f, r))
        s = self._whiten(self._stats, self.signatures)
        norm = np.sum(s ** 2, axis=1)                                    # d'_j^2
        if np.any(norm <= 0.0):
            blind = [self.names[1 + i] for i in np.flatnonzero(norm <= 0.0)]
            raise ClassicalDetectorError(f'no amplitude along a zero signature: {", ".join(blind)}')
        return e @ s.T / norm, 1.0 / np.sqrt(norm)

    def separability(self) -> dict:
        """{fault name: d'_j = sqrt(s_j^T C_s^-1 s_j)} in hypothesis order."""
        self._check_fitted()
        s = self._whiten(self._stats, self.signatures)
        return dict(zip(self.names[1:], np.sqrt(np.sum(s ** 2, axis=1)).tolist()))

    def summary(self) -> dict:
        """The detector's settings and fit, JSON-ready."""
        self._check_fitted()
        return {'harmonics': self.harmonics, 'window_revs': self.window_revs,
                'features': self.n_features, 'design_p_fa': self.p_fa,
                'threshold': self.threshold, 'threshold_rule': self.threshold_rule,
                'shrinkage': self._stats['shrinkage'],
                'shrinkage_rule': 'schaefer_strimmer' if self.shrinkage_rule == 'auto' else 'fixed',
                'identification': self.identification, 'training_runs': self.n_runs_fit,
                'training_incomplete_dropped': self.n_incomplete_dropped,
                'degrees_of_freedom': self._stats['dof'],
                'regressors_given': self.n_regressors_given,
                'regressors_used': self.regressors_used.tolist(),
                'separability': self.separability()}
