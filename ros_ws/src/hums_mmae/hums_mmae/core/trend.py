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

**Advisory.** Raised at a flight when the fault is growing beyond doubt (P(c' > 0) >=
`growth_probability`) and the median time to the limit is within `horizon_h`; once raised it
stays raised (the maintainer acts on it). Its text says the level with its 90 % interval, the
rate per 10 h and the time to the limit with its 90 % interval.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hums_mmae.core import severity as sv
from hums_mmae.core.errors import ParameterError

Z90 = 1.6448536269514722          # the 95 % normal quantile: a 90 % two-sided interval
DRAWS = 4000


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

    def __post_init__(self):
        for name in ('rate_intensity', 'initial_level_sd', 'initial_rate_sd', 'horizon_h'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(f'trend {name} = {v!r}: > 0')
        if not (0.5 <= self.growth_probability < 1.0):
            raise ParameterError(f'trend growth_probability = {self.growth_probability!r}: '
                                 'in [0.5, 1)')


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
        never = 1e300
        t = np.where(r > 0, np.maximum(self.limit - c, 0.0) / np.where(r > 0, r, 1.0), never)
        q = np.quantile(np.minimum(t, never), [0.5, 0.05, 0.95])
        mid, lo, hi = (float(v) if v < 0.5 * never else np.inf for v in q)
        return mid, lo, hi, float(np.mean(r > 0))

    def state(self) -> TrendState:
        mid, lo, hi, p_up = self.time_to_limit()
        s = self.settings
        if (self.advisory_hours is None and self.flights >= s.min_flights
                and p_up >= s.growth_probability and mid <= s.horizon_h):
            self.advisory_hours = self.hours
        return TrendState(self.fault, self.limit, self.hours, float(self.x[0]), float(self.x[1]),
                          self.P.tolist(), self.flights, mid, lo, hi, p_up,
                          self.advisory_hours is not None, self.advisory_hours)


def track(fault: str, limit: float, hours, changes, sds,
          settings: TrendSettings = TrendSettings()) -> list:
    """TrendState after each flight of a series."""
    tracker = TrendTracker(fault, limit, settings)
    return [tracker.update(h, c, s) for h, c, s in zip(hours, changes, sds)]


def default_limits() -> dict:
    """{fault: change} of the limits: the spec's largest damage level of each fault (hums_truth
    FAULTS), where a fault must be fixed at the latest."""
    from hums_truth.rigid.faults import FAULTS, Fault
    return {name: sv.change_of(Fault(name, severity=levels[-1]))
            for name, (_, _, levels) in FAULTS.items()}



