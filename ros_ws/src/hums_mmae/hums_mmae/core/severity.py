"""The identified fault's severity with a 90 % interval (issue 31; docs/method.md 4.2, E21-E23).

After a run is identified (E11), a severity sub-bank of the identified fault runs on the same
data: one filter per severity of a grid (hums_truth rigid/hypotheses.py, each grid point its own
trimmed and linearized hypothesis, built by the same BankSetup as the bank itself: inputs, gust
states, calibration), the baseline at the grid's zero change. Each filter's log-likelihood
summed over the run (E8, no prior, no floor) is the likelihood profile of the severity on the
grid (E21); a cubic spline carries it between the grid points and, with a uniform prior over the
grid's range, gives the posterior (E22), whose median is the estimate and whose 5 % and 95 %
quantiles the 90 % interval (E23).

Units are the truth's own (hums_truth.rigid.faults.FAULTS): the **change** c of a fault is
`amount` for the faults that reduce or increase a blade parameter (a loss or a gain of c * 100 %)
and `amount - 1` for the one that multiplies it (the friction factor is 1 + c), so c = 0 is the
undamaged blade for every fault and the realistic truth's severity spread (the parameter change
times 1 + 0.25 U(-1, 1)) scales c. `physical(name, c)` gives the value a maintainer reads.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.errors import ParameterError
from hums_truth.rigid.faults import FAULTS, Fault, fault_change

DEFAULT_POINTS = 9           # grid points, the baseline (c = 0) included
DEFAULT_LEVEL = 0.90         # the interval's probability
FINE_POINTS = 801            # the posterior's evaluation grid over the grid's range
REDUCE_MAX = 0.95            # a reduction's largest change (the parameter must stay > 0)


def kind(name: str) -> str:
    if name not in FAULTS:
        raise ParameterError(f'unknown fault {name!r}; known: {", ".join(FAULTS)}')
    return FAULTS[name][1]


def change_of(fault: Fault) -> float:
    """The fault's change c (module docstring; hums_truth faults.fault_change): 0 = undamaged."""
    return fault_change(fault)


def fault_of_change(name: str, change: float, blade: int = 0) -> Fault | None:
    """The hypothesis of change c (None at c = 0: the baseline)."""
    if change == 0.0:
        return None
    amount = 1.0 + change if kind(name) == 'multiply' else change
    return Fault(name, severity=float(amount), blade=blade)


def quantity(name: str) -> dict:
    """What a change of this fault is, in the truth's words: {'parameter', 'quantity', 'unit'}."""
    parameter, how = FAULTS[name][0], kind(name)
    text = parameter.replace('_', ' ')
    return {'parameter': parameter,
            'quantity': {'reduce': f'{text} loss', 'multiply': f'{text} factor',
                         'increase': f'{text} increase'}[how],
            'unit': {'reduce': '%', 'multiply': 'x', 'increase': '%'}[how]}


def physical(name: str, change):
    """The maintainer's number of a change: loss or increase in %, or the factor (1 + c)."""
    c = np.asarray(change, dtype=float)
    out = 1.0 + c if kind(name) == 'multiply' else 100.0 * c
    return float(out) if out.ndim == 0 else out


def format_value(name: str, change: float) -> str:
    value, unit = physical(name, change), quantity(name)['unit']
    if unit == 'x':
        return f'x{value:.2f}'
    return f'{value:.1f} %' if abs(value) >= 10 else f'{value:.2f} %'


def change_grid(name: str, reference: float, points: int = DEFAULT_POINTS,
                span: float = 2.0) -> tuple:
    """points changes from 0 (the baseline) to span x the reference change, evenly spaced;
    a reduction's at most REDUCE_MAX."""
    if not (reference > 0 and np.isfinite(reference)):
        raise ParameterError(f'severity grid of {name}: reference change {reference!r} must be > 0')
    if not (isinstance(points, (int, np.integer)) and points >= 3):
        raise ParameterError(f'severity grid: points = {points!r}, >= 3')
    top = span * reference
    if kind(name) == 'reduce':
        top = min(top, REDUCE_MAX)
    return tuple(float(c) for c in np.linspace(0.0, top, int(points)))


@dataclass(frozen=True)
class SeveritySetup(BankSetup):
    """A BankSetup whose hypotheses are one fault at a grid of changes (the baseline at c = 0):
    everything else (sensors, known inputs, gust states, calibration, noise scales) is the
    bank's own, through BankSetup's own model build."""

    fault_name: str = 'pitch_link'
    changes: tuple = ()
    blade: int = 0

    def __post_init__(self):
        super().__post_init__()
        kind(self.fault_name)
        c = np.asarray(self.changes, dtype=float)
        if c.size < 3 or c[0] != 0.0 or not np.all(np.diff(c) > 0):
            raise ParameterError(f'severity changes {self.changes!r}: >= 3 increasing, from 0')

    @classmethod
    def of(cls, setup: BankSetup, fault_name: str, changes) -> SeveritySetup:
        fields = {f.name: getattr(setup, f.name) for f in dataclasses.fields(BankSetup)}
        return cls(**fields, fault_name=fault_name, changes=tuple(float(c) for c in changes))

    def hypotheses(self):
        return [fault_of_change(self.fault_name, c, self.blade) for c in self.changes]

    def bank(self, gains: str = 'periodic') -> FilterBank:
        return FilterBank(self.models(), p_min=0.0, gains=gains)


def profile(bank: FilterBank, z, u=None, skip_samples: int = 0) -> np.ndarray:
    """(runs, G) each grid filter's log-likelihood summed over the run (E21), samples from
    skip_samples on."""
    z = np.asarray(z, dtype=float)
    if z.ndim == 2:
        z = z[None]
    bank.reset(z.shape[0])
    hist = bank.run(z, u=u, store_residuals=False)
    return hist.log_lik[:, skip_samples:].sum(axis=1)


@dataclass
class SeverityEstimate:
    """One run's severity (changes c, module docstring) with its interval."""
    fault: str
    change: float            # the posterior median (E23)
    low: float               # the interval's quantiles (E23)
    high: float
    level: float
    mode: float              # the posterior's mode on the fine grid
    sd: float                # the posterior's standard deviation
    grid_max: float          # the grid's largest change (the prior's range)
    at_bound: bool           # the profile's maximum at the grid's top: the severity may lie above

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        q = quantity(self.fault)
        out.update({'value': physical(self.fault, self.change),
                    'value_low': physical(self.fault, self.low),
                    'value_high': physical(self.fault, self.high), **q})
        return out

    def text(self) -> str:
        return (f'{self.fault}: {quantity(self.fault)["quantity"]} '
                f'{format_value(self.fault, self.change)} '
                f'({format_value(self.fault, self.low)} to {format_value(self.fault, self.high)}, '
                f'{self.level:.0%})')


def posterior(log_lik, changes, temperature: float = 1.0, fine_points: int = FINE_POINTS):
    """(fine grid (F,), posterior density (runs, F)) of E22 from the profiles (runs, G) on the
    grid: a not-a-knot cubic spline (exact for a quadratic profile) of log L / temperature, a
    uniform prior over [0, c_max]."""
    from scipy.interpolate import CubicSpline
    ll = np.atleast_2d(np.asarray(log_lik, dtype=float)) / float(temperature)
    c = np.asarray(changes, dtype=float)
    if ll.shape[-1] != c.size:
        raise ParameterError(f'profile of {ll.shape[-1]} points for a grid of {c.size}')
    fine = np.linspace(c[0], c[-1], int(fine_points))
    ll = ll - ll.max(axis=1, keepdims=True)
    spline = CubicSpline(c, ll.T, bc_type='not-a-knot')
    log_post = spline(fine).T
    log_post -= log_post.max(axis=1, keepdims=True)
    dens = np.exp(log_post)
    dens /= np.trapezoid(dens, fine, axis=1)[:, None]
    return fine, dens


def _quantile(fine, cdf, q):
    return float(np.interp(q, cdf, fine))


def estimate(fault_name: str, log_lik, changes, level: float = DEFAULT_LEVEL,
             temperature: float = 1.0) -> list:
    """SeverityEstimate per run of its profile (runs, G) on the grid `changes` (E22, E23)."""
    if not (0.0 < level < 1.0):
        raise ParameterError(f'interval level {level!r}: in (0, 1)')
    if not (temperature > 0 and np.isfinite(temperature)):
        raise ParameterError(f'temperature {temperature!r}: > 0')
    fine, dens = posterior(log_lik, changes, temperature)
    ll = np.atleast_2d(np.asarray(log_lik, dtype=float))
    out = []
    tail = (1.0 - level) / 2.0
    for row, d in zip(ll, dens):
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(fine))])
        cdf /= cdf[-1]
        cdf = np.maximum.accumulate(cdf)
        mean = float(np.trapezoid(d * fine, fine))
        var = float(np.trapezoid(d * (fine - mean) ** 2, fine))
        out.append(SeverityEstimate(
            fault=fault_name, change=_quantile(fine, cdf, 0.5), low=_quantile(fine, cdf, tail),
            high=_quantile(fine, cdf, 1.0 - tail), level=level, mode=float(fine[np.argmax(d)]),
            sd=float(np.sqrt(max(var, 0.0))), grid_max=float(fine[-1]),
            at_bound=bool(np.argmax(row) == row.size - 1)))
    return out


FIT_WINDOW = 6.0             # E38: grid points within this many log-likelihood units of the
#                              profile's maximum enter its Gaussian fit (about 3.5 sd either side)


@dataclass(frozen=True)
class LikelihoodFit:
    """A profile's own Gaussian (E38): the change where it peaks and its sd, unbounded by the
    grid (the trend's measurement, docs/method.md 4.3); `curved` False when the profile does not
    curve down (no peak: `change` is the grid point of its maximum, `sd` the grid's range)."""
    change: float
    sd: float
    curved: bool


def likelihood_fit(log_lik, changes, window: float = FIT_WINDOW) -> list:
    """LikelihoodFit per profile (runs, G) on the grid `changes` (E38): the least-squares
    quadratic a + b c + d c^2 through the grid points within `window` of the profile's maximum
    (at least the 3 nearest it), read as -(c - m)^2 / (2 s^2): m = -b / (2 d), s = (-2 d)^-1/2.

    Why beside E23's median for a trend: with a wide profile the posterior of E22 is the
    likelihood cut to the prior's [0, c_G], and its median is pulled toward the grid's middle (a
    weak likelihood's estimate rises slower than the truth and sits above 0 at 0). The fit is the
    likelihood alone, so a flight whose profile is wide says so by its sd, not by an estimate
    moved toward the centre. Measured (docs/method.md 4.3, the hub's lag damper): it follows the
    truth (slope 1.2 for E23's 0.6) but scatters twice as much (0.53 of the limit for 0.28): the
    same signal to noise, and the trend's advisory came later; E23 stays the trend's default."""
    if not (np.isfinite(window) and window > 0):
        raise ParameterError(f'likelihood fit window {window!r}: > 0')
    ll = np.atleast_2d(np.asarray(log_lik, dtype=float))
    c = np.asarray(changes, dtype=float)
    if ll.shape[-1] != c.size or c.size < 3:
        raise ParameterError(f'profile of {ll.shape[-1]} points for a grid of {c.size} (>= 3)')
    if not np.all(np.isfinite(ll)):
        raise ParameterError('likelihood fit: a profile with NaN or infinite values')
    span = float(c[-1] - c[0])
    out = []
    for row in ll:
        r = row - row.max()
        use = r >= -window
        if use.sum() < 3:       # a sharp profile: its maximum and the two grid points nearest
            use = np.zeros(c.size, dtype=bool)
            use[np.argsort(np.abs(c - c[np.argmax(r)]))[:3]] = True
        x = (c[use] - c[0]) / span          # scaled: a well-conditioned 3 x 3 fit
        A = np.vstack([np.ones_like(x), x, x * x]).T
        _, b, d = np.linalg.lstsq(A, r[use], rcond=None)[0]
        if d < 0:
            out.append(LikelihoodFit(change=float(c[0] + span * (-b / (2.0 * d))),
                                     sd=float(span / np.sqrt(-2.0 * d)), curved=True))
        else:
            out.append(LikelihoodFit(change=float(c[np.argmax(r)]), sd=span, curved=False))
    return out


CURVATURE_POINTS = 3         # E45: the grid points nearest the design change in its quadratic


def curvature_sd(log_lik, changes, at_change: float, points: int = CURVATURE_POINTS) -> np.ndarray:
    """(runs,) E45's sd of each profile (runs, G) on the grid `changes`: the profile's curvature
    at the fixed change `at_change`, not at its peak,

        sd = (-l''(c_d))^(-1/2),   l'' the second derivative at c_d of the least-squares
        quadratic through the `points` grid points nearest c_d                         (E45)

    (the observed Fisher information about c at c_d; a flight's profile is the sum of its runs',
    so its curvature is theirs summed). Why, for the trend (docs/method.md 4.3): E23's posterior
    sd follows its own estimate (a flight near the grid's lower end has a one-sided, narrow
    posterior, a high one a wide one), so a healthy aircraft's high flights carry little weight
    and its low ones much, and chance clusters turn into onsets; where the profile is a
    quadratic (a signature linear in c, Gaussian innovations) its curvature is the same at every
    c and for every run, whatever the run's estimate. A profile that does not curve down at c_d
    says nothing there: its sd is the grid's range (as E38's uncurved fit)."""
    ll = np.atleast_2d(np.asarray(log_lik, dtype=float))
    c = np.asarray(changes, dtype=float)
    if ll.shape[-1] != c.size or c.size < 3:
        raise ParameterError(f'profile of {ll.shape[-1]} points for a grid of {c.size} (>= 3)')
    if not (isinstance(points, (int, np.integer)) and 3 <= points <= c.size):
        raise ParameterError(f'curvature points = {points!r}: 3..{c.size}')
    if not (np.isfinite(at_change) and c[0] <= at_change <= c[-1]):
        raise ParameterError(f'curvature at change {at_change!r}: within the grid '
                             f'[{c[0]:g}, {c[-1]:g}]')
    if not np.all(np.isfinite(ll)):
        raise ParameterError('curvature sd: a profile with NaN or infinite values')
    use = np.sort(np.argsort(np.abs(c - at_change), kind='stable')[:points])
    span = float(c[-1] - c[0])
    x = (c[use] - at_change) / span                  # scaled: a well-conditioned fit
    A = np.vstack([np.ones_like(x), x, x * x]).T
    second = 2.0 * np.linalg.lstsq(A, ll[:, use].T, rcond=None)[0][2] / span ** 2
    out = np.full(ll.shape[0], span)
    curved = second < 0
    out[curved] = 1.0 / np.sqrt(-second[curved])
    return out


class SeverityEstimator:
    """Severity sub-banks of a bank's faults (built on first use, kept): estimate(fault, z, u)."""

    def __init__(self, setup: BankSetup, references: dict, points: int = DEFAULT_POINTS,
                 span: float = 2.0, level: float = DEFAULT_LEVEL, temperature: float = 1.0,
                 grids: dict | None = None):
        self.setup, self.level, self.temperature = setup, level, temperature
        self.grids = {name: (tuple(grids[name]) if grids and name in grids
                             else change_grid(name, ref, points, span))
                      for name, ref in references.items()}
        self._banks: dict = {}

    def sub_setup(self, fault_name: str) -> SeveritySetup:
        if fault_name not in self.grids:
            raise ParameterError(f'no severity grid for {fault_name!r}: {", ".join(self.grids)}')
        return SeveritySetup.of(self.setup, fault_name, self.grids[fault_name])

    def bank(self, fault_name: str) -> FilterBank:
        if fault_name not in self._banks:
            self._banks[fault_name] = self.sub_setup(fault_name).bank()
        return self._banks[fault_name]

    def profile(self, fault_name: str, z, u=None) -> np.ndarray:
        return profile(self.bank(fault_name), z, u)

    def estimate(self, fault_name: str, z, u=None) -> list:
        return estimate(fault_name, self.profile(fault_name, z, u), self.grids[fault_name],
                        self.level, self.temperature)


def case3_references() -> dict:
    """{fault: change} of study case 3's one-level bank (hums_truth CASE3_SEVERITY)."""
    from hums_truth.rigid.faults import CASE3_SEVERITY
    return {name: change_of(Fault(name, severity=s)) for name, s in CASE3_SEVERITY.items()}


def bank_references(setup: BankSetup) -> dict:
    """{fault: change} of the bank's own damaged hypotheses (its level or severities)."""
    return {f.name: change_of(f) for f in setup.hypotheses() if f is not None}


FLIGHT_COMBINATIONS = ('sum', 'huber')   # E21's sum of a flight's runs, or E49's
MAD_NORMAL = 1.482602218505602   # 1 / Phi^-1(0.75): a Gaussian's sd over its median |z|
HUBER_THRESHOLD = 2.0        # E49's h: a run whose leave-one-out residual exceeds h sd is tempered
ROBUST_PASSES = 2            # E49: the leave-one-out fits, then once more with the others' weights
HUBER_THRESHOLD_MAX = 10.0   # E49's h at most (beyond it E49 is E21's sum in practice)


@dataclass(frozen=True)
class FlightCombination:
    """One flight's profile from its runs' (E49): the runs' profiles each tempered by its
    weight and summed, with each run's leave-one-out standardized residual and weight."""
    profile: np.ndarray          # (G,) the flight's profile
    weights: np.ndarray          # (runs,) w_r in (0, 1]
    residuals: np.ndarray        # (runs,) z_r

    @property
    def down_weighted(self) -> int:
        """How many of the flight's runs were tempered (w_r < 1): the flight's flag."""
        return int(np.sum(self.weights < 1.0))


def huber_flight_profile(run_profiles, changes,
                         threshold: float = HUBER_THRESHOLD) -> FlightCombination:
    """E49: a flight's profile from its runs' (runs, G) on the grid `changes`, robust to one
    outlying run. Each run's own Gaussian (E38: change c_r, sd s_r) is compared with the
    Gaussian of the other runs' summed profile (E38 on sum_{q != r} l_q: c_(-r), s_(-r)),

        z_r = (c_r - c_(-r)) / (b sqrt(s_r^2 + s_(-r)^2)),
        b = max(1, 1.4826 median_r |c_r - median_q c_q| / s_r),   w_r = min(1, h / |z_r|),
        l_flight = sum_r w_r l_r                                                   (E49)

    A Gaussian log-likelihood times w_r is the weighted least squares of Huber's M-estimator,
    so the flight's estimate moves toward the runs that agree and its curvature (E45's sd)
    counts a tempered run by its weight. b is the flight's own robust scale of the residuals
    (their median absolute value as a Gaussian's sd, never below 1): the realistic truth's
    single runs scatter about 1.7 times their profiles' sd (the hub's lag damper, healthy runs
    of development aircraft 551: robust sd 0.69 of the limit for a stated 0.40), and with b = 1
    most flights' runs were tempered (86 % of 6-run flights at h = 2), which flattens every
    profile and pulls E23's median toward the grid's middle. With 2 runs the two residuals are
    equal and opposite (each run's leave-one-out fit is the other run's), so the disagreement
    is its own scale: |z_r| <= 2 / (1.4826 sqrt 2) = 0.95 < h (equal sds; less for unequal)
    and E49 is E21's sum; a 2-run flight cannot name an outlier, and its over-dispersion on
    average is E25's covariance matching's. Runs that agree within h give E21's sum exactly
    (docs/method.md 4.3)."""
    ll = np.asarray(run_profiles, dtype=float)
    c = np.asarray(changes, dtype=float)
    if ll.ndim != 2 or ll.shape[1] != c.size:
        raise ParameterError(f'flight combination: run profiles of shape {ll.shape} for a grid '
                             f'of {c.size}: (runs, {c.size})')
    if ll.shape[0] < 2:
        raise ParameterError(f'flight combination (E49): {ll.shape[0]} run; a run can be '
                             'weighed against the others only with at least 2')
    if not np.all(np.isfinite(ll)):
        raise ParameterError('flight combination: a run profile with NaN or infinite values')
    if not (np.isfinite(threshold) and 1.0 <= threshold <= HUBER_THRESHOLD_MAX):
        raise ParameterError(f'flight combination threshold h = {threshold!r}: in '
                             f'[1, {HUBER_THRESHOLD_MAX:g}] (sd of the residual)')
    own = likelihood_fit(ll, c)
    c_r = np.array([f.change for f in own])
    s_r = np.array([f.sd for f in own])
    # b: the runs' own robust scatter in their sds (about their median: one outlier moves it
    # little), never below 1
    b = max(1.0, MAD_NORMAL * float(np.median(np.abs(c_r - np.median(c_r)) / s_r)))
    w = np.ones(ll.shape[0])
    for _ in range(ROBUST_PASSES):        # the other runs' combination with their own weights
        weighted = w[:, None] * ll
        others = likelihood_fit(weighted.sum(axis=0)[None] - weighted, c)
        z = (c_r - np.array([f.change for f in others])) / (
            b * np.hypot(s_r, np.array([f.sd for f in others])))
        w = np.minimum(1.0, threshold / np.maximum(np.abs(z), 1e-300))
    return FlightCombination(profile=(w[:, None] * ll).sum(axis=0), weights=w, residuals=z)
