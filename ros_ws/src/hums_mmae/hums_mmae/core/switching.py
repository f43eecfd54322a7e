"""A Markov transition model between the bank's hypotheses (docs/method.md 4.4, E27): the
IMM-style time update of the hypothesis probabilities that lets the bank follow a fault that
starts during a run. ROS-free; an option of FilterBank (``switching=``, default None: no
transition, every existing result unchanged).

Per revolution, the healthy hypothesis (index 0 by default) becomes each fault with
probability pi (``p_onset``) and a fault becomes healthy with probability rho (``p_recover``,
default 0: a fault does not heal; the floor of E9 still lets the bank leave a wrong fault);
no fault becomes another. T (J x J, row l = from, column j = to):

    T_00 = 1 - (J - 1) pi,  T_0j = pi,  T_j0 = rho,  T_jj = 1 - rho,  T_jk = 0 (j != k != 0)

and before a sample's update (E9) the probabilities are mixed in the log domain,

    log p^-_j = log sum_l T_lj p_l = logsumexp_l (log p_l + log T_lj)                 (E27)

``every="revolution"``: at each phase-0 sample, with T itself. ``every="sample"``: at every
sample with the per-sample matrix of the same construction whose rates are
pi_s = (1 - (1 - (J - 1) pi)^(1/N)) / (J - 1) and rho_s = 1 - (1 - rho)^(1/N): N of its steps are T
exactly when rho = 0 (the healthy row is a pure decay), to first order in rho otherwise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from hums_mmae.core.errors import ParameterError
from hums_mmae.core.posterior import JIT_OPTIONS, floored_update

EVERY = ("revolution", "sample")


@dataclasses.dataclass(frozen=True)
class Switching:
    """The transition model of E27 (module docstring): per-revolution probabilities."""
    p_onset: float          # pi: healthy -> each fault, per revolution
    p_recover: float = 0.0  # rho: a fault -> healthy, per revolution
    every: str = "revolution"
    healthy: int = 0        # the healthy hypothesis's index in the bank

    def __post_init__(self):
        for name in ("p_onset", "p_recover"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or not 0.0 <= value < 1.0:
                raise ParameterError(f"{name} must be a probability in [0, 1), got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.every not in EVERY:
            raise ParameterError(f"every must be one of {EVERY}, got {self.every!r}")
        if isinstance(self.healthy, bool) or int(self.healthy) != self.healthy \
                or self.healthy < 0:
            raise ParameterError(f"healthy must be an index >= 0, got {self.healthy!r}")
        object.__setattr__(self, "healthy", int(self.healthy))

    def validate_for(self, n_hypotheses: int) -> None:
        """The model fits a bank of n_hypotheses: healthy in range, (J - 1) pi < 1."""
        if n_hypotheses < 2:
            raise ParameterError("a transition model needs a bank of >= 2 hypotheses")
        if self.healthy >= n_hypotheses:
            raise ParameterError(f"healthy index {self.healthy} out of range for J = "
                                 f"{n_hypotheses}")
        if (n_hypotheses - 1) * self.p_onset >= 1.0:
            raise ParameterError(f"(J - 1) p_onset must be < 1: J = {n_hypotheses}, p_onset "
                                 f"{self.p_onset}")

    def matrix(self, n_hypotheses: int, samples_per_rev: int = 1) -> np.ndarray:
        """T (J, J), row = from: the revolution's (``every="revolution"``) or the sample's
        (``every="sample"``, N = samples_per_rev)."""
        self.validate_for(n_hypotheses)
        n_faults = n_hypotheses - 1
        pi, rho = self.p_onset, self.p_recover
        if self.every == "sample":
            n = int(samples_per_rev)
            if n < 1:
                raise ParameterError(f"samples_per_rev must be >= 1, got {samples_per_rev}")
            pi = -math.expm1(math.log1p(-n_faults * pi) / n) / n_faults
            rho = -math.expm1(math.log1p(-rho) / n)
        t = np.zeros((n_hypotheses, n_hypotheses))
        faults = [j for j in range(n_hypotheses) if j != self.healthy]
        t[self.healthy, self.healthy] = 1.0 - n_faults * pi
        t[self.healthy, faults] = pi
        t[faults, self.healthy] = rho
        t[faults, faults] = 1.0 - rho
        return t

    def log_matrix(self, n_hypotheses: int, samples_per_rev: int = 1) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return np.ascontiguousarray(np.log(self.matrix(n_hypotheses, samples_per_rev)))

    def mixes_at(self, n_phases: int) -> np.ndarray:
        """(N,) bool: the phases whose sample is preceded by E27."""
        at = np.zeros(n_phases, dtype=bool)
        if self.every == "sample":
            at[:] = True
        else:
            at[0] = True
        return at

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@njit(**JIT_OPTIONS)
def mix(log_p, log_t, out):
    """E27 for one run: out_j = logsumexp_l (log_p_l + log_t[l, j]); log_p (J,) finite,
    log_t (J, J) with -inf for the impossible transitions (T_jj > 0, so out is finite)."""
    n_hyp = log_p.shape[0]
    for j in range(n_hyp):
        top = -np.inf
        for k in range(n_hyp):
            top = max(top, log_p[k] + log_t[k, j])
        total = 0.0
        for k in range(n_hyp):
            total += math.exp(log_p[k] + log_t[k, j] - top)
        out[j] = top + math.log(total)


def mix_runs(log_p: np.ndarray, log_t: np.ndarray) -> np.ndarray:
    """E27 over runs with numpy (the general path): log_p (runs, J) -> (runs, J)."""
    terms = log_p[:, :, None] + log_t[None]  # (runs, from, to)
    top = terms.max(axis=1, keepdims=True)
    return (top + np.log(np.exp(terms - top).sum(axis=1, keepdims=True)))[:, 0]


@njit(**JIT_OPTIONS)
def posterior_block(log_p, log_lik, mix_at, log_t, kept_mass, p_min, log_floor, out):
    """posterior.posterior_block with E27 before the samples flagged in mix_at (T,) bool:
    log_p (runs, J) before the block, log_lik (runs, T, J) finite -> out (runs, T, J)."""
    n_runs, n_t, n_hyp = log_lik.shape
    scratch = np.empty((3, n_hyp))
    prior = np.empty(n_hyp)
    for r in range(n_runs):
        for t in range(n_t):
            before = log_p[r] if t == 0 else out[r, t - 1]
            if mix_at[t]:
                mix(before, log_t, prior)
                floored_update(prior, log_lik[r, t], kept_mass, p_min, log_floor, out[r, t],
                               scratch)
            else:
                floored_update(before, log_lik[r, t], kept_mass, p_min, log_floor, out[r, t],
                               scratch)
