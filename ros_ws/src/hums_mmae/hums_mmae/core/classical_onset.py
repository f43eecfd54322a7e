"""The classical HUMS detector for a fault that starts during a flight, and the separability
bound of its per-revolution features (docs/method.md 4.4, E41; case 11). ROS-free.

The classical detector of 5.1 (core/classical.py: per channel the harmonics 0..H of a
synchronous average, the rotor speed regressed out, a shrunk covariance learnt from healthy
data, the fault signatures s_j from the filters' own models) taken one revolution at a time:

- **features of revolution n**: core/classical's features of that one revolution (its TSA
  over a window of one revolution), x_n; the regressor is the revolution's own tacho-measured
  rotor speed (``revolution_rotor_speeds``, in rad/s: the fit's test for a constant regressor
  is relative to its size, and a deviation from the nominal speed on the ideal truth is
  rounding noise of 1e-15 that a regression would blow up), dropped by the fit where it is
  constant (the ideal truth);
- **fit**: mu, the regression and C (Schaefer-Strimmer shrunk) from healthy revolutions, each
  revolution one observation (ClassicalDetector.fit on the revolutions as runs of one
  revolution);
- **the revolution's log-likelihood ratio** of fault j against healthy, the Gaussian one with
  the known shift s_j,

      l_j,n = s_j^T C^-1 (x_n - mu) - s_j^T C^-1 s_j / 2  =  (D_0,n - D_j,n) / 2,

  D_j,n = (e_n - s_j)^T C^-1 (e_n - s_j) the detector's fixed-amplitude distances (D_0 = d^2),
  so the increments are ClassicalDetector.decide's own, never recomputed here. A CUSUM (E28)
  on l_j,n is the onset detector (study/onset.py designs its threshold and drift as the bank's).

**The separability bound (E41).** With d'_j = sqrt(s_j^T C^-1 s_j) per revolution, a detector
that knows the shift and sees independent revolutions has increments l_j,n ~ N(+-d'^2/2, d'^2)
(damaged / healthy): the optimal change detector is the CUSUM on them (Lorden 1971, Moustakides
1986), whose average run length to a false alarm is at least e^h, so h = log(ARL) with ARL =
R / F (R revolutions per flight hour, F the design rate) meets F, and whose delay is, on the
mean path of E40 with divergence D_j = d'^2/2 and no drift,

      n*_j = min{n >= 1 : sum_{i=1..n} (2 a_i - 1) d'_j^2 / 2 >= log(R / F)}             (E41)

(a step: ceil(2 log(R / F) / d'_j^2), at least 1). Its assumption: the revolutions'
features are independent (the healthy l_j's lag-1 autocorrelation is measured beside it:
``lag1_autocorrelation``); positively correlated revolutions carry less information than E41
counts.
"""
from __future__ import annotations

import math

import numpy as np

from hums_mmae.core.classical import DEFAULT_HARMONICS, ClassicalDetector, complete_runs, run_features
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.onset import expected_cusum_delay

SPEED_REGRESSOR = 'revolution_tacho_rotor_speed_rad_s'


def _as_revolutions(z, samples_per_rev: int) -> tuple:
    """(runs, samples, m) -> ((runs * revs, N, m) the whole revolutions from the run's first
    sample (phase 0, core/decisions.revolution_layout), runs, revs)."""
    z = np.asarray(z, dtype=float)
    if z.ndim != 3:
        raise DimensionError(f'runs must be (runs, samples, channels), got shape {z.shape}')
    n = int(samples_per_rev)
    revs = z.shape[1] // n
    if revs < 1:
        raise ParameterError(f'a run of {z.shape[1]} samples has no whole revolution of {n}')
    return z[:, :revs * n].reshape(z.shape[0] * revs, n, z.shape[2]), z.shape[0], revs


def revolution_features(z, samples_per_rev: int, harmonics: int = DEFAULT_HARMONICS):
    """(runs, samples, m) -> (runs, revs, m (2H + 1)): core/classical.run_features of each
    whole revolution alone."""
    per_rev, runs, revs = _as_revolutions(z, samples_per_rev)
    return run_features(per_rev, samples_per_rev, harmonics).reshape(runs, revs, -1)


def revolution_rotor_speeds(sample_times_s, samples_per_rev: int) -> np.ndarray:
    """(runs, samples) sample times [s] (TruthRecord.sample_times: the tacho-locked sampling)
    -> (runs, revs) each whole revolution's mean rotor speed [rad/s] from its own first and last
    sample, 2 pi (N - 1) / (N (t_N-1 - t_0)): every revolution of a run, the last included
    (a pulse-to-pulse speed would need the pulse after the run)."""
    t = np.asarray(sample_times_s, dtype=float)
    n = int(samples_per_rev)
    if t.ndim != 2 or t.shape[1] < n:
        raise DimensionError(f'sample times must be (runs, samples >= {n}), got {t.shape}')
    revs = t.shape[1] // n
    per = t[:, :revs * n].reshape(t.shape[0], revs, n)
    span = per[:, :, -1] - per[:, :, 0]
    if not np.all(np.isfinite(span) & (span > 0)):
        raise ParameterError('sample times must increase within every revolution')
    return 2.0 * math.pi * (n - 1) / (n * span)


class ClassicalOnsetDetector:
    """Per-revolution log-likelihood ratios l_j,n of the classical detector (module doc).

    signatures: {fault name: (N, m) y*_j - y*_0} in hypothesis order (study/classical.
    model_signatures)."""

    def __init__(self, signatures: dict, samples_per_rev: int, *, channels=None,
                 harmonics: int = DEFAULT_HARMONICS, shrinkage: float | str = 'auto',
                 baseline_name: str = 'baseline'):
        # 'fixed': the distances D_j at the signatures' modelled amplitude (the known shift)
        self.detector = ClassicalDetector(signatures, samples_per_rev, channels=channels,
                                          harmonics=harmonics, window_revs=1,
                                          shrinkage=shrinkage, identification='fixed',
                                          baseline_name=baseline_name)
        self.samples_per_rev = self.detector.samples_per_rev
        self.names = self.detector.names

    def _regressors(self, rotor_speed, runs: int, revs: int):
        if rotor_speed is None:
            return None
        w = np.asarray(rotor_speed, dtype=float)
        if w.shape != (runs, revs):
            raise DimensionError(f'rotor_speed must be (runs, revs) = ({runs}, {revs}), got '
                                 f'{w.shape}')
        return w.reshape(runs * revs, 1)

    def fit(self, z, rotor_speed=None) -> ClassicalOnsetDetector:
        """Learn mu, the regression on the revolution's rotor speed (runs, revs) [rad/s] (None:
        none) and C from the whole revolutions of healthy runs z (runs, samples, m); a
        revolution with a missing sample is left out (ClassicalDetector.fit)."""
        per_rev, runs, revs = _as_revolutions(z, self.samples_per_rev)
        self.detector.fit(per_rev, self._regressors(rotor_speed, runs, revs))
        self.training_revolutions = self.detector.n_runs_fit
        return self

    def log_likelihood_ratios(self, z, rotor_speed=None) -> np.ndarray:
        """(runs, revs, J - 1) l_j,n of every whole revolution of runs z (module doc); a
        revolution with a missing sample has l = 0 (no evidence, as a predict-only sample
        adds nothing to the bank's E8 sum)."""
        per_rev, runs, revs = _as_revolutions(z, self.samples_per_rev)
        reg = self._regressors(rotor_speed, runs, revs)
        keep = complete_runs(per_rev, self.samples_per_rev, 1)
        out = np.zeros((runs * revs, len(self.names) - 1))
        if keep.any():
            dec = self.detector.decide(per_rev[keep], None if reg is None else reg[keep])
            out[keep] = 0.5 * (dec.distances[:, :1] - dec.distances[:, 1:])
        return out.reshape(runs, revs, -1)

    def separability(self) -> dict:
        """{fault: d'_j} per revolution (ClassicalDetector.separability)."""
        return self.detector.separability()

    def summary(self) -> dict:
        """The fit (ClassicalDetector.summary) without the run detector's chi-square threshold
        and identification rule, which the onset detector does not use (its CUSUM's
        threshold is designed by the caller)."""
        out = {k: v for k, v in self.detector.summary().items()
               if k not in ('threshold', 'threshold_rule', 'design_p_fa', 'identification')}
        out.update(training_revolutions=self.training_revolutions,
                   regressors=[SPEED_REGRESSOR])
        return out


def arl_threshold(rate_per_hour: float, revs_per_hour: float) -> float:
    """E41's threshold log(ARL), ARL = revs_per_hour / rate_per_hour revolutions between false
    alarms: the likelihood-ratio CUSUM's ARL is at least e^h (Lorden 1971)."""
    for name, v in (('rate_per_hour', rate_per_hour), ('revs_per_hour', revs_per_hour)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f'{name} = {v!r}: finite and > 0')
    arl = revs_per_hour / rate_per_hour
    if arl <= 1.0:
        raise ParameterError(f'{rate_per_hour} false alarms per hour at {revs_per_hour} '
                             'revolutions per hour is one per revolution or more: no CUSUM')
    return math.log(arl)


def onset_delay_bound(d_prime: float, rate_per_hour: float, revs_per_hour: float,
                      ramp_revs: int = 1, revs: int | None = None):
    """E41's delay n*_j (revolutions from the onset, at least 1) of fault j of separability
    d_prime per revolution; a ramp of ramp_revs revolutions (1: a step) as in E40. revs: the
    revolutions the run has after the onset (None beyond them); None: no limit (None only for
    d' = 0, a fault no detector can see)."""
    if not (isinstance(d_prime, (int, float)) and math.isfinite(d_prime) and d_prime >= 0):
        raise ParameterError(f'd_prime = {d_prime!r}: finite and >= 0')
    h = arl_threshold(rate_per_hour, revs_per_hour)
    divergence = 0.5 * d_prime ** 2
    if revs is None:
        if divergence == 0.0:
            return None
        revs = int(ramp_revs) + int(math.ceil(h / divergence)) + 1   # the mean path is there
    return expected_cusum_delay(divergence, 0.0, h, ramp_revs, int(revs))


def lag1_autocorrelation(x, within_runs: bool = False) -> np.ndarray:
    """(runs, revs, k) -> (k,) the lag-1 autocorrelation over revolutions of each column,
    pooled over the runs about the column's pooled mean, or with within_runs about each run's
    own mean (a flight-constant offset, e.g. its flight condition's, then adds nothing)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 3 or x.shape[1] < 2:
        raise DimensionError(f'x must be (runs, revs >= 2, k), got {x.shape}')
    c = x - (x.mean(axis=1, keepdims=True) if within_runs else x.mean(axis=(0, 1)))
    num = (c[:, 1:] * c[:, :-1]).sum(axis=(0, 1))
    den = (c * c).sum(axis=(0, 1))
    return num / np.where(den > 0, den, np.inf)
