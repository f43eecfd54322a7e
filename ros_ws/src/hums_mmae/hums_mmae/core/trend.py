"""The trend of a fault's severity across flights and the maintenance advisory (issue 31 item 3;
docs/method.md 4.3, E24-E26).

Per aircraft and fault, the per-flight severity estimates (core/severity.py: the change c and its
posterior sd) at their flight hours t_i feed a Kalman level-and-slope tracker:

    x = [c, c'],  x_i = [[1, dt], [0, 1]] x_{i-1} + w,
    cov(w) = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]                        (E24)
    y_i = c_hat_i = [1, 0] x_i + e_i,   var(e_i) = k sd_i^2            (E25)

(k >= 1: the mean normalised innovation square of the flights so far when above 1, covariance
matching: the realistic truth's estimates scatter more than their posteriors say, docs/method.md
4.2.)
(q the rate's random-walk intensity, change^2 / h^3). The time to a limit L from the state's
Gaussian N(x, P) is T = (L - c) / c' for c' > 0 (never otherwise), and its interval the
quantiles of T over draws of the state (seeded, fixed count):

    T_q = quantile_q{ (L - c_s) / c'_s : (c_s, c'_s) ~ N(x, P) }, T = inf where c'_s <= 0   (E26)

**The hinge (E32-E33, the default model).** A fault grows from an onset after flat flights; one
straight line through both lags the growth. HingeTracker keeps one hypothesis per onset (flat;
growing from before the first flight, i.e. the line; growing from between two flights: flat up
to the earlier, then E24 with the rate's covariance restarted), each scored by its prequential
likelihood

    l_tau = sum_i log N(c_hat_i - c^-_i; 0, P^-_cc,i + k_i sd_i^2)          (E32)

(k_i E25's covariance matching from the flights before i, per hypothesis), weighted by a prior
of a constant onset rate lambda per flight hour,

    w_tau ~ pi(tau) exp(l_tau),  pi(onset in (t_{j-1}, t_j]) = S(t_{j-1}) (1 - e^{-lambda dt_j}),
    pi(flat) = S(t_n),  S(t) = (1 - p_0) e^{-lambda (t - t_1)}                (E33)

and E26 is taken over the mixture (the draws shared out by w_tau; the flat hypothesis never
reaches the limit).

**The measurement (E38) and exponential laws (E39).** A flight's c_hat_i, sd_i of E25 are E23's
median and the posterior's sd (`measurement='posterior'`, the default) or the flight profile's
own Gaussian fit (`'likelihood'`, core/severity.py `likelihood_fit`, E38; trend_measurements);
with `flight_sd='curvature'` sd_i is E45's instead, the flight profile's curvature at a fixed
change (core/severity.py `curvature_sd`), which does not follow the estimate.
A flight's profile is its runs' summed (E21, `flight_combination='sum'`, the default) or E49's
(`'huber'`: each run tempered by a Huber weight of its leave-one-out residual against the
flight's other runs, core/severity.py `huber_flight_profile`; combine_flight_runs).
Beside the straight growth of E24 every growing hypothesis of the hinge comes in exponential
laws c' = r, r' = r / tau, one per time constant tau of `growth_time_constants_h`:

    x_i = [[1, tau (e^{dt/tau} - 1)], [0, e^{dt/tau}]] x_{i-1} + w_i,
    T = tau ln(1 + (L - c) / (c' tau))                                          (E39)

(w_i as E24's; E33's prior of a growing hypothesis split: 1 - p_e the line, p_e / n each law).

**Advisory.** Raised at a flight when the fault is growing beyond doubt (P(c' > 0) >=
`growth_probability`) and the median time to the limit is within `horizon_h`; once raised it
stays raised (the maintainer acts on it). Its text says the level with its 90 % interval, the
rate per 10 h and the time to the limit with its 90 % interval.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from hums_mmae.core import severity as sv
from hums_mmae.core.errors import ParameterError

Z90 = 1.6448536269514722          # the 95 % normal quantile: a 90 % two-sided interval
DRAWS = 4000
MEASUREMENTS = ('posterior', 'likelihood')
FLIGHT_SDS = ('measurement', 'curvature')   # TrendSettings.flight_sd (E45)
SD_FLOOR = 1e-6                   # of the limit: a measurement's sd of 0 is not a weight


@dataclass(frozen=True)
class TrendSettings:
    rate_intensity: float = 1e-9      # q of E24 [change^2 / h^3]
    initial_level_sd: float = 1.0     # diffuse start [change]
    initial_rate_sd: float = 0.01     # [change / h]
    horizon_h: float = 70.0           # advisory when the median time to the limit is within it
    growth_probability: float = 0.99  # ... and P(rate > 0) at least this
    min_flights: int = 5              # no advisory before this many flights
    seed: int = 0                     # the draws of E26
    # covariance matching (E25): the flights' variances scaled by the mean normalised
    # innovation square so far when it exceeds 1 (the estimates scatter more than their sds say)
    adaptive_noise: bool = True
    # 'hinge' (E32-E33: flat flights, then growth from an estimated onset; the default, measured
    # better after a fault's onset, docs/method.md 4.3) or 'line' (E24 alone from the first flight)
    model: str = 'hinge'
    onset_rate_per_h: float = 0.005   # E33's prior: onsets per flight hour
    initial_growing_probability: float = 0.05   # E33: growing already before the first flight
    # the per-flight measurement c_hat_i, sd_i of E25 (trend_measurements): 'posterior', E23's
    # median and the posterior's sd (the default), or 'likelihood', the flight profile's own
    # Gaussian (E38: unbounded by the grid, it follows the truth where E23's median is pulled
    # to the grid's middle, but on the hub's lag damper it scatters twice as much, and the
    # advisory came later on the development aircraft: docs/method.md 4.3)
    measurement: str = 'posterior'
    # E39: exponential growth laws beside the hinge's straight one, c' = r, r' = r / tau per
    # time constant tau [h] (empty: the straight line only); a growing hypothesis is
    # exponential with exponential_probability, split evenly over the taus (E33's prior).
    # The default chosen on development aircraft 501 (docs/method.md 4.3); the line model
    # (E24 alone) has no laws and ignores them
    growth_time_constants_h: tuple = (25.0, 50.0, 100.0, 200.0)
    exponential_probability: float = 0.5
    # the per-flight sd_i of E25 (trend_measurements; the estimate c_hat_i stays the
    # measurement's): 'measurement', the measurement's own sd (E23's posterior sd, or E38's);
    # 'curvature', E45: the flight profile's curvature at the fixed change flight_sd_at x the
    # limit, which does not follow the estimate (E23's sd does: a healthy aircraft's low flights
    # narrow, its high ones wide, and chance clusters became onsets; docs/method.md 4.3)
    flight_sd: str = 'curvature'
    flight_sd_at: float = 0.5         # E45's change c_d as a fraction of the limit
    # E45's sd times a scale per fault ((fault, scale) pairs; 1 for a fault not named): the
    # tracker's caution (E25's covariance matching inflates a stated sd below the flights'
    # scatter but never deflates one above it). E45 alone matches the lag damper's scatter
    # (0.28 L for 0.27 L) and was in time in 0.51-0.60 of its development campaigns; x 0.65
    # the largest in-time (0.67-0.90 linear) with its healthy advisories <= 0.05 on each
    # development aircraft 505-509 (x 0.5: 0.06 on 509). The pitch link keeps 1: x 0.65 raised
    # its healthy advisories to 0.05-0.075 there (1: 0-0.005; docs/method.md 4.3)
    flight_sd_scales: tuple = (('lag_damper', 0.65),)
    # a flight's profile from its runs' (combine_flight_runs): 'sum', E21 summed over the runs
    # (the default), or 'huber', E49: each run tempered by a Huber weight of its leave-one-out
    # residual against the flight's other runs (huber_threshold its h), robust to one outlying
    # run (core/severity.py huber_flight_profile; docs/method.md 4.3)
    flight_combination: str = 'sum'
    huber_threshold: float = sv.HUBER_THRESHOLD

    def __post_init__(self):
        for name in ('rate_intensity', 'initial_level_sd', 'initial_rate_sd', 'horizon_h'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(f'trend {name} = {v!r}: > 0')
        if not (0.5 <= self.growth_probability < 1.0):
            raise ParameterError(f'trend growth_probability = {self.growth_probability!r}: '
                                 'in [0.5, 1)')
        if self.model not in ('hinge', 'line'):
            raise ParameterError(f"trend model = {self.model!r}: 'hinge' or 'line'")
        if not (np.isfinite(self.onset_rate_per_h) and self.onset_rate_per_h > 0):
            raise ParameterError(f'trend onset_rate_per_h = {self.onset_rate_per_h!r}: > 0')
        if not (0.0 < self.initial_growing_probability < 1.0):
            raise ParameterError('trend initial_growing_probability = '
                                 f'{self.initial_growing_probability!r}: in (0, 1)')
        taus = tuple(self.growth_time_constants_h)
        if not all(isinstance(t, (int, float)) and np.isfinite(t) and t > 0 for t in taus):
            raise ParameterError(f'trend growth_time_constants_h = {taus!r}: each > 0 [h]')
        if not (0.0 < self.exponential_probability < 1.0):
            raise ParameterError('trend exponential_probability = '
                                 f'{self.exponential_probability!r}: in (0, 1)')
        if self.measurement not in MEASUREMENTS:
            raise ParameterError(f'trend measurement = {self.measurement!r}: '
                                 f"{' or '.join(repr(m) for m in MEASUREMENTS)}")
        if self.flight_sd not in FLIGHT_SDS:
            raise ParameterError(f'trend flight_sd = {self.flight_sd!r}: '
                                 f"{' or '.join(repr(m) for m in FLIGHT_SDS)}")
        try:
            scales = dict(self.flight_sd_scales)
        except (TypeError, ValueError):
            raise ParameterError(f'trend flight_sd_scales = {self.flight_sd_scales!r}: (fault, '
                                 'scale) pairs') from None
        for fault, scale in scales.items():
            sv.kind(fault)                              # a ParameterError names an unknown one
            if not (isinstance(scale, (int, float)) and np.isfinite(scale) and 0 < scale <= 100):
                raise ParameterError(f'trend flight_sd_scales of {fault}: {scale!r}, in (0, 100]')
        if self.flight_combination not in sv.FLIGHT_COMBINATIONS:
            raise ParameterError(f'trend flight_combination = {self.flight_combination!r}: '
                                 f"{' or '.join(repr(m) for m in sv.FLIGHT_COMBINATIONS)}")
        h = self.huber_threshold
        if not (isinstance(h, (int, float)) and np.isfinite(h)
                and 1.0 <= h <= sv.HUBER_THRESHOLD_MAX):
            raise ParameterError(f'trend huber_threshold = {h!r}: in '
                                 f'[1, {sv.HUBER_THRESHOLD_MAX:g}]')
        if not (np.isfinite(self.flight_sd_at) and 0.0 <= self.flight_sd_at <= 1.0):
            raise ParameterError(f'trend flight_sd_at = {self.flight_sd_at!r}: in [0, 1] (a '
                                 'fraction of the limit)')

    def flight_sd_scale(self, fault: str) -> float:
        """E45's scale for this fault (flight_sd_scales; 1 when not named)."""
        return float(dict(self.flight_sd_scales).get(fault, 1.0))


@dataclass
class TrendState:
    fault: str
    limit: float                      # the limit's change
    hours: float                      # flight hours of the last update
    level: float
    rate: float                       # change per hour
    cov: list                         # 2 x 2
    flights: int
    time_to_limit_h: float            # median (inf: not growing)
    time_to_limit_low_h: float        # 5 %
    time_to_limit_high_h: float       # 95 %
    p_growing: float
    advisory: bool
    advisory_hours: float | None      # flight hours at which it was first raised
    onset_hours: float | None = None  # E33: the most probable onset (None: flat most probable,
    #                                   or the 'line' model)
    p_onset: float | None = None      # E33: P(an onset before these hours)

    @property
    def level_sd(self) -> float:
        return float(np.sqrt(self.cov[0][0]))

    @property
    def rate_sd(self) -> float:
        return float(np.sqrt(self.cov[1][1]))

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        q = sv.quantity(self.fault)
        out.update({'level_value': sv.physical(self.fault, self.level),
                    'limit_value': sv.physical(self.fault, self.limit), **q,
                    'text': self.text()})
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in out.items()}

    def text(self) -> str:
        """The advisory line (issue 31's form)."""
        q = sv.quantity(self.fault)
        scale = 100.0 if q['unit'] == '%' else 1.0
        unit = ' %' if q['unit'] == '%' else ''
        level = sv.format_value(self.fault, self.level)
        pm = Z90 * self.level_sd * scale
        rate = self.rate * 10.0 * scale
        head = (f"{self.fault}: {q['quantity']} {level} +- {pm:.2g}{unit}, "
                f"{'growing' if rate > 0 else 'changing'} {rate:+.2g}{unit} per 10 h")
        if not np.isfinite(self.time_to_limit_h):
            return head + f"; not growing towards the {sv.format_value(self.fault, self.limit)} limit"
        high = ('beyond' if not np.isfinite(self.time_to_limit_high_h)
                else f'{self.time_to_limit_high_h:.0f} h')
        return (head + f"; reaches the {sv.format_value(self.fault, self.limit)} limit in "
                f"{self.time_to_limit_h:.0f} h ({self.time_to_limit_low_h:.0f}-{high})")


def _time_quantiles(limit: float, level, rate, growing, tau=None) -> tuple:
    """E26's (median, 5 %, 95 %) of T = (L - c) / c' over draws (c, c') [h] (E39's
    T = tau ln(1 + (L - c) / (c' tau)) for a draw of an exponential law, tau finite); a draw that
    does not grow never reaches the limit (inf, so a quantile among them is inf)."""
    never = 1e300
    left = np.maximum(limit - level, 0.0)
    r = np.where(growing, rate, 1.0)
    t = left / r
    if tau is not None:
        exp_law = np.isfinite(tau)
        tt = np.where(exp_law, tau, 1.0)
        t = np.where(exp_law, tt * np.log1p(left / (r * tt)), t)
    t = np.where(growing, t, never)
    q = np.quantile(np.minimum(t, never), [0.5, 0.05, 0.95])
    return tuple(float(v) if v < 0.5 * never else np.inf for v in q)


def _advisory_due(tracker, median_h: float, p_growing: float) -> bool:
    """E26's advisory rule (4.3): after min_flights, growing beyond doubt and the median time to
    the limit within the horizon; once raised it stays raised."""
    s = tracker.settings
    return (tracker.advisory_hours is None and tracker.flights >= s.min_flights
            and p_growing >= s.growth_probability and median_h <= s.horizon_h)


class TrendTracker:
    """E24-E26 for one aircraft and fault: update(hours, change, sd) per flight."""

    def __init__(self, fault: str, limit: float, settings: TrendSettings = TrendSettings()):
        sv.kind(fault)
        if not (np.isfinite(limit) and limit > 0):
            raise ParameterError(f'trend limit of {fault}: change {limit!r} must be > 0')
        self.fault, self.limit, self.settings = fault, float(limit), settings
        self.x = None
        self.P = None
        self.hours = None
        self.flights = 0
        self.advisory_hours = None
        self._rng_seed = settings.seed
        self._nis: list = []

    def noise_scale(self) -> float:
        """max(1, mean normalised innovation square so far): E25's covariance matching."""
        return max(1.0, float(np.mean(self._nis))) if self._nis else 1.0

    def update(self, hours: float, change: float, sd: float) -> TrendState:
        s = self.settings
        if not (np.isfinite(change) and np.isfinite(sd) and sd > 0):
            raise ParameterError(f'trend update: change {change!r}, sd {sd!r}')
        if self.x is None:
            self.x = np.array([0.0, 0.0])
            self.P = np.diag([s.initial_level_sd ** 2, s.initial_rate_sd ** 2])
        else:
            dt = float(hours) - self.hours
            if dt < 0:
                raise ParameterError(f'trend update at {hours} h before the last, {self.hours} h')
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = s.rate_intensity * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
            self.x = F @ self.x                                          # E24
            self.P = F @ self.P @ F.T + Q
        H = np.array([1.0, 0.0])
        if self.flights >= 2:       # the innovation's normalised square (a diffuse start left out)
            a0 = float(H @ self.P @ H) + sd ** 2
            self._nis.append((change - self.x[0]) ** 2 / a0)
        var = sd ** 2 * (self.noise_scale() if s.adaptive_noise else 1.0)
        a = float(H @ self.P @ H) + var                                  # E25
        k = self.P @ H / a
        self.x = self.x + k * (change - self.x[0])
        joseph = np.eye(2) - np.outer(k, H)
        self.P = joseph @ self.P @ joseph.T + np.outer(k, k) * var
        self.P = 0.5 * (self.P + self.P.T)
        self.hours = float(hours)
        self.flights += 1
        return self.state()

    def time_to_limit(self):
        """(median, 5 %, 95 %) of E26 [h], inf where not growing; P(rate > 0)."""
        rng = np.random.default_rng(self._rng_seed)
        draws = rng.multivariate_normal(self.x, self.P, size=DRAWS, method='cholesky')
        c, r = draws[:, 0], draws[:, 1]
        mid, lo, hi = _time_quantiles(self.limit, c, r, r > 0)
        return mid, lo, hi, float(np.mean(r > 0))

    def state(self) -> TrendState:
        mid, lo, hi, p_up = self.time_to_limit()
        if _advisory_due(self, mid, p_up):
            self.advisory_hours = self.hours
        return TrendState(self.fault, self.limit, self.hours, float(self.x[0]), float(self.x[1]),
                          self.P.tolist(), self.flights, mid, lo, hi, p_up,
                          self.advisory_hours is not None, self.advisory_hours)


class _Segment:
    """One onset hypothesis of E32: its Kalman state (level c, rate r) and covariance (scalars:
    2 x 2 arithmetic by hand, a flight costs O(hypotheses)), covariance-matching record (E25)
    and prequential log-likelihood."""
    __slots__ = ('c', 'r', 'pcc', 'pcr', 'prr', 'nis_sum', 'nis_n', 'loglik', 'log_prior',
                 'onset_hours', 'flat', 'tau')

    def __init__(self, level_var, rate_var, log_prior, onset_hours, flat, tau=np.inf):
        self.c = self.r = self.pcr = 0.0
        self.pcc, self.prr = float(level_var), float(rate_var)
        self.nis_sum, self.nis_n, self.loglik = 0.0, 0, 0.0
        self.log_prior, self.onset_hours, self.flat = log_prior, onset_hours, flat
        self.tau = float(tau)       # E39's time constant (inf: the straight line of E24)

    def copy(self):
        other = _Segment.__new__(_Segment)
        for name in _Segment.__slots__:
            setattr(other, name, getattr(self, name))
        return other

    @property
    def x(self):
        return np.array([self.c, self.r])

    @property
    def P(self):
        return np.array([[self.pcc, self.pcr], [self.pcr, self.prr]])

    def noise_scale(self, adaptive: bool) -> float:
        return max(1.0, self.nis_sum / self.nis_n) if (adaptive and self.nis_n) else 1.0


class HingeTracker:
    """E32-E33 for one aircraft and fault: a fault grows from an onset after flat flights.

    One hypothesis per onset: flat (the rate held at 0, no process noise: the level of a fault
    that has not started), growing from before the first flight (E24 from the start, the 'line'
    model), or growing from between flights j-1 and j (flat up to flight j-1, then E24 with the
    rate's covariance restarted at initial_rate_sd^2, the level carried on: the hinge). Each is
    scored by its prequential likelihood (every innovation against its own prediction from the
    flights before, E25's covariance matching per hypothesis), weighted by a prior with a
    constant onset rate per flight hour (E33); E26 is taken over the mixture. The number of
    hypotheses grows by one per flight (O(flights) per update)."""

    def __init__(self, fault: str, limit: float, settings: TrendSettings = TrendSettings()):
        sv.kind(fault)
        if not (np.isfinite(limit) and limit > 0):
            raise ParameterError(f'trend limit of {fault}: change {limit!r} must be > 0')
        self.fault, self.limit, self.settings = fault, float(limit), settings
        self.segments: list = []
        self.hours = None
        self.flights = 0
        self.advisory_hours = None

    def _step(self, g: _Segment, dt: float, change: float, sd: float) -> None:
        if g.flat:                                      # the rate is 0, no process noise
            self._measure(g, change, sd)
            return
        q = self.settings.rate_intensity                # E24 / E39: F P F^T + Q
        if g.tau != math.inf:       # E39: r' = r / tau, F = [[1, tau (e - 1)], [0, e]]
            f22 = math.exp(dt / g.tau)
            f12 = g.tau * (f22 - 1.0)
        else:
            f12, f22 = dt, 1.0
        g.c += f12 * g.r
        g.r *= f22
        pcc = g.pcc + 2 * f12 * g.pcr + f12 * f12 * g.prr + q * dt ** 3 / 3
        g.pcr = f22 * (g.pcr + f12 * g.prr) + q * dt ** 2 / 2
        g.prr = f22 * f22 * g.prr + q * dt
        g.pcc = pcc
        self._measure(g, change, sd)

    def _measure(self, g: _Segment, change: float, sd: float) -> None:
        adaptive = self.settings.adaptive_noise
        nu = change - g.c
        sd2 = sd * sd
        a_pred = g.pcc + g.noise_scale(adaptive) * sd2               # E32's prequential term
        g.loglik += -0.5 * (math.log(2 * math.pi * a_pred) + nu * nu / a_pred)
        if self.flights >= 2:
            g.nis_sum += nu * nu / (g.pcc + sd2)
            g.nis_n += 1
        var = g.noise_scale(adaptive) * sd2                          # E25
        a = g.pcc + var
        kc, kr = g.pcc / a, g.pcr / a
        g.c += kc * nu
        g.r += kr * nu
        # (I - k H) P (I - k H)^T + k k^T var, H = [1, 0] (Joseph form)
        pcc, pcr, prr = g.pcc, g.pcr, g.prr
        g.pcc = (1 - kc) ** 2 * pcc + kc * kc * var
        g.pcr = (1 - kc) * (pcr - kr * pcc) + kc * kr * var
        g.prr = prr - 2 * kr * pcr + kr * kr * pcc + kr * kr * var
        if g.flat:
            g.r = g.pcr = g.prr = 0.0

    def update(self, hours: float, change: float, sd: float) -> TrendState:
        s = self.settings
        if not (np.isfinite(change) and np.isfinite(sd) and sd > 0):
            raise ParameterError(f'trend update: change {change!r}, sd {sd!r}')
        if not np.isfinite(hours):
            raise ParameterError(f'trend update at {hours!r} h')
        if not self.segments:
            p0 = s.initial_growing_probability
            flat = _Segment(s.initial_level_sd ** 2, 0.0, float(np.log1p(-p0)), None, True)
            self.segments = [flat] + [
                _Segment(s.initial_level_sd ** 2, s.initial_rate_sd ** 2,
                         float(np.log(p0)) + log_law, float(hours), False, tau)
                for tau, log_law in self._laws()]
            for seg in self.segments:
                self._measure(seg, change, sd)
        else:
            dt = float(hours) - self.hours
            if dt < 0:
                raise ParameterError(f'trend update at {hours} h before the last, {self.hours} h')
            flat = self.segments[0]
            # E33: an onset in (t_{j-1}, t_j] with the rate lam: P = S(t_{j-1}) (1 - e^{-lam dt})
            log_onset = flat.log_prior + float(np.log(-np.expm1(-s.onset_rate_per_h
                                                                 * max(dt, 1e-9))))
            for tau, log_law in self._laws():
                born = flat.copy()
                born.flat, born.onset_hours, born.tau = False, self.hours, tau
                born.prr = s.initial_rate_sd ** 2
                born.log_prior = log_onset + log_law
                self.segments.append(born)
            flat.log_prior -= s.onset_rate_per_h * dt
            for seg in self.segments:
                self._step(seg, dt, change, sd)
        self.hours = float(hours)
        self.flights += 1
        return self.state()

    def _laws(self) -> list:
        """[(tau, log prior of the law)] of a growing hypothesis: the straight line (tau inf)
        and E39's exponential laws, exponential_probability split evenly over their taus."""
        s = self.settings
        taus = tuple(float(t) for t in s.growth_time_constants_h)
        if not taus:
            return [(np.inf, 0.0)]
        pe = s.exponential_probability
        return [(np.inf, float(np.log1p(-pe)))] + [(t, float(np.log(pe / len(taus))))
                                                   for t in taus]

    def weights(self) -> np.ndarray:
        """E33: the onset hypotheses' posterior weights (flat first)."""
        lw = np.array([g.log_prior + g.loglik for g in self.segments])
        w = np.exp(lw - lw.max())
        return w / w.sum()

    def _arrays(self):
        g = self.segments
        return (np.array([x.c for x in g]), np.array([x.r for x in g]),
                np.array([x.pcc for x in g]), np.array([x.pcr for x in g]),
                np.array([x.prr for x in g]), np.array([x.flat for x in g]),
                np.array([x.tau for x in g]))

    def moments(self):
        """The mixture's mean and covariance of (level, rate)."""
        w = self.weights()
        c, r, pcc, pcr, prr, _, _ = self._arrays()
        mc, mr = float(w @ c), float(w @ r)
        cov = np.array([[w @ (pcc + (c - mc) ** 2), w @ (pcr + (c - mc) * (r - mr))],
                        [0.0, w @ (prr + (r - mr) ** 2)]])
        cov[1, 0] = cov[0, 1]
        return np.array([mc, mr]), cov

    def time_to_limit(self):
        """(median, 5 %, 95 %) of E26 over E33's mixture [h], inf where not growing;
        P(rate > 0)."""
        rng = np.random.default_rng(self.settings.seed)
        w = self.weights()
        c, r, pcc, pcr, prr, flat, tau = self._arrays()
        # P(rate > 0) from each hypothesis' Gaussian, exact (the flat one's rate is 0)
        grow = ~flat
        ups = float(np.sum(w[grow] * norm.sf(0.0, loc=r[grow],
                                             scale=np.sqrt(np.maximum(prr[grow], 1e-300)))))
        # the draws: a hypothesis by its weight, then (c, r) from its Gaussian (Cholesky by hand)
        idx = np.repeat(np.arange(w.size), rng.multinomial(DRAWS, w))
        z = rng.standard_normal((2, idx.size))
        l11 = np.sqrt(np.maximum(pcc[idx], 0.0))
        l21 = np.where(l11 > 0, pcr[idx] / np.where(l11 > 0, l11, 1.0), 0.0)
        l22 = np.sqrt(np.maximum(prr[idx] - l21 ** 2, 0.0))
        cs = c[idx] + l11 * z[0]
        rs = r[idx] + l21 * z[0] + l22 * z[1]
        mid, lo, hi = _time_quantiles(self.limit, cs, rs, (rs > 0) & ~flat[idx], tau[idx])
        return mid, lo, hi, float(min(ups, 1.0))

    def state(self) -> TrendState:
        mid, lo, hi, p_up = self.time_to_limit()
        if _advisory_due(self, mid, p_up):
            self.advisory_hours = self.hours
        w = self.weights()
        mean, cov = self.moments()
        best = int(np.argmax(w))
        onset = self.segments[best].onset_hours
        return TrendState(self.fault, self.limit, self.hours, float(mean[0]), float(mean[1]),
                          cov.tolist(), self.flights, mid, lo, hi, p_up,
                          self.advisory_hours is not None, self.advisory_hours,
                          onset_hours=onset, p_onset=float(1.0 - w[0]))


def trend_measurements(fault: str, flight_profiles, grid, limit: float,
                       settings: TrendSettings = TrendSettings()) -> tuple:
    """(changes, sds): each flight's measurement for E25 from its profile (flights, G), E21
    summed over the flight's runs: the profile's own Gaussian (E38, settings.measurement
    'likelihood') or E23's median and the posterior's sd ('posterior'); with settings.flight_sd
    'curvature' the sds are E45's instead (the profile's curvature at flight_sd_at x the limit,
    independent of the estimate, times the fault's flight_sd_scales), the estimates unchanged;
    sds floored at SD_FLOOR of the limit. The Monte-Carlo campaign and the ground station both take it (one code)."""
    floor = SD_FLOOR * float(limit)
    if settings.measurement == 'posterior':
        est = sv.estimate(fault, flight_profiles, grid)
        changes, sds = [e.change for e in est], [e.sd for e in est]
    else:
        fits = sv.likelihood_fit(flight_profiles, grid)
        changes, sds = [f.change for f in fits], [f.sd for f in fits]
    if settings.flight_sd == 'curvature':
        # E45's c_d, within the grid: the MMAE node's severity grids end at twice the bank's
        # change (severity.bank_references), below half of a limit such as the pitch link's
        # 30 % (grid [0, 0.1]); beyond its end the profile is not known, so the curvature is
        # taken at the end (the same curvature where the profile is a quadratic, E45)
        at = min(settings.flight_sd_at * float(limit), float(np.max(grid)))
        sds = (settings.flight_sd_scale(fault) * sv.curvature_sd(flight_profiles, grid,
                                                                 at)).tolist()
    return changes, [max(float(v), floor) for v in sds]


def combine_flight_runs(run_profiles, grid, settings: TrendSettings = TrendSettings()) -> tuple:
    """(flight profiles (flights, G), down-weighted runs per flight): each flight's profile from
    its runs' profiles, `run_profiles` an array (flights, runs, G) or a sequence of (runs, G)
    arrays (a flight's run count may differ), by settings.flight_combination: 'sum' (E21 over
    the flight's runs) or 'huber' (E49, core/severity.py huber_flight_profile; a flight of one
    run is that run's profile, nothing to weigh it against). The Monte-Carlo campaign (both
    paths) and the ground station take it (one code)."""
    g = np.asarray(grid, dtype=float)
    flights = [np.asarray(r, dtype=float) for r in run_profiles]
    out, down = [], []
    for i, ll in enumerate(flights):
        if ll.ndim != 2 or ll.shape[1] != g.size or ll.shape[0] < 1:
            raise ParameterError(f'flight {i}: run profiles of shape {ll.shape} for a grid of '
                                 f'{g.size}: (runs >= 1, {g.size})')
        if settings.flight_combination == 'huber' and ll.shape[0] >= 2:
            fc = sv.huber_flight_profile(ll, g, settings.huber_threshold)
            out.append(fc.profile)
            down.append(fc.down_weighted)
        else:
            out.append(ll.sum(axis=0))
            down.append(0)
    return np.array(out).reshape(len(flights), g.size), down


def make_tracker(fault: str, limit: float, settings: TrendSettings = TrendSettings()):
    """The settings' model: HingeTracker (E32-E33, the default) or TrendTracker (E24 alone)."""
    return (HingeTracker if settings.model == 'hinge' else TrendTracker)(fault, limit, settings)


def track(fault: str, limit: float, hours, changes, sds,
          settings: TrendSettings = TrendSettings()) -> list:
    """TrendState after each flight of a series (the settings' model)."""
    tracker = make_tracker(fault, limit, settings)
    return [tracker.update(h, c, s) for h, c, s in zip(hours, changes, sds)]


def default_limits() -> dict:
    """{fault: change} of the limits: the spec's largest damage level of each fault (hums_truth
    FAULTS), where a fault must be fixed at the latest."""
    from hums_truth.rigid.faults import FAULTS, Fault
    return {name: sv.change_of(Fault(name, severity=levels[-1]))
            for name, (_, _, levels) in FAULTS.items()}



