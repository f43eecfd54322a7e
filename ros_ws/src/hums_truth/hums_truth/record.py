"""What a truth simulation returns (TruthRecord), and the per-run random streams of both truths.

Runs are independent: run i of a call with seed s draws its process noise and then its sensor
noise from numpy's PCG64 seeded by SeedSequence([s, i]), so a run's data do not depend on how
many runs are simulated together (rigid/truth.py, elastic/truth.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TruthRecord:
    z: np.ndarray          # (runs, samples, m) noisy measurements
    z_clean: np.ndarray    # (runs, samples, m) without sensor noise
    phase: np.ndarray      # (samples,) sample phase k mod N (0 = tacho pulse)
    t_s: np.ndarray        # (samples,) time of each sample from the first tacho pulse [s]
    channels: tuple
    samples_per_rev: int
    seeds: tuple           # (seed, first run index)


def run_generators(seed: int, n_runs: int, first_run: int = 0):
    return [np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), first_run + i])))
            for i in range(n_runs)]
