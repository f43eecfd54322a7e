"""The classical HUMS trend and the trend's bound beside the bank's (issue 31; docs/method.md
4.3, E43 and E44).

The bank's trend takes each flight's severity from the sub-bank's likelihood profile (E21-E23).
Two other per-flight measurements of the same runs feed the SAME tracker (core/trend.py, E24-E26,
E32-E33, E39), so that only the per-flight estimate differs between the three columns of a
campaign:

- **classical** (E43): a fielded HUMS's condition indicator as a severity. The run's features
  are the classical detector's (core/classical.py, 5.1: harmonics 0..H of each channel's
  synchronous average, the tacho's mean rotor speed regressed out, mu and the shrunk covariance
  C_s learnt from healthy runs); a fault's indicator is the generalised-least-squares amplitude
  of e = f - mu along the fault's signature s_j (the filters' own, y*_j - y*_0 at the bank's
  change c_j), scaled to the fault's change,

      c_hat = c_j s_j^T C_s^-1 e / (s_j^T C_s^-1 s_j),   sd = c_j / sqrt(s_j^T C_s^-1 s_j)   (E43)

  unbiased with that sd when e ~ N((c / c_j) s_j, C_s), i.e. when the signature is linear in
  the change and C_s is the runs' covariance; a flight's estimate is the precision-weighted
  mean of its runs' (`flight_means`).
- **bound** (E44): the best unbiased per-flight estimate those features allow. A run's Fisher
  information about c is (d'_j / c_j)^2 (d'_j = sqrt(s_j^T C_s^-1 s_j), the signature linear in
  c), a flight's the sum over its runs, so the Cramer-Rao sd of a flight of k runs is
  c_j / (d'_j sqrt(k)), and the bound's measurement is the flight's true change (the mean of its
  runs' changes) plus Gaussian noise of that sd (`cramer_rao_measurements`): what an efficient
  estimator on the features gives, with no model error and no flight-condition bias.
- **innovation** (E46): E43's GLS amplitude on E36's features instead of the raw signals' (the
  harmonics 0..H of the TSA of the baseline filter's whitened innovations, the filters' known
  inputs and gust states applied: core/innovation_decision.py), with E37's mu and shrunk
  covariance C_s learnt from the same healthy calibration runs and the fault's innovation
  signature s_j at the bank's change c_j (innovation_signatures),

      c_hat = c_j s_j^T C_s^-1 e / (s_j^T C_s^-1 s_j),   sd = c_j / d'_j,   e = f - mu   (E46)

  d'_j E36's separability; a flight's estimate again the precision-weighted mean of its runs'.

ROS-free (numpy).
"""
from __future__ import annotations

import numpy as np

from hums_mmae.core.classical import ClassicalDetector
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.innovation_decision import _shrunk_fit, _whiten


def _bank_changes(faults, bank_changes: dict, equation: str) -> tuple:
    """({fault: c_j}, (J-1,) c_j in faults' order): the bank's change of every fault, > 0 (the
    signatures of E43 and E46 are scaled to it)."""
    missing = [f for f in faults if f not in bank_changes]
    if missing:
        raise ParameterError(f'no bank change for {", ".join(missing)}: the signatures are '
                             f'scaled to it ({equation})')
    changes = {f: float(bank_changes[f]) for f in faults}
    bad = [f for f, c in changes.items() if not (np.isfinite(c) and c > 0)]
    if bad:
        raise ParameterError(f'bank change of {", ".join(bad)} must be > 0 ({equation} scales '
                             'to it)')
    return changes, np.array([changes[f] for f in faults])


class ClassicalSeverity:
    """E43 on a fitted ClassicalDetector whose signatures are the bank's hypotheses at the
    changes `bank_changes` ({fault: c_j > 0}; every fault of the detector)."""

    def __init__(self, detector: ClassicalDetector, bank_changes: dict):
        self.detector = detector
        self.faults = tuple(detector.names[1:])
        self.bank_changes, self._scale = _bank_changes(self.faults, bank_changes, 'E43')

    def run_estimates(self, features, regressors=None) -> tuple:
        """(changes (runs, J-1), sds (J-1,)) of E43 in the faults' changes, columns in
        self.faults order."""
        a, sd = self.detector.signature_amplitudes(features, regressors)
        return a * self._scale, sd * self._scale

    def fisher_per_run(self) -> dict:
        """{fault: (d'_j / c_j)^2}, a run's Fisher information about the change (E44)."""
        d = self.detector.separability()
        return {f: float((d[f] / self.bank_changes[f]) ** 2) for f in self.faults}

    def mean_estimate(self, shifts) -> np.ndarray:
        """E43's expected change (per fault) for runs whose features' mean is mu + shift
        (shifts (n, p)): E43 is linear in the features, so the mean is E43 of the shift
        (its value at mu removed). With the shifts of a fault's signature at other changes it
        measures E43's bias where the signature is not linear in the change."""
        shifts = np.atleast_2d(np.asarray(shifts, dtype=float))
        r = np.zeros((shifts.shape[0], self.detector.n_regressors_given))
        zero = np.zeros_like(shifts)
        return self.run_estimates(shifts, r)[0] - self.run_estimates(zero, r)[0]


class InnovationSeverity:
    """E46: the GLS amplitude of E36's innovation features along each fault's innovation
    signature, scaled to the bank's change. mu, the features' scales and the Cholesky factor of
    their shrunk correlation are E37's (innovation_decision._shrunk_fit, learn)."""

    def __init__(self, mean, scale, chol, signatures, faults, bank_changes: dict):
        self.mean, self.scale, self.chol = (np.asarray(a, dtype=float) for a in (mean, scale, chol))
        self.signatures = np.atleast_2d(np.asarray(signatures, dtype=float))
        self.faults = tuple(faults)
        p = self.mean.size
        if self.signatures.shape != (len(self.faults), p) or self.scale.shape != (p,) or \
                self.chol.shape != (p, p):
            raise DimensionError(f'E46: {len(self.faults)} faults and {p} features need '
                                 f'signatures ({len(self.faults)}, {p}), scale ({p},), chol '
                                 f'({p}, {p}); got {self.signatures.shape}, {self.scale.shape}, '
                                 f'{self.chol.shape}')
        self.bank_changes, self._scale = _bank_changes(self.faults, bank_changes, 'E46')
        self._white_sig = _whiten(self.signatures, self.scale, self.chol)   # L^-1 D^-1 s_j
        norm2 = np.sum(self._white_sig ** 2, axis=1)                          # s_j^T C_s^-1 s_j
        if np.any(norm2 <= 0.0):
            raise ParameterError('a fault signature is zero in the innovation features: E46 '
                                 'cannot measure it')
        self._norm2 = norm2

    @classmethod
    def learn(cls, healthy_features, signatures, faults, bank_changes: dict) -> InnovationSeverity:
        """From healthy runs' E36 features (K, p) (incomplete runs, NaN rows, left out): E37's
        mu and shrunk covariance (innovation_decision._shrunk_fit)."""
        f = np.asarray(healthy_features, dtype=float)
        if f.ndim != 2:
            raise DimensionError(f'healthy features must be (runs, p), got shape {f.shape}')
        f = f[np.isfinite(f).all(axis=1)]
        if f.shape[0] < 3:
            raise ParameterError(f'{f.shape[0]} complete healthy runs: E46 needs at least 3 for '
                                 'its covariance')
        mu, sd, chol, _ = _shrunk_fit(f)
        return cls(mu, sd, chol, signatures, faults, bank_changes)

    @classmethod
    def from_decision(cls, decision, faults, bank_changes: dict) -> InnovationSeverity:
        """E46 on a learnt E37 (core/innovation_decision.InnovationTSADecision): its mu, shrunk
        covariance and signatures (faults: its hypotheses 1..J-1 in order)."""
        return cls(decision.mean, decision.scale, decision.chol, decision.signatures, faults,
                   bank_changes)

    @property
    def separability(self) -> dict:
        """{fault: d'_j} of E36 in this fit."""
        return {f: float(np.sqrt(v)) for f, v in zip(self.faults, self._norm2)}

    def fisher_per_run(self) -> dict:
        """{fault: (d'_j / c_j)^2}, a run's Fisher information about the change in E36's
        features (E44's, of these features)."""
        return {f: float(v / self.bank_changes[f] ** 2) for f, v in zip(self.faults, self._norm2)}

    def run_estimates(self, features) -> tuple:
        """(changes (runs, J-1), sds (J-1,)) of E46 in the faults' changes, columns in
        self.faults order; a run whose features are not finite (its average misses a phase)
        a NaN row."""
        f = np.atleast_2d(np.asarray(features, dtype=float))
        if f.shape[1] != self.mean.size:
            raise DimensionError(f'{f.shape[1]} innovation features, E46 was learnt on '
                                 f'{self.mean.size}')
        out = np.full((f.shape[0], len(self.faults)), np.nan)
        ok = np.isfinite(f).all(axis=1)
        if ok.any():
            e = _whiten(f[ok] - self.mean, self.scale, self.chol)
            out[ok] = (e @ self._white_sig.T) / self._norm2 * self._scale
        return out, self._scale / np.sqrt(self._norm2)


def flight_means(values, sds, runs_per_flight: int) -> tuple:
    """(means, sds) per flight of consecutive runs: the precision-weighted mean of the runs'
    estimates, sum(v / sd^2) / sum(1 / sd^2), and its sd 1 / sqrt(sum(1 / sd^2))."""
    v = np.asarray(values, dtype=float)
    k = int(runs_per_flight)
    if v.ndim != 1 or k < 1 or v.size % k:
        raise DimensionError(f'{v.size} run estimates are not whole flights of {runs_per_flight}')
    s = np.broadcast_to(np.asarray(sds, dtype=float), v.shape)
    if not np.all(np.isfinite(s) & (s > 0)):
        raise ParameterError('run estimates\' sds must be finite and > 0')
    w = (1.0 / s ** 2).reshape(-1, k)
    return (np.sum(w * v.reshape(-1, k), axis=1) / w.sum(axis=1),
            1.0 / np.sqrt(w.sum(axis=1)))


def cramer_rao_measurements(run_changes, fisher_per_run: float, runs_per_flight: int,
                            rng) -> tuple:
    """(measured, sds) per flight of E44: the flight's true change (the mean of its runs'
    changes) plus N(0, sd^2), sd = 1 / sqrt(k I) the Cramer-Rao sd of k runs of information I
    each."""
    c = np.asarray(run_changes, dtype=float)
    k = int(runs_per_flight)
    if c.ndim != 1 or k < 1 or c.size % k:
        raise DimensionError(f'{c.size} run changes are not whole flights of {runs_per_flight}')
    if not (np.isfinite(fisher_per_run) and fisher_per_run > 0):
        raise ParameterError(f'Fisher information per run {fisher_per_run!r}: > 0')
    truth = c.reshape(-1, k).mean(axis=1)
    sd = 1.0 / np.sqrt(k * float(fisher_per_run))
    return truth + sd * rng.standard_normal(truth.size), np.full(truth.size, sd)
