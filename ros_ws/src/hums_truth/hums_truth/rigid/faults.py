"""Component faults of the articulated rotor (method.md 5.1 fault table), one blade at a time."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import ParameterError, RotorParams

# name -> (blade parameter it changes, how, the spec's damage levels)
#   "reduce": parameter * (1 - level);  "multiply": parameter * level;  "increase": * (1 + level)
FAULTS = {
    'pitch_link': ('pitch_link_stiffness', 'reduce', (0.10, 0.15, 0.20, 0.25, 0.30)),
    'lag_damper': ('lag_damping', 'reduce', (0.50, 0.60, 0.68)),
    'pitch_bearing': ('pitch_damping', 'multiply', (4.0, 5.0, 6.0, 7.0, 8.0)),
    'moisture': ('mass_per_length', 'increase', (0.02, 0.025, 0.03, 0.035, 0.04)),
}
FAULT_NAMES = tuple(FAULTS)
N_LEVELS = 5
# Study case 3/4 (hub loads, accelerometers): one damage level per fault.
CASE3_SEVERITY = {'pitch_link': 0.05, 'lag_damper': 0.68, 'pitch_bearing': 1.5, 'moisture': 0.005}

# Blade parameters that may differ from blade to blade (faults, scatter).
BLADE_PARAMETERS = ('pitch_link_stiffness', 'lag_damping', 'pitch_damping', 'mass_per_length')


@dataclass(frozen=True)
class Fault:
    """One fault in one blade. Give `level` (1-based, the spec's table) or `severity` directly.

    The lag damper has three levels in the spec; bank levels 4 and 5 use its last (68 %), so that
    "damage level k" of a bank is defined for k = 1..5 for every fault.
    """

    name: str
    level: int | None = None
    severity: float | None = None
    blade: int = 0

    def __post_init__(self):
        if self.name not in FAULTS:
            raise ParameterError(f'unknown fault {self.name!r}; known: {", ".join(FAULT_NAMES)}')
        if (self.level is None) == (self.severity is None):
            raise ParameterError(f'fault {self.name}: give exactly one of level or severity')
        if self.level is not None and not (isinstance(self.level, (int, np.integer))
                                           and 1 <= self.level <= N_LEVELS):
            raise ParameterError(f'fault {self.name}: level {self.level!r} outside 1..{N_LEVELS}')
        if self.severity is not None:
            kind = FAULTS[self.name][1]
            ok = (0.0 < self.severity < 1.0) if kind != 'multiply' else (self.severity > 0.0)
            if not (np.isfinite(self.severity) and ok):
                raise ParameterError(f'fault {self.name}: severity {self.severity!r} out of range')
        if self.blade not in (0, 1):
            raise ParameterError(f'fault {self.name}: blade {self.blade!r} must be 0 or 1')

    @property
    def amount(self) -> float:
        if self.severity is not None:
            return float(self.severity)
        levels = FAULTS[self.name][2]
        return levels[min(self.level, len(levels)) - 1]

    @property
    def parameter(self) -> str:
        return FAULTS[self.name][0]

    def factor(self) -> float:
        """Multiplier on the faulty blade's parameter."""
        kind, amount = FAULTS[self.name][1], self.amount
        return {'reduce': 1.0 - amount, 'multiply': amount, 'increase': 1.0 + amount}[kind]

    def label(self) -> str:
        kind, amount = FAULTS[self.name][1], self.amount
        text = {'reduce': f'-{amount:.0%}', 'multiply': f'x{amount:g}', 'increase': f'+{amount:.1%}'}[kind]
        return f'{self.name} {text}'


def fault_change(fault: Fault) -> float:
    """The fault's change c: the amount of a fault that reduces or increases its parameter (a
    loss or a gain of c * 100 %), amount - 1 of the one that multiplies it (the factor 1 + c):
    0 is the undamaged blade for every fault, and the severity spread scales c (realistic.py)."""
    return fault.amount - 1.0 if FAULTS[fault.name][1] == 'multiply' else fault.amount


def change_factor(name: str, change) -> np.ndarray | float:
    """The multiplier on the faulty blade's parameter of a change c (fault_change)."""
    c = np.asarray(change, dtype=float)
    out = 1.0 - c if FAULTS[name][1] == 'reduce' else 1.0 + c
    return float(out) if out.ndim == 0 else out


def blade_parameters(params: RotorParams, fault: Fault | None) -> dict[str, np.ndarray]:
    """Per-blade values (shape (2,)) of the parameters a fault can change."""
    values = {name: np.full(params.blades, float(getattr(params, name))) for name in BLADE_PARAMETERS}
    if fault is not None:
        values[fault.parameter][fault.blade] *= fault.factor()
    return values
