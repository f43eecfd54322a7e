"""What a truth simulation returns (TruthRecord), and the per-run random streams of both truths.

Runs are independent: run i of a call with seed s draws its process noise and then its sensor
noise from numpy's PCG64 seeded by SeedSequence([s, i]), so a run's data do not depend on how
many runs are simulated together (rigid/truth.py, elastic/truth.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# How far back the tacho pulses of a record go (TruthRecord.tacho_pulses): the rotor turned
# before the run, and a HUMS's regime-speed average (hums_mmae/core/tacho.py, 10 s) has seen
# it: 160 revolutions, ~30 s.
TACHO_HISTORY_REVS = 160


@dataclass(frozen=True)
class TruthRecord:
    z: np.ndarray          # (runs, samples, m) noisy measurements
    z_clean: np.ndarray    # (runs, samples, m) without sensor noise
    phase: np.ndarray      # (samples,) sample phase k mod N (0 = tacho pulse)
    t_s: np.ndarray        # (samples,) time of each sample from the first tacho pulse [s]
    channels: tuple
    samples_per_rev: int
    seeds: tuple           # (seed, first run index)
    t_run_s: np.ndarray | None = None   # (runs, samples) sample times when they differ per run
                                        # (a varying rotor speed, rigid/realistic.py); else None
    # (runs, P) the tacho pulses before each run [s, negative]: the rotor's speed history that a
    # tacho has seen (rigid/realistic.py); None: the constant speed of the run's samples
    tacho_before_s: np.ndarray | None = None
    # (runs,) the flight state a HUMS measured for each run (flight_state.py: indicated
    # airspeed [kt], gross-weight estimate [kg], with their sensor errors), the true values and
    # the truth's flight condition of the run (rigid/realistic.py); None: not recorded
    airspeed_kt: np.ndarray | None = None
    gross_weight_kg: np.ndarray | None = None
    true_airspeed_kt: np.ndarray | None = None
    true_gross_weight_kg: np.ndarray | None = None
    flight_condition: np.ndarray | None = None

    def sample_times(self) -> np.ndarray:
        """(runs, samples) time of every sample of every run [s]."""
        if self.t_run_s is not None:
            return self.t_run_s
        return np.broadcast_to(self.t_s, self.z.shape[:2])

    def tacho_times(self) -> np.ndarray:
        """(runs, revolutions) the tacho pulse times: the samples at phase 0 [s]."""
        return self.sample_times()[:, self.phase == 0]

    def tacho_pulses(self, before_revs: int = None) -> np.ndarray:
        """(runs, P) every tacho pulse a HUMS has seen up to the run's end [s from the run's
        first sample]: the recorded history before the run, else `before_revs` revolutions at
        the speed of the run's first revolution (a truth of constant rotor speed), then the
        run's own pulses."""
        during = self.tacho_times()
        if self.tacho_before_s is not None:
            return np.concatenate([self.tacho_before_s, during], axis=1)
        before_revs = TACHO_HISTORY_REVS if before_revs is None else int(before_revs)
        period = self.sample_times()[:, self.samples_per_rev] - self.sample_times()[:, 0]
        before = -period[:, None] * np.arange(before_revs, 0, -1)[None]
        return np.concatenate([before, during], axis=1)


def run_generators(seed: int, n_runs: int, first_run: int = 0):
    return [np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), first_run + i])))
            for i in range(n_runs)]
