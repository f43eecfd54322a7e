"""A fault growing with flight hours (issue 31 item 4): the truth option of a simulated campaign.

The fault's change c (faults.fault_change: the loss or gain as a fraction, or the factor - 1)
follows a stated law of the flight hours t from an onset hour t0:

    linear:       c(t) = 0 for t < t0,  c(t) = rate (t - t0)
    exponential:  c(t) = 0 for t < t0,  c(t) = c0 exp((t - t0) / tau)

The campaign flies each flight's runs with the change of the flight's hours (simulate_truth's
run_changes about one reference trim of the fault); the realistic truth's severity spread
multiplies it per run, as it does a constant fault's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import ParameterError
from .faults import FAULTS

LAWS = ('linear', 'exponential')


@dataclass(frozen=True)
class FaultGrowth:
    fault: str
    law: str = 'linear'
    onset_h: float = 0.0
    rate_per_h: float = 0.0         # linear: change per flight hour
    initial: float = 0.0            # exponential: c0 at the onset
    time_constant_h: float = 1.0    # exponential: tau

    def __post_init__(self):
        if self.fault not in FAULTS:
            raise ParameterError(f'growth of unknown fault {self.fault!r}')
        if self.law not in LAWS:
            raise ParameterError(f'growth law {self.law!r}: one of {LAWS}')
        if self.law == 'linear' and not self.rate_per_h > 0:
            raise ParameterError(f'linear growth: rate_per_h = {self.rate_per_h!r} must be > 0')
        if self.law == 'exponential' and not (self.initial > 0 and self.time_constant_h > 0):
            raise ParameterError('exponential growth: initial and time_constant_h must be > 0')

    def change(self, hours):
        """c at flight hours t (array or scalar)."""
        t = np.asarray(hours, dtype=float)
        dt = t - self.onset_h
        grown = (self.rate_per_h * dt if self.law == 'linear'
                 else self.initial * np.exp(np.maximum(dt, 0.0) / self.time_constant_h))
        out = np.where(dt < 0, 0.0, grown)
        return float(out) if out.ndim == 0 else out

    def hours_to(self, change: float) -> float:
        """The flight hours at which c reaches `change`."""
        if self.law == 'linear':
            return self.onset_h + change / self.rate_per_h
        if change <= self.initial:
            return self.onset_h
        return self.onset_h + self.time_constant_h * np.log(change / self.initial)
