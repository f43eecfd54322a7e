"""E36's innovation average kept as a run streams, for the live E37 decision (docs/method.md
section 4, "E37 in the MMAE node").

E36's features are the harmonics 0..H of the per-channel time-synchronous average (TSA) of the
baseline filter's whitened innovations over the run's complete revolutions: at phase k the
mean of nu_r[k] over the run's revolutions r whose sample k updated the bank. A mean is its sum
over its count, so the run's TSA is exactly a running sum per phase and channel and a count per
phase: (N, m) numbers and N counts whatever the run's length, updated once per sample
(``add``). At the run's end the TSA is that sum over its count, and E36 / E37 take it as a
single revolution of data (core/innovation_decision.innovation_features of one revolution is
the harmonics of its samples: the same f). The sums are added in revolution order, as the
offline TSA (numpy's sum over the revolutions' axis) adds them.

Which samples enter: those the bank accepted with every channel (E36 offline takes the
accepted samples, ``used``; a sample with a missing channel is accepted on the channels
present, but its whitened innovation is then L_s^-1 r_s of that subset, another statistic
whose missing entries are zeros: left out of the average). A phase that no sample entered
leaves E36 undefined. When every accepted sample had every channel (samples dropped, a phase
lost in every revolution) the run is decided by E31 on its evidence, as the offline decide
does. When the phase is missing because samples lacked a channel (a sensor lost) or no sample
was accepted at all, E31's evidence is not of the runs its statistics were learnt from either
(fewer channels; measured: a flight of aircraft 531 with its wing-tip accelerometer muted had
E31 name moisture on both of its runs): the run is not decided, its decision flagged NO_INNOVATION_AVERAGE (the node
publishes it as the regimes' flagged decisions, the ground station counts it apart).

ROS-free (numpy).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hums_mmae.core.errors import DimensionError, ParameterError

# the flag of a run E37 could not decide (its average misses a phase for a missing channel)
NO_INNOVATION_AVERAGE = 'incomplete_innovation_average'


@dataclasses.dataclass(frozen=True)
class AverageDecision:
    """E37's final decision of one run from its streamed average."""

    identified: int          # the hypothesis index (0: the baseline; -1: not decided)
    statistic: float         # max_j T_j of E36 (NaN when the average misses a phase)
    nearest: int             # the nearest modelled signature's index (1..J-1)
    complete: bool           # every phase averaged: E37 decided; else E31 on the evidence
    missing_phases: int      # phases no sample entered
    flagged: bool = False    # not decided (NO_INNOVATION_AVERAGE)
    reason: str = ''         # why E37 did not decide it


class RunInnovationAverage:
    """The running per-phase, per-channel sum of the baseline filter's whitened innovations of
    one run and its per-phase count (module docstring): E36's TSA in bounded memory."""

    def __init__(self, samples_per_rev: int, channels: int):
        n, m = int(samples_per_rev), int(channels)
        if n < 1 or m < 1:
            raise ParameterError(f'samples_per_rev {samples_per_rev} and channels {channels} '
                                 'must be >= 1')
        self.samples_per_rev, self.channels = n, m
        self.sums = np.zeros((n, m))
        self.counts = np.zeros(n, dtype=np.int64)
        self.without_channels = 0   # accepted samples left out for a missing channel
        self.accepted = 0           # samples the bank accepted (with every channel or not)

    def reset(self) -> None:
        """At a run's start."""
        self.sums.fill(0.0)
        self.counts.fill(0)
        self.without_channels = self.accepted = 0

    def skip(self) -> None:
        """One accepted sample with a missing channel (left out of the average)."""
        self.without_channels += 1
        self.accepted += 1

    def add(self, phase: int, innovation) -> None:
        """One accepted sample with every channel: the baseline filter's whitened innovation
        (m,) at its tacho phase."""
        self.sums[phase] += innovation
        self.counts[phase] += 1
        self.accepted += 1

    @property
    def missing_phases(self) -> int:
        return int(np.count_nonzero(self.counts == 0))

    def tsa(self) -> np.ndarray:
        """(N, m) the run's TSA so far (NaN rows at phases no sample entered)."""
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(self.counts[:, None] > 0, self.sums / self.counts[:, None], np.nan)

    def decide(self, decision, log_lik_sums) -> AverageDecision:
        """E37 (core/innovation_decision.InnovationTSADecision) on the run's average; E31 on
        log_lik_sums (J,), the run's summed ln f_j over its accepted samples (E19), when the
        average misses a phase though every accepted sample had every channel
        (InnovationTSADecision.decide's rule offline); flagged, not decided, when it misses one
        for a missing channel or no sample was accepted (module docstring)."""
        if decision.samples_per_rev != self.samples_per_rev:
            raise DimensionError(f'the decision was learnt at {decision.samples_per_rev} samples '
                                 f'per rev, the run has {self.samples_per_rev}')
        t, nearest, ok = decision.statistics(self.tsa()[None], np.arange(self.samples_per_rev))
        t, nearest, ok = float(t[0]), int(nearest[0]), bool(ok[0])
        missing = self.missing_phases
        if ok:
            return AverageDecision(nearest if t > decision.threshold else 0, t, nearest, True, 0)
        if self.without_channels or not self.accepted:
            why = (f'{missing} of {self.samples_per_rev} phases without a sample of every channel '
                   f'({self.without_channels} of {self.accepted} accepted samples lacked one)'
                   if self.accepted else 'no sample accepted')
            return AverageDecision(-1, t, nearest, False, missing, True, why)
        sums = np.asarray(log_lik_sums, dtype=float)[None]
        return AverageDecision(int(decision.evidence.decide_sums(sums)[0]), t, nearest, False,
                               missing, False, f'{missing} of {self.samples_per_rev} phases '
                               'without a sample (samples dropped): E31 on its evidence')
