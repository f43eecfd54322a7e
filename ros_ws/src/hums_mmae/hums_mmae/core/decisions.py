"""Decision logic of a single run (docs/method.md section 4): per-revolution fitness (E10), the
identified model (E11) and the detection flag; batch and live (streaming) forms.

Revolutions are tacho-aligned: a revolution is the N samples from a phase-0 sample to the
next phase N-1. Samples before the first phase 0 (a partial first revolution) and after the
last complete revolution are not used; ``revolution_layout`` reports them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hums_mmae.core.errors import DimensionError, ParameterError
from hums_truth.acquisition import DEFAULT_RUN_REVS

# the paper's single-run verdict: the decision of its last (5th) revolution; a run of another
# length passes its own (hums_truth.acquisition)
DECISION_REVOLUTION = DEFAULT_RUN_REVS


@dataclasses.dataclass(frozen=True)
class RevolutionLayout:
    first_sample: int  # index of the first phase-0 sample
    n_revs: int  # complete revolutions from there
    skipped_leading: int  # samples of a partial first revolution (not used)
    dropped_trailing: int  # samples after the last complete revolution (not used)


@dataclasses.dataclass(frozen=True)
class Decision:
    identified: np.ndarray  # (...,) argmax_j q_j (E11); ties -> the lowest index
    detected: np.ndarray  # (...,) identified != baseline
    fitness: np.ndarray  # (..., J) q_j (E10)

    def __iter__(self):  # ``identified, detected = decide(q)``
        return iter((self.identified, self.detected))


def revolution_layout(n_samples, samples_per_rev, phase0=0) -> RevolutionLayout:
    samples_per_rev, phase0 = int(samples_per_rev), int(phase0)
    if samples_per_rev < 1:
        raise ParameterError(f"samples_per_rev must be >= 1, got {samples_per_rev}")
    if not 0 <= phase0 < samples_per_rev:
        raise ParameterError(f"phase0 must be in [0, {samples_per_rev}), got {phase0}")
    first = (samples_per_rev - phase0) % samples_per_rev
    n_revs = max(n_samples - first, 0) // samples_per_rev
    return RevolutionLayout(first, n_revs, min(first, n_samples),
                            n_samples - min(first, n_samples) - n_revs * samples_per_rev)


def fitness_per_revolution(prob, samples_per_rev, phase0=0) -> np.ndarray:
    """q_j per complete revolution (E10): prob (runs, samples, J) -> (runs, revs, J)."""
    prob = np.asarray(prob, dtype=float)
    if prob.ndim != 3:
        raise DimensionError(f"prob must have shape (runs, samples, J), got {prob.shape}")
    layout = revolution_layout(prob.shape[1], samples_per_rev, phase0)
    stop = layout.first_sample + layout.n_revs * samples_per_rev
    revs = prob[:, layout.first_sample:stop].reshape(
        prob.shape[0], layout.n_revs, samples_per_rev, prob.shape[2])
    totals = revs.sum(axis=2)  # sum over t in the revolution of p_j(t)
    return totals / totals.sum(axis=-1, keepdims=True)


def decide(fitness, baseline=0) -> Decision:
    """E11 on fitness (..., J): identified model, detected = identified != baseline."""
    fitness = np.asarray(fitness, dtype=float)
    if not 0 <= int(baseline) < fitness.shape[-1]:
        raise ParameterError(f"baseline index {baseline} out of range for J={fitness.shape[-1]}")
    identified = np.argmax(fitness, axis=-1)
    return Decision(identified=identified, detected=identified != int(baseline), fitness=fitness)


def single_run_decision(prob, samples_per_rev, baseline=0, revolution=DECISION_REVOLUTION,
                        phase0=0) -> Decision:
    """The verdict of each run: the decision of its ``revolution``-th complete revolution."""
    q = fitness_per_revolution(prob, samples_per_rev, phase0)
    if q.shape[1] < revolution:
        raise ParameterError(f"need {revolution} complete revolutions, the data hold {q.shape[1]} "
                             f"({np.asarray(prob).shape[1]} samples, N={samples_per_rev}, "
                             f"phase0={phase0})")
    return decide(q[:, revolution - 1], baseline)


class RevolutionDecider:
    """Live form: feed probabilities sample by sample, get one decision per revolution.

    ``push(prob, phase)`` with prob (J,) or (runs, J) returns None, or at the end of a complete
    revolution (phase N-1) a Decision on that revolution's fitness. Samples before the first
    phase 0 are skipped (``skipped`` counts them); a phase jump discards the open revolution.
    """

    def __init__(self, samples_per_rev, baseline=0, verdict_revolution=DECISION_REVOLUTION):
        self.samples_per_rev = int(samples_per_rev)
        self.baseline = int(baseline)
        self.verdict_revolution = int(verdict_revolution)
        self.revolutions = 0  # completed revolutions
        self.skipped = 0  # samples not in a complete, tacho-aligned revolution
        self.verdict = None  # Decision of the verdict revolution, once reached
        self._sum = None
        self._expected = 0
        self._count = 0

    def push(self, prob, phase):
        prob, phase = np.asarray(prob, dtype=float), int(phase)
        if self._sum is not None and phase != self._expected:  # gap or jump: drop open revolution
            self.skipped += self._count
            self._sum = None
        if self._sum is None:
            if phase != 0:
                self.skipped += 1
                return None
            self._sum, self._count = np.zeros_like(prob), 0
        self._sum = self._sum + prob
        self._count += 1
        self._expected = (phase + 1) % self.samples_per_rev
        if phase != self.samples_per_rev - 1:
            return None
        decision = decide(self._sum / self._sum.sum(axis=-1, keepdims=True), self.baseline)
        self._sum = None
        self.revolutions += 1
        if self.revolutions == self.verdict_revolution:
            self.verdict = decision
        return decision


# ------------------------------------------------------------------ the evidence decision (E31)
# E11 on the last revolution, E31 on the run's evidence, or E36/E37 on the run's innovations'
# synchronous average (core/innovation_decision.py; study cells only, not the MMAE node)
DECISIONS = ('argmax', 'evidence', 'innovation_tsa')
DEFAULT_DESIGN_P_FA = 0.05           # as the classical detector's (core/classical.py)


@dataclasses.dataclass(frozen=True)
class EvidenceDecision:
    """E31: a threshold on the run's evidence, learnt from healthy runs at a design p_FA.

    E11 decides by the argmax of the hypotheses' probabilities, with no threshold: wherever the
    healthy runs' evidence is not centred where the filters' model says (a model error left
    after the calibration, which over a run of 50 revolutions adds up), its p_FA is whatever
    that error makes it. The classical detector instead thresholds its statistic where healthy
    runs put it. E31 does the same with the bank's own evidence: with l_j the run's summed
    log-likelihood ratio of fault j to the baseline (E19) and mu_j, s_j its mean and standard
    deviation over K healthy calibration runs,

        t_j = (l_j - mu_j) / s_j,   detected if max_j t_j > c,   j* = argmax_j t_j      (E31)

    c = Phi^-1((1 - p_FA)^(1 / (J - 1))) (Sidak: the J - 1 standardised ratios taken as
    independent Gaussians, conservative for correlated ones). Identification by the largest
    standardised ratio: for a linear Gaussian model t_j is the projection of the run's
    whitened residual on fault j's signature direction (the matched filter with a free
    amplitude, as the classical detector's GLRT identification), robust to a severity that is
    not the modelled one. The statistics are learnt on the calibration's own healthy runs
    (in-sample: their baseline was averaged from them, 1/K of each run's own deviation)."""

    mean: np.ndarray       # (J - 1,) mu_j over the healthy runs, faults in bank order
    sd: np.ndarray         # (J - 1,) s_j
    design_p_fa: float
    runs: int
    baseline: int = 0

    @property
    def threshold(self) -> float:
        from scipy.stats import norm
        k = len(self.mean)
        return float(norm.ppf((1.0 - self.design_p_fa) ** (1.0 / k)))

    @classmethod
    def learn(cls, log_lik, design_p_fa: float = DEFAULT_DESIGN_P_FA, baseline: int = 0,
              used=None) -> EvidenceDecision:
        """From the bank's per-sample log-likelihoods (runs, samples, J) on healthy runs."""
        from hums_mmae.core.sequential import run_evidence
        _, ratio, _ = run_evidence(log_lik, used, baseline)
        return cls.from_ratios(ratio, design_p_fa, baseline)

    @classmethod
    def from_ratios(cls, ratio, design_p_fa: float = DEFAULT_DESIGN_P_FA,
                    baseline: int = 0) -> EvidenceDecision:
        """From the healthy runs' evidence ratios l (runs, J) (E19; l_baseline = 0): e.g. runs
        held out of the calibration that scored them (tools/calibrate.healthy_statistics)."""
        if not 0.0 < design_p_fa < 1.0:
            raise ParameterError(f'design_p_fa = {design_p_fa!r}: in (0, 1)')
        ratio = np.asarray(ratio, dtype=float)
        if ratio.ndim != 2 or not 0 <= baseline < ratio.shape[1]:
            raise DimensionError(f'ratio must have shape (runs, J) with the baseline {baseline} '
                                 f'in it, got {ratio.shape}')
        faults = np.delete(ratio, baseline, axis=-1)
        if not np.isfinite(faults).all():
            raise ParameterError('the healthy runs\' evidence has values that are not finite')
        if faults.shape[0] < 3:
            raise ParameterError(f'{faults.shape[0]} healthy runs cannot set an evidence '
                                 'threshold: at least 3')
        sd = faults.std(axis=0, ddof=1)
        sd = np.maximum(sd, 1e-9 * np.maximum(1.0, np.abs(faults.mean(axis=0))))
        return cls(faults.mean(axis=0), sd, float(design_p_fa), int(faults.shape[0]),
                   int(baseline))

    def standardised(self, log_lik, used=None) -> np.ndarray:
        """(runs, J - 1) t_j of runs from their per-sample log-likelihoods."""
        from hums_mmae.core.sequential import run_evidence
        _, ratio, _ = run_evidence(log_lik, used, self.baseline)
        return (np.delete(ratio, self.baseline, axis=-1) - self.mean) / self.sd

    def decide(self, log_lik, used=None) -> np.ndarray:
        """(runs,) the identified hypothesis index (the baseline when not detected)."""
        from hums_mmae.core.sequential import run_evidence
        return self.decide_sums(run_evidence(log_lik, used, self.baseline)[0])

    def decide_sums(self, log_lik_sums) -> np.ndarray:
        """(runs,) E31 on each run's summed log-likelihoods L (runs, J) (E19: the MMAE node's
        run evidence); the identified index, the baseline when not detected."""
        L = np.asarray(log_lik_sums, dtype=float)
        if L.ndim != 2 or L.shape[1] != len(self.mean) + 1:
            raise DimensionError(f'log_lik_sums must have shape (runs, J={len(self.mean) + 1}), '
                                 f'got {L.shape}')
        ratio = L - L[:, self.baseline:self.baseline + 1]
        t = (np.delete(ratio, self.baseline, axis=-1) - self.mean) / self.sd
        best = np.argmax(t, axis=-1)
        faults = np.delete(np.arange(t.shape[-1] + 1), self.baseline)
        return np.where(t.max(axis=-1) > self.threshold, faults[best], self.baseline)

    def to_dict(self) -> dict:
        return {'rule': 'E31', 'mean': self.mean.tolist(), 'sd': self.sd.tolist(),
                'design_p_fa': self.design_p_fa, 'runs': self.runs, 'baseline': self.baseline,
                'threshold': self.threshold}

    @classmethod
    def from_dict(cls, doc: dict) -> EvidenceDecision:
        return cls(np.asarray(doc['mean'], float), np.asarray(doc['sd'], float),
                   float(doc['design_p_fa']), int(doc['runs']), int(doc.get('baseline', 0)))
