"""The onset of a fault that starts during a run: Page's CUSUM on the per-revolution
log-likelihood ratio of each fault hypothesis against the healthy one (docs/method.md 4.4,
E28, E29). ROS-free.

Per revolution n (tacho-aligned, core/decisions.py) and fault j, with the bank's summed
log-likelihoods of the revolution (E8 summed over its samples, the prior and the floor left
out, as E19 does for a run),

    lambda_j,n = sum_{t in n} (log f_j(t) - log f_0(t))
    g_j,n      = max(0, g_j,n-1 + lambda_j,n - delta),  g_j,-1 = 0                 (E28)

delta >= 0 the drift (0: the plain likelihood-ratio CUSUM). The alarm is the first revolution
where some g_j,n >= h (several at once: the largest, ties to the lowest bank index); the
estimated onset is the revolution after the last one at which that g_j was 0, i.e. the
maximum-likelihood change point of the revolutions so far (E29). The threshold h comes from
a false-alarm rate per flight hour (``design_threshold``): the average run length to a false
alarm of each CUSUM (``cusum_arl``, the Brook-Evans Markov chain on a Gaussian fit of the
healthy increments lambda_j), the faults' rates summed (a union bound).

``OnsetDetector`` is the streaming form (the MMAE node's): one ``update`` per revolution.
``cusum_path`` is the batch form over many runs (the study's), the same arithmetic.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy import special

from hums_mmae.core.errors import DimensionError, ParameterError


def revolutions_per_hour(rotor_speed_rad_s: float | None = None) -> float:
    """Rotor revolutions per flight hour at rotor_speed (rad/s); None: the rotor parameters'
    design speed (hums_truth RotorParams, 34 rad/s: 19 480 per hour)."""
    if rotor_speed_rad_s is None:
        from hums_truth.params import RotorParams
        rotor_speed_rad_s = RotorParams.load().rotor_speed
    omega = _finite_scalar("rotor_speed_rad_s", rotor_speed_rad_s, 0.0, low_open=True)
    return 3600.0 * omega / (2.0 * math.pi)

H_RESOLUTION = 1e-3  # nats: design_threshold's absolute resolution


@dataclasses.dataclass(frozen=True)
class OnsetEstimate:
    """A CUSUM alarm (E28) and the onset it estimates (E29)."""
    hypothesis: str            # the fault whose CUSUM crossed
    onset_revolution: int      # estimated first damaged revolution (0-based within the run)
    onset_stamp_ns: int        # stamp of that revolution's first sample
    alarm_revolution: int      # revolution at which the CUSUM crossed its threshold
    alarm_stamp_ns: int
    statistic: float           # the CUSUM value at the alarm

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _finite_scalar(name, value, low, low_open=False):
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(value) or value < low or (low_open and value == low):
        bound = f"> {low}" if low_open else f">= {low}"
        raise ParameterError(f"{name} must be finite and {bound}, got {value}")
    return value


class OnsetDetector:
    """Page's CUSUM per fault hypothesis on the revolution's log-likelihood ratio (E28) and
    the onset estimate of its first alarm (E29).

    ``update`` returns None until a CUSUM crosses ``threshold``, then the alarm's
    OnsetEstimate, and the same estimate at every later revolution (latched) until ``reset``;
    the statistics keep running after the alarm (``statistics``). Revolutions must increase
    (gaps are allowed: a revolution the caller could not sum is left out; the onset is then
    the first revolution fed after the last zero)."""

    def __init__(self, hypotheses: Sequence[str], healthy: str, threshold: float,
                 drift: float = 0.0):
        names = tuple(hypotheses)
        if len(names) < 2 or not all(isinstance(n, str) and n for n in names):
            raise ParameterError(f"hypotheses must be >= 2 non-empty names, got {hypotheses!r}")
        if len(set(names)) != len(names):
            raise ParameterError(f"hypotheses must be distinct, got {names}")
        if healthy not in names:
            raise ParameterError(f"healthy {healthy!r} is not one of the hypotheses {names}")
        self.hypotheses = names
        self.healthy = healthy
        self.healthy_index = names.index(healthy)
        self.fault_indices = tuple(j for j in range(len(names)) if j != self.healthy_index)
        self.threshold = _finite_scalar("threshold", threshold, 0.0, low_open=True)
        self.drift = _finite_scalar("drift", drift, 0.0)
        self.reset()

    @property
    def faults(self) -> tuple:
        return tuple(self.hypotheses[j] for j in self.fault_indices)

    def reset(self) -> None:
        """Back to no evidence: every statistic 0, no alarm, no revolution seen."""
        n_faults = len(self.fault_indices)
        self._g = np.zeros(n_faults)
        self._start_rev = np.full(n_faults, -1, dtype=np.int64)  # first revolution after a zero
        self._start_stamp = np.zeros(n_faults, dtype=np.int64)
        self._last_rev = None
        self._last_stamp = None
        self._estimate = None

    @property
    def statistics(self) -> dict:
        """fault name -> g_j after the last revolution (E28)."""
        return {name: float(g) for name, g in zip(self.faults, self._g)}

    @property
    def estimate(self) -> OnsetEstimate | None:
        """The latched alarm's estimate, or None."""
        return self._estimate

    @property
    def last_revolution(self) -> int | None:
        return self._last_rev

    def update(self, revolution: int, first_stamp_ns: int,
               log_likelihood: np.ndarray) -> OnsetEstimate | None:
        """log_likelihood: the revolution's summed log-likelihood per hypothesis (in the bank's
        order)."""
        if isinstance(revolution, bool) or int(revolution) != revolution or revolution < 0:
            raise ParameterError(f"revolution must be an integer >= 0, got {revolution!r}")
        if isinstance(first_stamp_ns, bool) or int(first_stamp_ns) != first_stamp_ns:
            raise ParameterError(f"first_stamp_ns must be an integer, got {first_stamp_ns!r}")
        revolution, first_stamp_ns = int(revolution), int(first_stamp_ns)
        if self._last_rev is not None and revolution <= self._last_rev:
            raise ParameterError(f"revolutions must increase: got {revolution} after "
                                 f"{self._last_rev} (reset() starts again)")
        if self._last_stamp is not None and first_stamp_ns <= self._last_stamp:
            raise ParameterError(f"stamps must increase: got {first_stamp_ns} ns after "
                                 f"{self._last_stamp} ns")
        ll = np.asarray(log_likelihood, dtype=float)
        if ll.shape != (len(self.hypotheses),):
            raise DimensionError(f"log_likelihood must have shape ({len(self.hypotheses)},) "
                                 f"(hypotheses {self.hypotheses}), got {ll.shape}")
        if not np.isfinite(ll).all():
            raise ParameterError(f"log_likelihood must be finite, got {ll}")
        increment = ll[list(self.fault_indices)] - ll[self.healthy_index] - self.drift
        was_zero = self._g <= 0.0
        self._g = np.maximum(0.0, self._g + increment)
        starting = was_zero & (self._g > 0.0)
        self._start_rev[starting] = revolution
        self._start_stamp[starting] = first_stamp_ns
        self._last_rev, self._last_stamp = revolution, first_stamp_ns
        if self._estimate is None:
            crossed = self._g >= self.threshold
            if crossed.any():
                k = int(np.argmax(np.where(crossed, self._g, -np.inf)))  # ties: lowest index
                self._estimate = OnsetEstimate(
                    hypothesis=self.faults[k], onset_revolution=int(self._start_rev[k]),
                    onset_stamp_ns=int(self._start_stamp[k]), alarm_revolution=revolution,
                    alarm_stamp_ns=first_stamp_ns, statistic=float(self._g[k]))
        return self._estimate


def revolution_log_likelihoods(log_lik, samples_per_rev: int, phase0: int = 0) -> np.ndarray:
    """Sum of log f_j over each complete tacho revolution (core/decisions.revolution_layout):
    log_lik (runs, samples, J) -> (runs, revs, J). A predict-only sample's log f is 0 (the
    bank's), so it adds nothing."""
    from hums_mmae.core.decisions import revolution_layout

    log_lik = np.asarray(log_lik, dtype=float)
    if log_lik.ndim != 3:
        raise DimensionError(f"log_lik must have shape (runs, samples, J), got {log_lik.shape}")
    layout = revolution_layout(log_lik.shape[1], samples_per_rev, phase0)
    stop = layout.first_sample + layout.n_revs * samples_per_rev
    return log_lik[:, layout.first_sample:stop].reshape(
        log_lik.shape[0], layout.n_revs, samples_per_rev, log_lik.shape[2]).sum(axis=2)


@dataclasses.dataclass(frozen=True)
class CusumPath:
    """E28 over whole runs (``cusum_path``): every fault's statistic and its alarm."""
    statistic: np.ndarray       # (runs, revs, J - 1) g_j,n
    alarm_revolution: np.ndarray  # (runs,) first n with max_j g_j,n >= h; -1: none
    hypothesis: np.ndarray      # (runs,) index into the faults of the alarm; -1: none
    onset_revolution: np.ndarray  # (runs,) E29; -1: no alarm


def cusum_path(rev_log_lik, healthy: int, threshold: float, drift: float = 0.0) -> CusumPath:
    """The batch form of OnsetDetector (the same arithmetic, revolutions 0..revs-1 of every
    run): rev_log_lik (runs, revs, J) summed per revolution; faults are the other indices in
    order."""
    ll = np.asarray(rev_log_lik, dtype=float)
    if ll.ndim != 3 or ll.shape[2] < 2:
        raise DimensionError(f"rev_log_lik must have shape (runs, revs, J >= 2), got {ll.shape}")
    if not np.isfinite(ll).all():
        raise ParameterError("rev_log_lik must be finite")
    n_runs, n_revs, n_hyp = ll.shape
    if not 0 <= int(healthy) < n_hyp:
        raise ParameterError(f"healthy index {healthy} out of range for J = {n_hyp}")
    threshold = _finite_scalar("threshold", threshold, 0.0, low_open=True)
    drift = _finite_scalar("drift", drift, 0.0)
    faults = [j for j in range(n_hyp) if j != int(healthy)]
    inc = ll[:, :, faults] - ll[:, :, [int(healthy)]] - drift
    g = np.zeros((n_runs, n_revs, len(faults)))
    start = np.full((n_runs, n_revs, len(faults)), -1, dtype=np.int64)
    prev = np.zeros((n_runs, len(faults)))
    prev_start = np.full((n_runs, len(faults)), -1, dtype=np.int64)
    for n in range(n_revs):
        cur = np.maximum(0.0, prev + inc[:, n])
        prev_start = np.where((prev <= 0.0) & (cur > 0.0), n, prev_start)
        g[:, n], start[:, n] = cur, prev_start
        prev = cur
    alarm = np.full(n_runs, -1, dtype=np.int64)
    hyp = np.full(n_runs, -1, dtype=np.int64)
    onset = np.full(n_runs, -1, dtype=np.int64)
    crossed = g >= threshold
    any_rev = crossed.any(axis=2)
    for r in np.flatnonzero(any_rev.any(axis=1)):
        n = int(np.argmax(any_rev[r]))
        k = int(np.argmax(np.where(crossed[r, n], g[r, n], -np.inf)))
        alarm[r], hyp[r], onset[r] = n, k, start[r, n, k]
    return CusumPath(statistic=g, alarm_revolution=alarm, hypothesis=hyp, onset_revolution=onset)


# ------------------------------------------------------------------- a ramp's mean path (E40)
def ramp_fractions(ramp_revs: int, revs: int) -> np.ndarray:
    """(revs,) a_n, the fraction of the fault's change the truth carries in revolution n from
    the onset (hums_truth rigid/onset.py: c (n + 1) / M over M = ramp_revs revolutions, then c;
    a step is M = 1)."""
    return np.minimum(1.0, (np.arange(revs) + 1.0) / max(1, int(ramp_revs)))


def expected_cusum_delay(divergence: float, drift: float, threshold: float, ramp_revs: int,
                         revs: int):
    """The CUSUM's (E28) delay in revolutions from the onset (1: the onset revolution) on the
    mean path of E40, E[lambda_n] = (2 a_n - 1) D: the bank's own linear model, whose fault
    hypothesis is the full change while the truth carries a fraction a_n of it (ramp_fractions);
    D the revolution's divergence of the fault from the baseline (minus the healthy increments'
    mean on the ideal truth). None if the mean path does not reach the threshold within revs.
    A ramp's revolutions below half the change are evidence against the fault (g stays at 0):
    the alarm waits for a_n > 1/2. The mean increments do not decrease with n (a_n does not),
    so once positive they stay so and g_n is the running sum of their positive parts."""
    increments = (2.0 * ramp_fractions(ramp_revs, revs) - 1.0) * divergence - drift  # E40, E28
    reached = np.flatnonzero(np.cumsum(np.maximum(0.0, increments)) >= threshold)
    return int(reached[0]) + 1 if reached.size else None


# ---------------------------------------------------------------------- threshold design (E29)
def _validated_gaussian(mean, sd):
    mean = _finite_scalar("mean", mean, -math.inf)
    sd = _finite_scalar("sd", sd, 0.0, low_open=True)
    return mean, sd


def cusum_arl(threshold: float, mean: float, sd: float, drift: float = 0.0,
              n_states: int = 200) -> float:
    """Average run length (revolutions, from g = 0) of one CUSUM (E28) whose increments
    lambda are i.i.d. N(mean, sd^2) (the healthy increments' fit): the Brook-Evans (1972)
    Markov chain. [0, h) is cut into ``n_states`` cells, the statistic sits at a cell's centre
    (the first at 0, the reflecting bound); P_ab is the probability of going from cell a to
    cell b in one revolution (b = 0 takes the whole mass below the first cell's upper edge),
    and the ARL from 0 is the first entry of (I - P)^-1 1. Exact as n_states -> infinity (the
    chain's discretisation error is O(1/n_states); tests/core/test_core_onset.py holds it to
    a simulation). An ARL above 1e15 revolutions (an increment mean far below 0: (I - P) singular to
    working precision) is returned as inf."""
    h = _finite_scalar("threshold", threshold, 0.0, low_open=True)
    mean, sd = _validated_gaussian(mean, sd)
    drift = _finite_scalar("drift", drift, 0.0)
    n_states = int(n_states)
    if n_states < 10:
        raise ParameterError(f"n_states must be >= 10, got {n_states}")
    mu = mean - drift
    w = h / (n_states - 0.5)  # the last cell's upper edge is h
    centres = np.arange(n_states) * w  # cell 0 at the reflecting bound 0
    upper = (np.arange(n_states) + 0.5) * w
    lower = np.concatenate(([-np.inf], upper[:-1]))
    # P(x + lambda in [lower_b, upper_b)), lambda ~ N(mu, sd^2), via the normal cdf
    arg_hi = (upper[None, :] - centres[:, None] - mu) / sd
    arg_lo = (lower[None, :] - centres[:, None] - mu) / sd
    p = special.ndtr(arg_hi) - special.ndtr(arg_lo)
    # the part beyond h (the alarm) leaves the chain
    system = np.eye(n_states) - p
    try:
        arl = np.linalg.solve(system, np.ones(n_states))
    except np.linalg.LinAlgError:
        return math.inf
    value = float(arl[0])
    if not math.isfinite(value) or value <= 0 or value > 1e15:
        return math.inf  # beyond working precision: no false alarm in any flight
    return value


def false_alarms_per_hour(threshold: float, means, sds, drift: float = 0.0,
                          revs_per_hour: float | None = None) -> float:
    """The design false-alarm rate of ``design_threshold``: sum over the faults' CUSUMs of
    revs_per_hour / ARL_j(h) (a union bound: a false alarm of any fault is one);
    revs_per_hour None: ``revolutions_per_hour()`` at the design rotor speed."""
    if revs_per_hour is None:
        revs_per_hour = revolutions_per_hour()
    means, sds = np.atleast_1d(np.asarray(means, float)), np.atleast_1d(np.asarray(sds, float))
    if means.shape != sds.shape or means.ndim != 1:
        raise DimensionError(f"means and sds must be 1-D of one size, got {means.shape}, "
                             f"{sds.shape}")
    rate = 0.0
    for mean, sd in zip(means, sds):
        rate += revs_per_hour / cusum_arl(threshold, mean, sd, drift)
    return rate


def design_threshold(means, sds, rate_per_hour: float, drift: float = 0.0,
                     revs_per_hour: float | None = None, h_max: float = 1e4) -> float:
    """The smallest h whose design false-alarm rate (``false_alarms_per_hour``: Brook-Evans
    ARL of each fault's CUSUM on a Gaussian fit N(mean_j, sd_j^2) of its healthy increments,
    summed over the faults) is at most ``rate_per_hour`` (bisection to 1e-3 relative, or to
    H_RESOLUTION nats: increments so far below 0 that any h > 0 meets the rate give h of
    that order, an alarm at the first revolution whose ratio favours a fault).

    The Gaussian fit is a model of the healthy increments' tail, which sets a long flight's
    rate; a study checks it against flights long enough to count false alarms at a lower h
    (docs/method.md 8, case 11)."""
    rate = _finite_scalar("rate_per_hour", rate_per_hour, 0.0, low_open=True)
    rph = _finite_scalar("revs_per_hour", revolutions_per_hour() if revs_per_hour is None
                         else revs_per_hour, 0.0, low_open=True)
    h_max = _finite_scalar("h_max", h_max, 0.0, low_open=True)

    def fa(h):
        return false_alarms_per_hour(h, means, sds, drift, rph)

    lo, hi = 0.0, 1.0
    while fa(hi) > rate:
        lo, hi = hi, 2.0 * hi
        if hi > h_max:
            raise ParameterError(f"no threshold below h_max = {h_max} reaches {rate} false "
                                 f"alarms per hour (the increments' mean is not below 0?)")
    while hi - lo > max(1e-3 * hi, H_RESOLUTION):  # an increment mean far below 0: h -> 0
        mid = 0.5 * (lo + hi)
        if fa(mid) > rate:
            lo = mid
        else:
            hi = mid
    return hi
