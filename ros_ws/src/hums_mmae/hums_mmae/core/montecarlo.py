"""Monte-Carlo single-run statistics of one true case (docs/method.md section 5).

Runs are simulated and filtered in batches (arrays of runs, one bank.run per batch). After
each batch the identification probability of the most-fitting model, p_hat = max_j n_j / n
(n_j = runs identifying model j), is tested for convergence with the Agresti-Coull standard
error se = sqrt(p~ (1 - p~) / (n + 4)), p~ = (max_j n_j + 2) / (n + 4): the cell stops once
n >= min_runs and se <= tol, or at max_runs (then ``converged`` is False unless se <= tol).
The adjusted estimate keeps se > 0 when every run agrees, so a cell never stops on an
unbounded-confidence p_hat = 1 after a handful of runs.

Seeds: batch b of a cell with seed s uses the integer seed
SeedSequence([s, b]).generate_state(1)[0], so batches and cells never share noise and a cell
is reproducible from (s, batch size).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hums_mmae.core.decisions import single_run_decision
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_truth.acquisition import DEFAULT_RUN_REVS


@dataclasses.dataclass
class CellResult:
    names: tuple
    true_index: int
    baseline_index: int
    n_runs: int
    identified_counts: np.ndarray  # (J,) confusion-matrix row (counts)
    confusion_row: np.ndarray  # (J,) fractions
    p_fa: float | None  # undamaged truth: fraction identified as any damaged model
    p_d: float | None  # damaged truth: fraction identified as any damaged model
    p_i: float | None  # damaged truth: fraction identified as the true model
    mean_q: np.ndarray  # (J,) mean fitness over runs at the decision revolution
    identification_prob: float  # max_j n_j / n (the most-fitting model's share)
    std_error: float  # Agresti-Coull standard error of identification_prob
    converged: bool
    seeds: list
    rejected_samples: int

    def to_dict(self) -> dict:
        """JSON-ready form."""
        out = dataclasses.asdict(self)
        for key, value in out.items():
            if isinstance(value, np.ndarray):
                out[key] = value.tolist()
        out["names"] = list(self.names)
        return out


def batch_seed(seed: int, batch_index: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(batch_index)]).generate_state(1)[0])


def agresti_coull_se(count_max: int, n: int) -> float:
    p_adj = (count_max + 2.0) / (n + 4.0)
    return float(np.sqrt(p_adj * (1.0 - p_adj) / (n + 4.0)))


def monte_carlo_cell(simulate, bank, true_index, baseline_index=0, max_runs=150, batch=50,
                     n_revs=DEFAULT_RUN_REVS, samples_per_rev=None, tol=0.03, min_runs=50, seed=0,
                     decision_revolution=None, decide=None,
                     store_residuals: bool = False) -> CellResult:
    """Repeat single runs of one true case until the identification probability converges.

    simulate(n_runs, seed) -> z (n_runs, n_revs * N, m), starting at phase 0; for a bank
    whose models take known inputs (E16), (z, u) with u (n_runs, n_revs * N, p), or (z, u,
    u_history) for filters that start from the warm start (E30, FilterBank.run).
    The verdict of a run is the decision of revolution ``decision_revolution`` (default: the
    last, n_revs, i.e. the 5th for the paper's single run), or decide(hist) -> (n_runs,)
    identified indices (e.g. E31's core.decisions.EvidenceDecision on the run's evidence);
    store_residuals: the bank keeps its whitened innovations for decide (E37's, which
    averages the baseline's: core/innovation_decision.py).
    """
    n_hyp = bank.n_hypotheses
    samples_per_rev = bank.n_phases if samples_per_rev is None else int(samples_per_rev)
    decision_revolution = n_revs if decision_revolution is None else int(decision_revolution)
    for label, index in (("true_index", true_index), ("baseline_index", baseline_index)):
        if not 0 <= int(index) < n_hyp:
            raise ParameterError(f"{label} {index} out of range for J={n_hyp}")
    if not (1 <= int(batch) and 1 <= int(max_runs) and 0 <= int(min_runs) and tol > 0):
        raise ParameterError(f"need batch >= 1, max_runs >= 1, min_runs >= 0, tol > 0; got "
                             f"batch={batch}, max_runs={max_runs}, min_runs={min_runs}, tol={tol}")
    counts = np.zeros(n_hyp, dtype=np.int64)
    q_sum = np.zeros(n_hyp)
    seeds, n_runs, rejected, se = [], 0, 0, np.inf
    while n_runs < max_runs:
        size = min(int(batch), int(max_runs) - n_runs)
        seeds.append(batch_seed(seed, len(seeds)))
        out = simulate(size, seeds[-1])
        u_history = None
        if bank.inputs:
            z, u, *rest = out
            u_history = rest[0] if rest else None
        else:
            z, u = out, None
        z = np.asarray(z, dtype=float)
        expected = (size, n_revs * samples_per_rev, len(bank.channels))
        if z.shape != expected:
            raise DimensionError(f"simulate returned shape {z.shape}, expected {expected}")
        hist = bank.run(z, phase0=0, store_residuals=store_residuals, u=u, u_history=u_history)
        verdict = single_run_decision(hist.prob, samples_per_rev, baseline_index, decision_revolution)
        identified = verdict.identified if decide is None else np.asarray(decide(hist))
        counts += np.bincount(identified, minlength=n_hyp)
        q_sum += verdict.fitness.sum(axis=0)
        rejected += int((hist.rejected > 0).sum())
        n_runs += size
        se = agresti_coull_se(int(counts.max()), n_runs)
        if n_runs >= min_runs and se <= tol:
            break
    damaged = np.arange(n_hyp) != baseline_index
    truth_is_baseline = int(true_index) == int(baseline_index)
    detected_fraction = float(counts[damaged].sum() / n_runs)
    return CellResult(
        names=bank.names, true_index=int(true_index), baseline_index=int(baseline_index),
        n_runs=n_runs, identified_counts=counts, confusion_row=counts / n_runs,
        p_fa=detected_fraction if truth_is_baseline else None,
        p_d=None if truth_is_baseline else detected_fraction,
        p_i=None if truth_is_baseline else float(counts[true_index] / n_runs),
        mean_q=q_sum / n_runs, identification_prob=float(counts.max() / n_runs),
        std_error=se, converged=bool(se <= tol), seeds=seeds, rejected_samples=rejected)
