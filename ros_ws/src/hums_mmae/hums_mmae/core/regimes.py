"""Flight regimes: which calibrated baseline a run is compared with (docs/calibration.md).

A rotor's healthy output depends on the flight condition (gross weight, airspeed): the truth's
off-design flight conditions differ from each other by more than the faults' signatures
(docs/calibration.md, "Why: the model error is mostly not periodic"). A HUMS knows the flight
condition only as it measures it, the indicated airspeed and a gross-weight estimate, each with
its sensor error (hums_truth/flight_state.py), and keeps one baseline per *regime*: a bin of
that measured flight state, as the regime recognition of fielded HUMS does.

    Regime('r0', airspeed_kt=(118.0, 125.0), gross_weight_kg=(4100.0, 4250.0))   # [low, high)
    select_regime(regimes, FlightState(121.3, 4180.0)) -> RegimeSelection(index 0, reason '')

A regime bound of None is open; the regime with every bound open (EVERY_FLIGHT_STATE) is what
a single-regime calibration file means, and it matches any run, even one without a measured
flight state. A run that matches no regime gets no baseline: the selection says why (its state,
the regimes there are), and its decision is flagged rather than made against the wrong
baseline (core/decisions.py is not asked: the caller skips the bank).

Regimes of a calibration are learnt from the healthy runs' measured states
(`group_flight_states`, `regimes_from_groups`): runs closer than the gaps chain into one group
(single linkage), each group's bin is its runs' range widened by half a gap on each side, and
groups whose bins would overlap are merged (a HUMS cannot tell them apart). ROS-free (numpy).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from hums_mmae.core.errors import ParameterError

# Runs whose measured airspeeds differ by at most this much [kt] (and gross weights by the
# fraction below) may be one flight condition. 3 kt is twice the airspeed's per-aircraft bias
# half-width and six times its per-run noise (hums_truth/flight_state.py): the runs of one
# condition chain together, the truth's conditions (+-3 % of 141 kt: up to 8 kt apart) mostly do
# not. 2 % of the weight: its per-run estimate noise is 0.5 %.
DEFAULT_AIRSPEED_GAP_KT = 3.0
DEFAULT_WEIGHT_GAP_FRACTION = 0.02
AXES = ('airspeed_kt', 'gross_weight_kg')


class RegimeError(ParameterError):
    """A regime definition that cannot be used (bounds not increasing, overlapping regimes)."""


@dataclasses.dataclass(frozen=True)
class FlightState:
    """The flight condition as a HUMS measures it; NaN (or None) = not measured."""

    airspeed_kt: float = math.nan       # indicated airspeed [kt]
    gross_weight_kg: float = math.nan   # gross-weight estimate [kg]

    def value(self, axis: str) -> float:
        v = getattr(self, axis)
        return math.nan if v is None else float(v)

    @property
    def known(self) -> bool:
        return all(math.isfinite(self.value(a)) for a in AXES)

    def describe(self) -> str:
        parts = [f'airspeed {self.airspeed_kt:.1f} kt' if math.isfinite(self.value('airspeed_kt'))
                 else 'airspeed not measured',
                 f'gross weight {self.gross_weight_kg:.0f} kg'
                 if math.isfinite(self.value('gross_weight_kg')) else 'gross weight not measured']
        return ', '.join(parts)


def _bounds(value, axis: str, name: str) -> tuple:
    if value is None:
        return (None, None)
    try:
        low, high = value
    except (TypeError, ValueError):
        raise RegimeError(f'regime {name!r}: {axis} must be [low, high], got {value!r}') from None
    low = None if low is None else float(low)
    high = None if high is None else float(high)
    if low is not None and high is not None and not low < high:
        raise RegimeError(f'regime {name!r}: {axis} [{low}, {high}) is empty')
    return (low, high)


@dataclasses.dataclass(frozen=True)
class Regime:
    """A bin of the measured flight state: [low, high) on each axis, None = open."""

    name: str
    airspeed_kt: tuple = (None, None)
    gross_weight_kg: tuple = (None, None)

    def __post_init__(self):
        for axis in AXES:
            object.__setattr__(self, axis, _bounds(getattr(self, axis), axis, self.name))

    @property
    def every_flight_state(self) -> bool:
        return all(b is None for axis in AXES for b in getattr(self, axis))

    def contains(self, state: FlightState | None) -> bool:
        for axis in AXES:
            low, high = getattr(self, axis)
            if low is None and high is None:
                continue
            v = math.nan if state is None else state.value(axis)
            if not math.isfinite(v):      # a bounded axis needs a measured value
                return False
            if (low is not None and v < low) or (high is not None and v >= high):
                return False
        return True

    def overlaps(self, other: Regime) -> bool:
        for axis in AXES:
            (a0, a1), (b0, b1) = getattr(self, axis), getattr(other, axis)
            a0, b0 = -math.inf if a0 is None else a0, -math.inf if b0 is None else b0
            a1, b1 = math.inf if a1 is None else a1, math.inf if b1 is None else b1
            if a1 <= b0 or b1 <= a0:
                return False
        return True

    def describe(self) -> str:
        if self.every_flight_state:
            return f'{self.name}: every flight state'
        def rng(b, unit, fmt):
            lo = '-inf' if b[0] is None else format(b[0], fmt)
            hi = 'inf' if b[1] is None else format(b[1], fmt)
            return f'{lo}-{hi} {unit}'
        return (f'{self.name}: {rng(self.airspeed_kt, "kt", ".1f")}, '
                f'{rng(self.gross_weight_kg, "kg", ".0f")}')

    def to_dict(self) -> dict:
        return {'name': self.name, 'airspeed_kt': list(self.airspeed_kt),
                'gross_weight_kg': list(self.gross_weight_kg)}

    @classmethod
    def from_dict(cls, doc) -> Regime:
        if doc is None:
            return EVERY_FLIGHT_STATE
        return cls(str(doc['name']), tuple(doc.get('airspeed_kt') or (None, None)),
                   tuple(doc.get('gross_weight_kg') or (None, None)))


EVERY_FLIGHT_STATE = Regime('all')


def check_regimes(regimes) -> tuple:
    """The regimes as a tuple, checked: names unique, bins disjoint (a state has one baseline)."""
    regimes = tuple(regimes)
    if not regimes:
        raise RegimeError('no regime')
    names = [r.name for r in regimes]
    if len(set(names)) != len(names):
        raise RegimeError(f'regime names not unique: {names}')
    for i, a in enumerate(regimes):
        for b in regimes[i + 1:]:
            if a.overlaps(b):
                raise RegimeError(f'regimes overlap: {a.describe()} and {b.describe()}')
    return regimes


@dataclasses.dataclass(frozen=True)
class RegimeSelection:
    """Which regime a flight state falls in: index None when none, with the reason."""

    index: int | None
    regime: Regime | None
    reason: str = ''

    @property
    def found(self) -> bool:
        return self.index is not None


NO_BASELINE = 'no_baseline_for_regime'   # the flag a run without a regime's baseline carries


def select_regime(regimes, state: FlightState | None) -> RegimeSelection:
    """The regime of a measured flight state, or none with the reason (the state and the
    calibrated regimes, so an operator sees which baseline is missing)."""
    regimes = tuple(regimes)
    for i, regime in enumerate(regimes):
        if regime.contains(state):
            return RegimeSelection(i, regime)
    known = '; '.join(r.describe() for r in regimes)
    if state is None or not state.known:
        what = 'no flight state measured' if state is None else state.describe()
        return RegimeSelection(None, None, f'{what}: the calibration\'s regimes need it ({known})')
    return RegimeSelection(None, None, f'{state.describe()}: outside every calibrated regime '
                                       f'({known}); no baseline for this regime')


def select_regimes(regimes, airspeed_kt, gross_weight_kg) -> list:
    """select_regime for each run of arrays (runs,) (None arrays: not measured)."""
    n = len(airspeed_kt) if airspeed_kt is not None else len(gross_weight_kg)
    a = np.full(n, np.nan) if airspeed_kt is None else np.asarray(airspeed_kt, dtype=float)
    w = np.full(n, np.nan) if gross_weight_kg is None else np.asarray(gross_weight_kg, dtype=float)
    return [select_regime(regimes, FlightState(float(x), float(y))) for x, y in zip(a, w)]


# ---------------------------------------------------------------------------------- learning
def group_flight_states(airspeed_kt, gross_weight_kg, *, airspeed_gap_kt=DEFAULT_AIRSPEED_GAP_KT,
                        weight_gap_fraction=DEFAULT_WEIGHT_GAP_FRACTION) -> np.ndarray:
    """(runs,) group label of each run's measured state: single linkage, two runs linked when
    both their airspeeds (<= airspeed_gap_kt) and their weights (<= the fraction of the
    heavier) are close. Labels count 0.. in order of increasing airspeed of the groups."""
    a = np.asarray(airspeed_kt, dtype=float)
    w = np.asarray(gross_weight_kg, dtype=float)
    if a.shape != w.shape or a.ndim != 1 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(w))):
        raise RegimeError('grouping needs a measured airspeed and gross weight for every run')
    n = a.size
    close = ((np.abs(a[:, None] - a[None]) <= airspeed_gap_kt)
             & (np.abs(w[:, None] - w[None]) <= weight_gap_fraction * np.maximum(w[:, None], w[None])))
    label = np.full(n, -1)
    g = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        stack, label[i] = [i], g
        while stack:
            k = stack.pop()
            for j in np.flatnonzero(close[k] & (label < 0)):
                label[j] = g
                stack.append(int(j))
        g += 1
    order = np.argsort([a[label == k].mean() for k in range(g)], kind='stable')
    return np.argsort(order)[label]


def regimes_from_groups(airspeed_kt, gross_weight_kg, labels, *,
                        airspeed_gap_kt=DEFAULT_AIRSPEED_GAP_KT,
                        weight_gap_fraction=DEFAULT_WEIGHT_GAP_FRACTION):
    """(regimes, labels): each group's bin, its runs' range widened by half a gap on each side
    (a fresh run of the condition, its measurement noise included, falls inside; bins of groups
    a gap apart do not touch); groups whose bins overlap are merged, and the labels renumbered
    to the regimes (regime k: name 'rK')."""
    a = np.asarray(airspeed_kt, dtype=float)
    w = np.asarray(gross_weight_kg, dtype=float)
    labels = np.asarray(labels).copy()
    while True:
        groups = sorted(set(labels.tolist()))
        boxes = {}
        for k in groups:
            sel = labels == k
            half_w = 0.5 * weight_gap_fraction * w[sel].max()
            boxes[k] = ((a[sel].min() - 0.5 * airspeed_gap_kt, a[sel].max() + 0.5 * airspeed_gap_kt),
                        (w[sel].min() - half_w, w[sel].max() + half_w))
        merged = False
        for i, k in enumerate(groups):
            for m in groups[i + 1:]:
                if Regime('a', *boxes[k]).overlaps(Regime('b', *boxes[m])):
                    labels[labels == m] = k
                    merged = True
                    break
            if merged:
                break
        if not merged:
            break
    groups = sorted(set(labels.tolist()), key=lambda k: boxes[k][0][0])
    renumber = {k: i for i, k in enumerate(groups)}
    regimes = tuple(Regime(f'r{i}', *boxes[k]) for k, i in renumber.items())
    return check_regimes(regimes), np.array([renumber[k] for k in labels.tolist()])
