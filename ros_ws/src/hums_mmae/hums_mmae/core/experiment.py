"""Statistical experiment over N single runs with threshold n_D (docs/method.md section 6, E12/E13).

n = number of the N runs that detected damage, binomial(N, p). "Damage" (H1) when n >= n_D.
Both tails are the regularised incomplete beta function (scipy.special.betainc, what
scipy.stats.binom.sf evaluates), accurate for tails far below machine epsilon, unlike 1 - cdf.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import special

from hums_mmae.core.errors import ParameterError


def _probability(name, value, open_low=False, open_high=False):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    low_ok = value > 0.0 if open_low else value >= 0.0
    high_ok = value < 1.0 if open_high else value <= 1.0
    if not (np.isfinite(value) and low_ok and high_ok):
        interval = ("(" if open_low else "[") + "0, 1" + (")" if open_high else "]")
        raise ParameterError(f"{name} must be a probability in {interval}, got {value}")
    return value


def _count(name, value, minimum):
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def p_tail(n_total, n_threshold, p):
    """P(n >= n_D) for n ~ binomial(N, p): E12 with p = p_FA, E13 with p = p_D.

    Vectorised over numpy broadcasting of the three arguments. n_D <= 0 gives 1, n_D > N gives 0.
    """
    n_total = np.asarray(n_total)
    n_threshold = np.asarray(n_threshold)
    p = np.asarray(p, dtype=float)
    if np.any(n_total < 0) or np.any((p < 0) | (p > 1) | ~np.isfinite(p)):
        raise ParameterError("p_tail needs N >= 0 and probabilities in [0, 1]")
    # P(n >= n_D) = I_p(n_D, N - n_D + 1), the regularised incomplete beta function: what
    # scipy.stats.binom.sf(n_D - 1, N, p) evaluates (bit for bit over N <= 500, tested), without
    # importing scipy.stats (~1 s of the launcher's start-up, which designs the experiment)
    n_total, n_threshold, p = np.broadcast_arrays(n_total, n_threshold, p)
    inside = (n_threshold >= 1) & (n_threshold <= n_total)
    a = np.where(inside, n_threshold, 1)
    tail = special.betainc(a, np.where(inside, n_total - a + 1, 1), p)
    out = np.where(n_threshold <= 0, 1.0, np.where(inside, tail, 0.0))
    return out[()] if out.ndim == 0 else out


@dataclasses.dataclass(frozen=True)
class DocCurve:
    """Detector operating characteristic of an N-run experiment, one point per n_D = 0..N+1."""

    n_total: int
    n_threshold: np.ndarray
    p_fa: np.ndarray  # E12
    p_d: np.ndarray  # E13


def doc_curve(n_total, p_fa, p_d) -> DocCurve:
    n_total = _count("N", n_total, 1)
    p_fa, p_d = _probability("p_fa", p_fa), _probability("p_d", p_d)
    thresholds = np.arange(n_total + 2)
    return DocCurve(n_total, thresholds, p_tail(n_total, thresholds, p_fa),
                    p_tail(n_total, thresholds, p_d))


@dataclasses.dataclass(frozen=True)
class Design:
    achievable: bool
    n_total: int | None  # smallest N meeting both targets
    n_threshold: int | None  # its n_D (the one with the largest P_D among those with P_FA ok)
    P_FA: float | None
    P_D: float | None
    message: str


def design(p_fa, p_d, target_pfa=0.05, target_pd=0.95, n_max=500) -> Design:
    """Smallest N <= n_max (and its n_D) with P_FA <= target_pfa and P_D >= target_pd.

    For each N the best threshold is the smallest n_D with P_FA(n_D) <= target_pfa (both tails
    decrease with n_D, so it maximises P_D under the false-alarm constraint). Every N is
    scanned in increasing order, so the answer is the smallest N even where feasibility is not
    monotone in N.
    """
    p_fa, p_d = _probability("p_fa", p_fa), _probability("p_d", p_d)
    target_pfa = _probability("target_pfa", target_pfa, open_high=True)
    target_pd = _probability("target_pd", target_pd, open_low=True)
    n_max = _count("n_max", n_max, 1)
    if not p_d > p_fa:
        raise ParameterError(f"the single run must detect better than it false-alarms: need "
                             f"p_d > p_fa, got p_d={p_d}, p_fa={p_fa}")
    n_totals = np.arange(1, n_max + 1)[:, None]
    thresholds = np.arange(n_max + 2)[None, :]
    valid = thresholds <= n_totals + 1
    pfa = np.where(valid, p_tail(n_totals, thresholds, p_fa), 0.0)
    pd = np.where(valid, p_tail(n_totals, thresholds, p_d), 0.0)
    fa_ok = valid & (pfa <= target_pfa)
    best = np.argmax(fa_ok, axis=1)  # smallest n_D meeting the false-alarm target (always exists)
    rows = np.arange(n_max)
    meets = pd[rows, best] >= target_pd
    if not meets.any():
        closest = int(np.argmax(pd[rows, best]))
        return Design(False, None, None, None, None,
                      f"not achievable within N <= {n_max}: the best P_D with P_FA <= {target_pfa} "
                      f"is {pd[closest, best[closest]]:.4g} (N={closest + 1}, "
                      f"n_D={int(best[closest])})")
    i = int(np.argmax(meets))
    return Design(True, i + 1, int(best[i]), float(pfa[i, best[i]]), float(pd[i, best[i]]),
                  f"N={i + 1} runs, decide damage when n >= {int(best[i])}")


def experiment_report(pfa, pd, target_pfa=0.05, target_pd=0.95, n_max=500) -> dict:
    """JSON-ready result of ``hums experiment``: the design and the DOC curve at its N."""
    result = design(pfa, pd, target_pfa, target_pd, n_max)
    report = {"p_fa": float(pfa), "p_d": float(pd), "target_pfa": float(target_pfa),
              "target_pd": float(target_pd), "n_max": int(n_max),
              "achievable": result.achievable, "N": result.n_total, "n_D": result.n_threshold,
              "P_FA": result.P_FA, "P_D": result.P_D, "message": result.message, "doc": None}
    if result.achievable:
        curve = doc_curve(result.n_total, pfa, pd)
        report["doc"] = {"n_D": curve.n_threshold.tolist(), "P_FA": curve.p_fa.tolist(),
                         "P_D": curve.p_d.tolist()}
    return report
