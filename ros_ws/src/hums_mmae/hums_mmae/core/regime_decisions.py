"""Decisions of runs in several flight regimes: each run against its regime's baseline bank.

A calibration of several regimes (core/calibration.py CalibrationSet, core/regimes.py) gives one
calibrated bank per regime. A run is filtered by the bank of the regime its measured flight
state falls in; a run whose state falls in no calibrated regime is not filtered at all: its
decision is *flagged* (NO_BASELINE, with the selection's reason) instead of being made against
another condition's baseline, whose model error would read as damage (a silent false alarm).
Flagged runs count neither as false alarms nor as detections: a cell reports them apart.

ROS-free; the banks come from the caller (bank_for(regime index) -> FilterBank), built once each.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hums_mmae.core.decisions import single_run_decision
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.montecarlo import agresti_coull_se, batch_seed
from hums_mmae.core.regimes import NO_BASELINE

FLAGGED = -1   # the identified index of a run with no baseline: no hypothesis was chosen


@dataclasses.dataclass(frozen=True)
class RegimeDecisions:
    """The verdicts of a batch of runs, each in its regime."""

    identified: np.ndarray   # (runs,) hypothesis index, FLAGGED for a run with no baseline
    detected: np.ndarray     # (runs,) bool; False for a flagged run (no decision, not "healthy")
    flagged: np.ndarray      # (runs,) bool: no baseline for the run's regime
    regime: np.ndarray       # (runs,) regime index, -1 where flagged
    fitness: np.ndarray      # (runs, J) at the decision revolution; NaN where flagged
    reasons: tuple           # (runs,) '' or why the run has no baseline
    rejected_samples: int

    @property
    def flags(self) -> list:
        """Per run, the flags of its decision ([] or [NO_BASELINE])."""
        return [[NO_BASELINE] if f else [] for f in self.flagged]


def decide_by_regime(z, selections, bank_for, samples_per_rev: int, *, u=None, baseline_index=0,
                     decision_revolution: int | None = None) -> RegimeDecisions:
    """Each run of z (runs, samples, m) filtered by the bank of its regime (selections: one
    core.regimes.RegimeSelection per run), its verdict the decision of `decision_revolution`
    (default: the last complete one); runs of no regime flagged, not filtered."""
    z = np.asarray(z, dtype=float)
    n_runs = z.shape[0]
    if len(selections) != n_runs:
        raise DimensionError(f'{len(selections)} regime selections for {n_runs} runs')
    revs = z.shape[1] // int(samples_per_rev)
    revolution = revs if decision_revolution is None else int(decision_revolution)
    regime = np.array([s.index if s.found else -1 for s in selections], dtype=int)
    identified = np.full(n_runs, FLAGGED, dtype=int)
    fitness = None
    rejected = 0
    for r in sorted(set(regime.tolist()) - {-1}):
        runs = np.flatnonzero(regime == r)
        bank = bank_for(r)
        hist = bank.run(z[runs], phase0=0, store_residuals=False,
                        u=None if u is None else np.asarray(u)[runs])
        verdict = single_run_decision(hist.prob, samples_per_rev, baseline_index, revolution)
        if fitness is None:
            fitness = np.full((n_runs, verdict.fitness.shape[1]), np.nan)
        elif verdict.fitness.shape[1] != fitness.shape[1]:
            raise ParameterError('the regimes\' banks have different hypotheses')
        identified[runs] = verdict.identified
        fitness[runs] = verdict.fitness
        rejected += int((hist.rejected > 0).sum())
    flagged = regime < 0
    if fitness is None:
        fitness = np.full((n_runs, 0), np.nan)
    return RegimeDecisions(identified=identified,
                           detected=(~flagged) & (identified != int(baseline_index)),
                           flagged=flagged, regime=regime, fitness=fitness,
                           reasons=tuple(s.reason for s in selections), rejected_samples=rejected)


def monte_carlo_cell_by_regime(simulate, bank_for, names, regimes, true_index, baseline_index=0,
                               max_runs=150, batch=50, n_revs=5, samples_per_rev=128, tol=0.03,
                               min_runs=50, seed=0) -> dict:
    """monte_carlo_cell (core/montecarlo.py) with a bank per regime: simulate(n_runs, seed) ->
    (z, u or None, selections); the stopping rule on the decided runs; flagged runs counted
    toward max_runs (a cell of an uncalibrated regime ends), reported apart. Returns the
    CellResult fields (p_fa, p_d, p_i over the decided runs; None when no run was decided)
    and the regime's own: runs per regime, flagged runs and their distinct reasons."""
    n_hyp = len(names)
    counts = np.zeros(n_hyp, dtype=np.int64)
    q_sum = np.zeros(n_hyp)
    per_regime = np.zeros(len(regimes), dtype=np.int64)
    seeds, n_runs, n_flagged, rejected, se = [], 0, 0, 0, np.inf
    reasons = []
    while n_runs + n_flagged < max_runs:
        size = min(int(batch), int(max_runs) - n_runs - n_flagged)
        seeds.append(batch_seed(seed, len(seeds)))
        z, u, selections = simulate(size, seeds[-1])
        dec = decide_by_regime(z, selections, bank_for, samples_per_rev, u=u,
                               baseline_index=baseline_index, decision_revolution=n_revs)
        ok = ~dec.flagged
        counts += np.bincount(dec.identified[ok], minlength=n_hyp)
        if ok.any():
            q_sum += dec.fitness[ok].sum(axis=0)
        per_regime += np.bincount(dec.regime[ok], minlength=len(regimes))
        n_runs += int(ok.sum())
        n_flagged += int(dec.flagged.sum())
        reasons += [r for r, f in zip(dec.reasons, dec.flagged) if f and r not in reasons]
        rejected += dec.rejected_samples
        if n_runs:
            se = agresti_coull_se(int(counts.max()), n_runs)
        if n_runs >= min_runs and se <= tol:
            break
    damaged = np.arange(n_hyp) != baseline_index
    truth_is_baseline = int(true_index) == int(baseline_index)
    frac = (lambda c: float(c / n_runs)) if n_runs else (lambda c: None)
    detected = frac(counts[damaged].sum())
    return {
        'names': list(names), 'true_index': int(true_index), 'baseline_index': int(baseline_index),
        'n_runs': n_runs, 'identified_counts': counts.tolist(),
        'confusion_row': (counts / max(n_runs, 1)).tolist(),
        'p_fa': detected if truth_is_baseline else None,
        'p_d': None if truth_is_baseline else detected,
        'p_i': None if truth_is_baseline else frac(counts[true_index]),
        'mean_q': (q_sum / max(n_runs, 1)).tolist(),
        'identification_prob': frac(counts.max()), 'std_error': float(se),
        'converged': bool(se <= tol), 'seeds': seeds, 'rejected_samples': rejected,
        'regimes': [r.to_dict() for r in regimes], 'runs_per_regime': per_regime.tolist(),
        # runs whose measured flight state lies in no calibrated regime: no decision made
        'flagged_runs': n_flagged, 'flags': [NO_BASELINE] if n_flagged else [],
        'flag_reasons': reasons[:10],
    }
