"""Covariance side of the filters: the one-step-predictor Riccati recursion with correlated
noise, and its periodic steady state per model (shared by every run, docs/method.md section 3).

Convention (DiscreteModel, phase k): x_k^- and P_k^- are the predicted mean/covariance before
measurement z_k. With cov(w_k, v_k) = s_k:

    A_k   = h_k P_k^- h_k^T + r_k                                  (E7)
    K_k   = (phi_k P_k^- h_k^T + s_k) A_k^-1                       one-step predictor gain
    P_k+1 = phi_k P phi_k^T + qd_k - K_k A_k K_k^T

P_k+1 is evaluated in the equivalent "Joseph" form, a sum of two PSD terms,

    P_k+1 = (phi - K h) P (phi - K h)^T + [I, -K] [[qd, s], [s^T, r]] [I, -K]^T,

then symmetrised, so rounding cannot make it indefinite.

Missing channels: with a boolean ``present`` mask the missing rows of h and columns of s are
zeroed and the missing rows/columns of r replaced by the identity. A then is (after a
permutation) block-diagonal [A_present, I], so its Cholesky factor, log-determinant, the gain
and the covariance update are exactly those of the reduced channel set, and missing channels
contribute nothing. With all channels missing the step is predict-only.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import os
from pathlib import Path

import numpy as np

from hums_mmae.core.errors import ConvergenceError, DimensionError, NotPositiveDefiniteError

RICCATI_RTOL = 1e-10
MAX_PERIODS = 2000
_CACHE_SIZE = 256


def _sym(a):
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _t(a):
    return np.swapaxes(a, -1, -2)


@dataclasses.dataclass(frozen=True)
class StepCovariances:
    """Output of one Riccati step (arrays batched over the leading axes of the inputs)."""

    p_next: np.ndarray  # (..., n, n) predicted covariance of the next sample
    a: np.ndarray  # (..., m, m) residual covariance (E7)
    a_chol: np.ndarray  # (..., m, m) lower Cholesky factor of a
    logdet_a: np.ndarray  # (...,)
    gain: np.ndarray  # (..., n, m) one-step predictor gain K


def mask_measurement(h, r, s, present):
    """Measurement arrays for a channel subset (see module doc). present: (..., m) bool."""
    present = np.asarray(present, dtype=bool)
    both = present[..., :, None] & present[..., None, :]
    h_eff = np.where(present[..., :, None], h, 0.0)
    r_eff = np.where(both, r, np.eye(r.shape[-1]))
    s_eff = np.where(present[..., None, :], s, 0.0)
    return h_eff, r_eff, s_eff


def cholesky(a, what="residual covariance A"):
    try:
        return np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError(
            f"{what} (shape {a.shape}) is not positive definite; "
            f"smallest eigenvalue {np.linalg.eigvalsh(a).min():.3g}") from None


def riccati_step(p, phi, h, qd, r, s, present=None) -> StepCovariances:
    """One step of the recursion above, batched over leading axes (numpy broadcasting)."""
    if present is not None:
        h, r, s = mask_measurement(h, r, s, present)
    pht = p @ _t(h)
    a = _sym(h @ pht + r)  # E7
    a_chol = cholesky(a)
    logdet_a = 2.0 * np.log(np.diagonal(a_chol, axis1=-2, axis2=-1)).sum(axis=-1)
    cross = phi @ pht + s  # cov(x_{k+1}, z_k | past)
    gain = _t(np.linalg.solve(a, _t(cross)))  # K = cross A^-1 (A symmetric)
    f_closed = phi - gain @ h
    noise = qd - gain @ _t(s) - s @ _t(gain) + gain @ r @ _t(gain)
    p_next = _sym(f_closed @ p @ _t(f_closed) + _sym(noise))
    return StepCovariances(p_next, a, a_chol, logdet_a, gain)


# ---------------------------------------------------------------------- periodic solution
@dataclasses.dataclass(frozen=True)
class PeriodicSolution:
    """Periodic steady state of one model, per phase k = 0..N-1."""

    p_pred: np.ndarray  # (N, n, n) predicted covariance P_k^-
    a: np.ndarray  # (N, m, m) residual covariance A_k (E7)
    a_chol: np.ndarray  # (N, m, m) lower Cholesky factor of A_k
    a_chol_inv: np.ndarray  # (N, m, m) L_k^-1: whitened residual = L^-1 r
    a_inv: np.ndarray  # (N, m, m)
    logdet_a: np.ndarray  # (N,)
    gain: np.ndarray  # (N, n, m) one-step predictor gain K_k
    periods: int  # whole periods from p0 (doubled, then recursed) until convergence
    rel_change: float  # last max relative change of P_0^- over one period


_cache: collections.OrderedDict[tuple, PeriodicSolution] = collections.OrderedDict()
_stats = {"hits": 0, "solves": 0, "disk_hits": 0}
_disk: dict = {"dir": None}  # set_disk_cache


def cache_info() -> dict:
    """Counters of the solution cache: hits, solves (models solved), disk_hits (read from the
    disk cache), size."""
    return {"hits": _stats["hits"], "solves": _stats["solves"], "disk_hits": _stats["disk_hits"],
            "size": len(_cache), "disk_dir": _disk["dir"]}


def clear_cache() -> None:
    _cache.clear()
    _stats.update(hits=0, solves=0, disk_hits=0)


def set_disk_cache(directory) -> None:
    """Also keep the periodic solutions as .npz files in ``directory`` (None: memory only, the
    default). The solve is the bulk of a bank's build (about 5 s of CPU a model on the
    every-sensor bank): a process that builds the same bank again (the MMAE node at every
    start, the study's workers) reads it instead. Files are named by the model's fingerprint,
    the tolerances and a hash of this module's source (a change of the recursion invalidates
    them); the arrays read back are the ones solved, bit for bit."""
    _disk["dir"] = None if directory is None else str(directory)


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:12]


def _disk_path(key) -> Path | None:
    if _disk["dir"] is None:
        return None
    fingerprint, rtol, max_periods = key
    tag = hashlib.sha256(repr((fingerprint, rtol, max_periods, _source_digest())).encode())
    return Path(_disk["dir"]) / f"riccati-{tag.hexdigest()[:24]}.npz"


def _disk_load(key) -> PeriodicSolution | None:
    path = _disk_path(key)
    if path is None or not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {f.name: data[f.name] for f in dataclasses.fields(PeriodicSolution)}
    except (OSError, ValueError, KeyError):  # unreadable or from another layout: solve again
        return None
    fields["periods"], fields["rel_change"] = int(fields["periods"]), float(fields["rel_change"])
    return PeriodicSolution(**fields)


def _disk_store(key, solution: PeriodicSolution) -> None:
    path = _disk_path(key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, **{f.name: np.asarray(getattr(solution, f.name))
                         for f in dataclasses.fields(PeriodicSolution)})
        tmp.replace(path)  # atomic: a concurrent reader sees the whole file or none
    except OSError:  # a read-only or full disk: the solution stays in memory only
        pass


def periodic_solution(model, rtol=RICCATI_RTOL, max_periods=MAX_PERIODS) -> PeriodicSolution:
    return periodic_solutions([model], rtol, max_periods)[0]


def periodic_solutions(models, rtol=RICCATI_RTOL, max_periods=MAX_PERIODS) -> list:
    """Periodic solutions of several models (same N and m), cached by model content
    (``DiscreteModel.fingerprint``); the models not yet cached are solved together."""
    keys = [(m.fingerprint, float(rtol), int(max_periods)) for m in models]
    missing = {}
    for key, model in zip(keys, models):
        if key in _cache:
            _cache.move_to_end(key)
            _stats["hits"] += 1
        elif key not in missing and (stored := _disk_load(key)) is not None:
            _cache[key] = stored
            _stats["disk_hits"] += 1
        else:
            missing.setdefault(key, model)
    if missing:
        solved = _solve_batch(list(missing.values()), rtol, max_periods)
        _stats["solves"] += len(solved)
        for key, solution in zip(missing, solved):
            _cache[key] = solution
            _disk_store(key, solution)
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return [_cache[key] for key in keys]


def pad_stack(models):
    """Stack the covariance-relevant arrays of J models, zero-padding states to the largest n.
    Padded states have zero dynamics, noise, output and initial covariance, so they stay at
    zero covariance and change nothing (used by the bank as well)."""
    n_phases, m = models[0].n_phases, models[0].n_channels
    for model in models:
        if (model.n_phases, model.n_channels) != (n_phases, m):
            raise DimensionError(
                f"all models must share N and m: {models[0].name!r} has (N, m) = {(n_phases, m)}, "
                f"{model.name!r} has {(model.n_phases, model.n_channels)}")
    j, n = len(models), max(model.n_states for model in models)
    out = {"phi": np.zeros((j, n_phases, n, n)), "qd": np.zeros((j, n_phases, n, n)),
           "h": np.zeros((j, n_phases, m, n)), "s": np.zeros((j, n_phases, n, m)),
           "c": np.zeros((j, n_phases, n)), "x0": np.zeros((j, n)), "p0": np.zeros((j, n, n)),
           "r": np.stack([model.r for model in models]),
           "y0": np.stack([model.y0 for model in models])}
    for i, model in enumerate(models):
        k = model.n_states
        out["phi"][i, :, :k, :k] = model.phi
        out["qd"][i, :, :k, :k] = model.qd
        out["h"][i, :, :, :k] = model.h
        out["s"][i, :, :k, :] = model.s
        out["c"][i, :, :k] = model.c
        out["x0"][i, :k] = model.x0
        out["p0"][i, :k, :k] = model.p0
    return out


DOUBLING_HANDOVER = 1e-9   # doubling hands over to the recursion at this relative change
STALL_BELOW = 1e-6         # ... or where its moves stop shrinking below this (its rounding)


def _phase_maps(arr):
    """Each phase's one-step Riccati map in the form P -> A P (I + G P)^-1 A^T + Q (the
    recursion above with the correlated noise taken out: A = phi - s r^-1 h, G = h^T r^-1 h,
    Q = qd - s r^-1 s^T, the Schur complement of the joint noise covariance, PSD).
    Arrays (J, N, n, n)."""
    r_inv_h = np.linalg.solve(arr["r"], arr["h"])                  # (J, N, m, n)
    a = arr["phi"] - arr["s"] @ r_inv_h
    g = _sym(_t(arr["h"]) @ r_inv_h)
    q = _sym(arr["qd"] - arr["s"] @ np.linalg.solve(arr["r"], _t(arr["s"])))
    return a, g, q


def _compose(first, second):
    """The map `second` after `first`, again of the form P -> A P (I + G P)^-1 A^T + Q:
        A = A2 (I + Q1 G2)^-1 A1,  G = G1 + A1^T G2 (I + Q1 G2)^-1 A1,
        Q = Q2 + A2 Q1 (I + G2 Q1)^-1 A2^T
    (the composition rule of the structure-preserving doubling algorithm; I + Q G has the
    eigenvalues of I + Q^1/2 G Q^1/2 >= 1, so the solves are well posed)."""
    a1, g1, q1 = first
    a2, g2, q2 = second
    eye = np.eye(a1.shape[-1])
    w = np.linalg.solve(eye + q1 @ g2, a1)
    v = np.linalg.solve(eye + g2 @ q1, _t(a2))
    return a2 @ w, _sym(g1 + _t(a1) @ g2 @ w), _sym(q2 + a2 @ q1 @ v)


def _apply(m, p):
    """The map m at P: A P (I + G P)^-1 A^T + Q, with P (I + G P)^-1 = solve(I + P G, P)."""
    a, g, q = m
    x = np.linalg.solve(np.eye(p.shape[-1]) + p @ g, p)
    return _sym(a @ _sym(x) @ _t(a) + q)


def _period_map(maps):
    """The one-period map f_{N-1} o ... o f_0, composed as a balanced tree (log2 N batched
    levels instead of N sequential steps)."""
    a, g, q = maps
    while a.shape[1] > 1:
        k = a.shape[1] // 2 * 2
        pair = _compose((a[:, 0:k:2], g[:, 0:k:2], q[:, 0:k:2]),
                        (a[:, 1:k:2], g[:, 1:k:2], q[:, 1:k:2]))
        if k < a.shape[1]:        # an odd phase count: the last map waits for the next level
            pair = tuple(np.concatenate([x, y[:, k:]], axis=1) for x, y in zip(pair, (a, g, q)))
        a, g, q = pair
    return a[:, 0], g[:, 0], q[:, 0]


def _not_converged(models, converged, max_periods, periods, change):
    bad = [models[i].name for i in np.nonzero(~converged)[0]]
    return ConvergenceError(
        f"periodic Riccati solution of {bad} did not converge in {max_periods} periods "
        f"(last max relative change of P_0 over {periods} periods: {change[~converged]}); the "
        f"model may be undetectable or unstabilisable, or raise max_periods")


def _doubling(models, arr, rtol, max_periods):
    """P_0^- near convergence by doubling: with M the one-period map, M^(2^j) is composed from
    M^(2^(j-1)) (one composition), and M^(2^j)(p0) is exactly the recursion's iterate after 2^j
    whole periods from the model's p0. Convergence is quadratic in j. It hands over once the
    last doubling moved P by at most max(rtol, DOUBLING_HANDOVER) (relative, max norm), or once
    the moves stop shrinking below STALL_BELOW: the composed maps carry rounding errors of
    their own (up to ~1e-10 relative measured on the case-3 banks), which the recursion, a
    contraction, does not. Returns (P_0, periods)."""
    p0 = arr["p0"]
    power = _period_map(_phase_maps(arr))
    p = _apply(power, p0)
    periods = 1
    done = np.zeros(len(models), dtype=bool)
    change = prev_change = np.full(len(models), np.inf)
    while not done.all():
        if 2 * periods > max_periods:
            raise _not_converged(models, done, max_periods, periods, change)
        power = _compose(power, power)
        periods *= 2
        p_next = _apply(power, p0)
        if not np.all(np.isfinite(p_next)):
            raise ConvergenceError(f"periodic Riccati recursion diverged (non-finite P) "
                                   f"after {periods} periods")
        scale = np.abs(p_next).max(axis=(1, 2))
        change = np.abs(p_next - p).max(axis=(1, 2)) / np.maximum(scale, 1e-300)
        done |= (change <= max(rtol, DOUBLING_HANDOVER)) | (
            (change <= STALL_BELOW) & (change > 0.5 * prev_change))
        prev_change = change
        p = p_next
    return p, periods


def _recursion(models, arr, p, periods, rtol, max_periods):
    """The recursion iterated period by period from P until the geometric-tail estimate of the
    remaining change is below rtol (docs/mmae.md section 2). Returns (P_0, periods, change)."""
    n_phases = models[0].n_phases
    converged = np.zeros(len(models), dtype=bool)
    prev_change = np.full(len(models), np.nan)
    change = np.full(len(models), np.inf)
    while not converged.all():
        if periods >= max_periods:
            raise _not_converged(models, converged, max_periods, periods, change)
        p_start = p
        for k in range(n_phases):
            p = riccati_step(p, arr["phi"][:, k], arr["h"][:, k], arr["qd"][:, k],
                             arr["r"][:, k], arr["s"][:, k]).p_next
        periods += 1
        if not np.all(np.isfinite(p)):
            raise ConvergenceError(f"periodic Riccati recursion diverged (non-finite P) "
                                   f"after {periods} periods")
        scale = np.abs(p).max(axis=(1, 2))
        change = np.abs(p - p_start).max(axis=(1, 2)) / np.maximum(scale, 1e-300)
        # Geometric tail estimate of the remaining error: change / (1 - rho), with the
        # contraction rate rho estimated from successive changes and capped at 0.99.
        rho = np.where(np.isfinite(prev_change) & (prev_change > 0),
                       change / np.where(prev_change > 0, prev_change, 1.0), 0.99)
        tail = change / (1.0 - np.clip(rho, 0.0, 0.99))
        converged |= (change == 0.0) | (tail <= rtol)
        prev_change = change
    return p, periods, change


def _solve_batch(models, rtol, max_periods):
    """Doubling to near the periodic solution (a few compositions instead of ~100-230 periods
    of N steps for the lightly damped rotor filters), then the recursion's own periods from
    there to its convergence test: a handful of periods from a start that close."""
    arr = pad_stack(models)
    n_phases = models[0].n_phases
    p, periods = _doubling(models, arr, rtol, max_periods)
    p, periods, change = _recursion(models, arr, p, periods, rtol, max_periods)
    # One more period from the converged phase-0 covariance, storing every phase.
    per_phase = []
    for k in range(n_phases):
        out = riccati_step(p, arr["phi"][:, k], arr["h"][:, k], arr["qd"][:, k],
                           arr["r"][:, k], arr["s"][:, k])
        per_phase.append((p, out))
        p = out.p_next
    solutions = []
    for i, model in enumerate(models):
        n = model.n_states
        p_pred = np.stack([pp[i, :n, :n] for pp, _ in per_phase])
        eig = np.linalg.eigvalsh(p_pred)
        if eig[:, 0].min() < -1e-9 * max(eig[:, -1].max(), 1e-300):
            raise NotPositiveDefiniteError(
                f"periodic covariance of {model.name!r} is indefinite: smallest eigenvalue "
                f"{eig[:, 0].min():.3g} (largest {eig[:, -1].max():.3g})")
        a_chol = np.stack([o.a_chol[i] for _, o in per_phase])
        a_chol_inv = np.linalg.inv(a_chol)
        solutions.append(PeriodicSolution(
            p_pred=p_pred, a=np.stack([o.a[i] for _, o in per_phase]), a_chol=a_chol,
            a_chol_inv=a_chol_inv, a_inv=_t(a_chol_inv) @ a_chol_inv,
            logdet_a=np.array([o.logdet_a[i] for _, o in per_phase]),
            gain=np.stack([o.gain[i, :n] for _, o in per_phase]),
            periods=periods, rel_change=float(change[i])))
        for field in dataclasses.fields(PeriodicSolution):
            value = getattr(solutions[-1], field.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
    return solutions
