"""The hypothesis probabilities' recursion with its floor (E9), compiled: the fast path's form.

One sample of log p <- apply_floor(normalise(log p + log f), p_min), bank.py's general-path
update, in fewer operations: with b = log p + log f, top = max_j b_j and e = exp(b - top) (so
the largest e is 1 and nothing overflows; an e that underflows belongs to a hypothesis far
below the floor), the floor is the same water-filling p'_j = max(p_min, lam e_j) with the
unique lam > 0 making sum_j p'_j = 1. lam for "the t largest kept" is
(1 - (J - t) p_min) / (sum of the t largest e) (``kept_mass[t - 1]`` over that sum), and
"consistent" (lam_t e_(t) >= p_min) holds for a prefix t = 1..t*, whose lam (the smallest of
the consistent ones) is the one. log p'_j = b_j - top + log lam for the kept hypotheses, exactly
log(p_min) for the others; with p_min = 0 it is the plain normalisation. b - top is formed
first, then log lam (or -log sum e) added: the result sums to 1 to rounding even when |b| is
large (a huge common log-likelihood), as with apply_floor.

The batch's fast path (``posterior_block``: every run over a block of samples) and the live
step (live_step.py) call the same ``floored_update``, so a batch of one run and the live step
do the same E9 arithmetic. Per sample of a 150-run batch this replaced ten numpy calls over
(J, runs) arrays (41 us a sample, as much as the filters' matmul) by a loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# the core's compiled kernels (here and live_step.py): cached next to the source; no fastmath:
# IEEE operations in the written order, NaN / Inf propagate (to the finiteness checks)
JIT_OPTIONS = {"cache": True, "fastmath": False, "error_model": "numpy", "boundscheck": False}


def kept_masses(n_hyp: int, p_min: float) -> np.ndarray:
    """kept_mass[t - 1] = 1 - (J - t) p_min: the mass the t largest share when the others sit
    on the floor."""
    return np.ascontiguousarray(1.0 - (n_hyp - np.arange(1, n_hyp + 1)) * p_min)


@njit(**JIT_OPTIONS)
def floored_update(log_p, log_lik, kept_mass, p_min, log_floor, out, scratch):
    """One run, one sample (module docstring): out (J,) = the floored posterior log p'.
    log_p, log_lik: (J,) finite log-probabilities before the sample, log-likelihoods (E8);
    scratch: (3, J) work space (no allocation per sample)."""
    n_hyp = log_p.shape[0]
    b, e, ordered = scratch[0], scratch[1], scratch[2]
    top = -np.inf
    for j in range(n_hyp):
        b[j] = log_p[j] + log_lik[j]
        top = max(top, b[j])
    total = 0.0
    smallest = np.inf
    for j in range(n_hyp):
        e[j] = math.exp(b[j] - top)
        total += e[j]
        smallest = min(smallest, e[j])
    if p_min == 0.0 or smallest >= p_min * total:  # nothing below the floor
        c = math.log(total)
        for j in range(n_hyp):
            out[j] = b[j] - top - c
        return
    for j in range(n_hyp):  # e in descending order (insertion sort: J is a handful)
        v = e[j]
        i = j
        while i > 0 and ordered[i - 1] < v:
            ordered[i] = ordered[i - 1]
            i -= 1
        ordered[i] = v
    running = 0.0
    lam = 0.0
    for i in range(n_hyp):
        running += ordered[i]
        lam_t = kept_mass[i] / running
        if lam_t * ordered[i] < p_min:  # consistency is a prefix: stop at the first miss
            break
        lam = lam_t
    c = math.log(lam)
    kept = p_min / lam
    for j in range(n_hyp):
        out[j] = b[j] - top + c if e[j] > kept else log_floor


@njit(**JIT_OPTIONS)
def posterior_block(log_p, log_lik, kept_mass, p_min, log_floor, out):
    """Every run over a block of samples: log_p (runs, J) before the block, log_lik
    (runs, T, J) finite -> out (runs, T, J) the posterior after each sample."""
    n_runs, n_t, n_hyp = log_lik.shape
    scratch = np.empty((3, n_hyp))
    for r in range(n_runs):
        floored_update(log_p[r], log_lik[r, 0], kept_mass, p_min, log_floor, out[r, 0], scratch)
        for t in range(1, n_t):
            floored_update(out[r, t - 1], log_lik[r, t], kept_mass, p_min, log_floor, out[r, t],
                           scratch)
