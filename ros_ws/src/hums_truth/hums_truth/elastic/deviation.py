"""The elastic truth flown as its deviation from the trimmed orbit (hums_truth/orbit_deviation.py).

The elastic truth is always the cracked (or undamaged) rotor flown from its own trim with held
process noise, so the deviation step applies to every elastic flight: one evaluation of the
nonlinear 16-mode rotor per sample (fast_rotor._deriv, the RK4 kernel's derivative, with the
sensors' snapshot), then one (4n x (8n + 6)) matrix-vector product, against RK4's four
evaluations. Phi and Gamma come from RK4 at REFERENCE_SUBSTEPS = 1 step per sample: the linear
part is then exactly the RK4 truth's (the integrator this truth had before), and the maps cost
~2 s per rotor instead of ~6 s at 4 steps.

The runs of a kernel chunk advance in lockstep, sample by sample, so the phase's step matrix
(64 x 134 at 16 modes, 69 kB) is read from the cache once for all of them rather than once per
run (the 128 phases' matrices, 8.8 MB, do not stay in the cache).

Measured against RK4 at 4 steps per sample (tests/elastic/test_elastic_deviation.py, `hums bench
--truth`): see docs/elastic.md "cost".
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..integrate import fly_over_runs
from ..orbit_deviation import OrbitDeviationMaps, build_maps, cached_maps, check_maps, maps_source_hash
from . import fast_rotor, hypotheses
from .fast_rotor import _JIT, _POINTS, _SECTIONS, N_SNAP, _deriv, _scratch
from .linear import state_steps

REFERENCE_SUBSTEPS = 1


def deviation_maps_of(rotor, trim) -> OrbitDeviationMaps:
    """The elastic rotor's deviation maps about its trim, with the flight kernel's derivative."""
    controls = trim.controls

    def evaluate(x, t, w):
        return fast_rotor.evaluate(rotor, x, t, np.broadcast_to(controls, (x.shape[0], 4)), w)
    return build_maps(rotor, trim, substeps=REFERENCE_SUBSTEPS, evaluate=evaluate,
                      x_step=state_steps(rotor))


def deviation_maps(ep, crack, n_modes: int, samples_per_rev: int, structural: str):
    """(rotor, trim, maps) of an elastic truth hypothesis, the maps cached as its trim is
    (<HUMS_CACHE_DIR>/elastic-deviation-<key>.npz; 8.8 MB at 16 modes and 128 samples/rev)."""
    rotor, trim = hypotheses.trimmed_rotor(ep, crack, n_modes, samples_per_rev, structural)
    key = hypotheses._key('elastic-deviation', ep.as_dict(), hypotheses._crack_key(crack),
                          int(n_modes), int(samples_per_rev), structural,
                          maps_source_hash(__file__))
    return rotor, trim, cached_maps('elastic-deviation', key,
                                    lambda: deviation_maps_of(rotor, trim))


@njit(**_JIT)
def _fly_chunk(lo, hi, x0, phase0, t_s, controls, lam_i, kx, ky, w, has_w, ops, x_orbit, f_orbit,
               step_t, keep, k_rec, snaps, accel, store_states, states, x_end):
    """Runs lo..hi-1 over len(t_s) samples, in lockstep; sample k is orbit phase
    (phase0 + k) mod N. Per sample and run: f(t_k, x_k, w_k) with the snapshot, then
    x_k+1 = x*_k+1 + step_k [d_k; f_k - f*_k; w_k] (orbit_deviation.py)."""
    n_x = x0.shape[1]
    n = n_x // 4
    n_t = t_s.shape[0]
    n_rec = n_t - k_rec
    n_ph = f_orbit.shape[0]
    n_w = 6
    points, sections = ops[_POINTS], ops[_SECTIONS]
    scratch = _scratch(n, points.shape[0], sections.shape[0])
    etadd = scratch[7]
    nr = hi - lo
    xc = np.empty((nr, n_x))
    v = np.empty((nr, 2 * n_x + n_w))     # [d_k; f_k - f*_k; w_k] per run
    fk = np.empty(n_x)
    wk = np.zeros(n_w)
    dummy = np.empty(N_SNAP)
    for a in range(nr):
        for j in range(n_x):
            xc[a, j] = x0[lo + a, j]
            if store_states:
                states[lo + a, 0, j] = xc[a, j]
    for k in range(n_t):
        ph = (phase0 + k) % n_ph
        record = keep and k >= k_rec
        for a in range(nr):
            r = lo + a
            if has_w:
                for j in range(n_w):
                    wk[j] = w[r, k, j]
            js = r * n_rec + (k - k_rec) if record else 0
            _deriv(xc[a], t_s[k], controls[r], lam_i[r], kx[r], ky[r], wk, has_w, ops, fk,
                   record, snaps[js] if record else dummy, scratch)
            if record:
                for j in range(etadd.shape[1]):
                    accel[js, 0, j] = etadd[0, j]
                    accel[js, 1, j] = etadd[1, j]
            for j in range(n_x):
                v[a, j] = xc[a, j] - x_orbit[ph, j]
                v[a, n_x + j] = fk[j] - f_orbit[ph, j]
            for j in range(n_w):
                v[a, 2 * n_x + j] = wk[j]
        for a in range(nr):
            for i in range(n_x):
                xc[a, i] = x_orbit[ph + 1, i]
            for j in range(v.shape[1]):     # column by column: i inner, vectorised
                vj = v[a, j]
                for i in range(n_x):
                    xc[a, i] += step_t[ph, j, i] * vj
            if store_states:
                for j in range(n_x):
                    states[lo + a, k + 1, j] = xc[a, j]
    for a in range(nr):
        for j in range(n_x):
            x_end[lo + a, j] = xc[a, j]


@njit(parallel=True, **_JIT)
def _fly_parallel(x0, phase0, t_s, controls, lam_i, kx, ky, w, has_w, ops, x_orbit, f_orbit,
                  step_t, keep, k_rec, snaps, accel, store_states, states, x_end, n_chunks):
    nb = x0.shape[0]
    for c in prange(n_chunks):
        _fly_chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x0, phase0, t_s, controls,
                   lam_i, kx, ky, w, has_w, ops, x_orbit, f_orbit, step_t, keep, k_rec, snaps,
                   accel, store_states, states, x_end)


def fly(rotor, maps: OrbitDeviationMaps, x0, n_samples: int, controls, *, first_phase=0,
        noise=None, keep_from=None, store_states=True, parallel=None):
    """Fly runs x0 (B, 4n) of `rotor` (the one `maps` was built for) over n_samples samples
    from orbit phase first_phase, in one kernel call; fast_rotor.fly's results (states, the
    snapshot dict or None)."""
    x0 = np.ascontiguousarray(x0, float)
    if x0.ndim != 2 or x0.shape[1] != rotor.n_x:
        raise ValueError(f'x0 must be (B, {rotor.n_x}), got {x0.shape}')
    nb, n_x = x0.shape
    n_t = int(n_samples)
    n_ph = maps.samples_per_rev
    first_phase = int(first_phase) % n_ph
    t_s = (first_phase + np.arange(n_t)) * maps.dt
    controls, lam_i, kx, ky = fast_rotor._runs(rotor, controls, nb)
    if not np.all(controls == controls[:1]):
        raise ValueError('the deviation flight needs the trim controls, the same for every run')
    f = fast_rotor.evaluate(rotor, maps.x_orbit[first_phase:first_phase + 1],
                            np.array([first_phase * maps.dt]), controls[:1])
    check_maps(maps, n_x, rotor.omega, (first_phase, f[0]))
    w, has_w, keep, k_rec, snaps, accel, states, x_end = fast_rotor.flight_arrays(
        rotor, nb, n_t, n_x, noise, keep_from, store_states)
    args = (x0, first_phase, t_s, controls, lam_i, kx, ky, w, has_w,
            rotor.kernel_operators().arrays(), maps.x_orbit, maps.f_orbit, maps.step_t, keep, k_rec,
            snaps, accel, bool(store_states), states, x_end)
    fly_over_runs(_fly_chunk, _fly_parallel, nb, args, parallel)
    if not np.all(np.isfinite(x_end)):
        raise FloatingPointError('elastic deviation flight: the state diverged (non-finite)')
    return ((states if store_states else x_end),
            (fast_rotor._snapshot_dict(snaps, accel) if keep else None))
