"""The single-run step of the filter bank, compiled: the MMAE node's per-sample arithmetic.

One complete sample of one run with every hypothesis on its periodic steady state (bank.py's
fast path) is, per hypothesis j, one affine map of the column [x^-, z - y0, u, 1]:

    [w_j ; x^-_next,j] = M_j(phase) [x^-_j ; z - y0_j(phase) ; u ; 1]

with w_j = L_j^-1 (z - y0_j - d_j u - h_j x^-_j) the whitened residual (E6) and
x^-_next = (phi_j - K_j h_j) x^-_j + K_j (z - y0_j) + (b_j - K_j d_j) u + c_j the prediction
(E5, E7), u the sample's known inputs (E16; p = 0 for a bank without). Then
log f_j = -(m log 2 pi + log det A_j + |w_j|^2) / 2 (E8) and the probability recursion with
its floor (E9) over the J hypotheses, the batch's own ``posterior.floored_update``.

``bank.py`` does the same with numpy (a matmul per phase over all hypotheses, then Python
floats for E9): right for a batch, where each call covers many runs or samples, but a live
step is one sample of one run, and there the ~20 numpy and Python calls cost 40 us a sample
against ~3 us of arithmetic. This kernel does the sample in one compiled call. The map is
read transposed (M_j^T: (n + m + 1, m + n) per hypothesis, C order), so the inner loop runs
along the output rows with independent sums (it vectorises); each output is still the plain
sum over its column entries in column order.

It is the batch's arithmetic to rounding, not bit for bit (BLAS sums in its own order):
tests/core/test_core_live_step.py holds it to 1e-12 against ``FilterBank.run``. Two live
banks fed the same samples agree bit for bit (a replay reproduces the recorded
probabilities). The kernel compiles on first use (~1 s) into __pycache__ (cache=True);
``FilterBank.prepare_live`` triggers that at the node's start, not at its first sample.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hums_mmae.core.posterior import JIT_OPTIONS, floored_update

ACCEPTED = 0
NONFINITE = 1  # some hypothesis's log-likelihood is NaN / Inf: the general path decides


@njit(**JIT_OPTIONS)
def single_step(map_t, y0, ll_const, z, u, x, log_p, kept_mass, p_min, log_floor, out):
    """One complete sample of one run (module docstring).

    map_t (J, n + m + p + 1, m + n): M_j^T of this phase; y0 (J, m) and ll_const (J,) of this
    phase (ll_const = m log 2 pi + log det A_j); z (m,) finite; u (p,) the known inputs (finite,
    p = 0 without); x (J, n) the predicted state;
    log_p (J,) the log-probabilities before the sample; kept_mass (J,) the floor's masses
    (posterior.kept_masses).
    out (J, n + m + 4) is written: [:, :n] x^- next, [:, n:n+m] w, then the columns
    n+m: |w|^2, n+m+1: log f (E8), n+m+2: log p after E9, n+m+3: p.
    Returns ACCEPTED, or NONFINITE (then only the first columns were written: the state
    must not be taken from ``out``)."""
    n_hyp, cols, rows = map_t.shape
    m, p = z.shape[0], u.shape[0]
    n = cols - m - p - 1
    c_quad, c_lik, c_logp, c_p = n + m, n + m + 1, n + m + 2, n + m + 3
    acc = np.empty(rows)
    finite = True
    for j in range(n_hyp):
        mj = map_t[j]
        for r in range(rows):  # the constant column first, then x, then z - y0
            acc[r] = mj[cols - 1, r]
        for c in range(n):
            xc = x[j, c]
            for r in range(rows):
                acc[r] += mj[c, r] * xc
        for c in range(m):
            dz = z[c] - y0[j, c]
            for r in range(rows):
                acc[r] += mj[n + c, r] * dz
        for c in range(p):
            uc = u[c]
            for r in range(rows):
                acc[r] += mj[n + m + c, r] * uc
        quad = 0.0
        for r in range(m):  # rows 0..m-1: w; m..m+n-1: x^- next
            w = acc[r]
            out[j, n + r] = w
            quad += w * w
        for r in range(n):
            out[j, r] = acc[m + r]
        ll = -0.5 * (quad + ll_const[j])  # E8
        out[j, c_quad] = quad
        out[j, c_lik] = ll
        if not math.isfinite(ll):
            finite = False
    if not finite:
        return NONFINITE
    # E9 with the floor p_min, in the log domain: the batch's own update (posterior.py)
    floored_update(log_p, out[:, c_lik], kept_mass, p_min, log_floor, out[:, c_logp],
                   np.empty((3, n_hyp)))
    for j in range(n_hyp):
        out[j, c_p] = math.exp(out[j, c_logp])
    return ACCEPTED
