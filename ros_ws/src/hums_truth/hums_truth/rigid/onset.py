"""A fault that starts during a run (issue 32 item 1): the truth option of a mid-run onset.

The blade is undamaged before the onset time t_on (seconds from the run's first sample) and
carries the fault's change c (faults.fault_change) after it:

    step:  c(t) = 0 for t < t_on,  c(t) = c for t >= t_on
    ramp:  c(t) rises over ramp_s in M = ceil(ramp_s / T_rev) one-revolution steps,
           c_i = c (i + 1) / M on revolution i = 0..M-1 after t_on (T_rev the revolution
           period), then c

The flight is flown in segments of constant blade (the integrators take a blade per run, not
per sample): each segment starts from the state where the last one ended, with the current
blade, its trim's controls (an autopilot that holds the flight condition retrims with the
rotor; the filters' fault hypothesis is the fault's own trim, E2) and the same noise draws, so
a run is the healthy run up to the onset sample, bit for bit, and after a step converges to the
damaged run of the same seed as the switch's transient decays. A segment starts at the first
sample whose start time is at or after its time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParameterError
from .faults import FAULTS, Fault, fault_change


@dataclass(frozen=True)
class FaultOnset:
    onset_s: float            # t_on: seconds from the run's first sample
    ramp_s: float = 0.0       # 0: a step

    def __post_init__(self):
        for name in ('onset_s', 'ramp_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value) or value < 0:
                raise ParameterError(f'fault onset: {name} = {value!r} must be finite and >= 0')

    def check_run(self, run_s: float, fault) -> None:
        """The onset falls inside a run of run_s seconds, and there is a fault to start."""
        if fault is None:
            raise ParameterError('fault onset without a fault: give the fault that starts')
        if self.onset_s >= run_s:
            raise ParameterError(f'fault onset at {self.onset_s:g} s is not before the run\'s '
                                 f'end ({run_s:g} s): the run would be healthy')

    def segments(self, fault: Fault, n_samples: int, dt: float, samples_per_rev: int):
        """[(first sample, Fault or None)] of the flight: None the undamaged blade, else the
        fault at that segment's change; first samples increasing from 0."""
        k_on = int(math.ceil(self.onset_s / dt - 1e-9))
        out = [(0, None)] if k_on > 0 else []
        if k_on >= n_samples:
            return out
        m = max(1, int(math.ceil(self.ramp_s / (samples_per_rev * dt) - 1e-9))) \
            if self.ramp_s > 0 else 1
        c = fault_change(fault)
        for i in range(m):
            k = k_on + i * samples_per_rev
            if k >= n_samples:
                break
            out.append((k, fault if i == m - 1 else partial_fault(fault, c * (i + 1) / m)))
        return out

    def as_dict(self) -> dict:
        return {'onset_s': float(self.onset_s), 'ramp_s': float(self.ramp_s)}


def partial_fault(fault: Fault, change: float) -> Fault:
    """The fault of the same kind and blade at change c (faults.fault_change's inverse)."""
    amount = 1.0 + change if FAULTS[fault.name][1] == 'multiply' else change
    return Fault(fault.name, severity=float(amount), blade=fault.blade)
