"""The ideal articulated-rotor truth flown as its deviation from the trimmed orbit.

hums_truth/orbit_deviation.py has the method: one evaluation of the nonlinear model per sample
(the snapshot the sensors read) and the exponential-Euler step of the deviation with the
nonlinear terms kept, against RK4's four evaluations. This module is its flight kernel for the
articulated rotor (fast_eom._eval_run, the RK4 kernel's derivative) and the maps' settings:
Phi and Gamma from RK4 at REFERENCE_SUBSTEPS steps per sample (the reference integration's).

Measured against RK4 at 4 steps per sample (tests/truth/test_deviation_truth.py; `hums bench
--truth` reports it): 5.3-6.1e-5 sensor sigma at most over 6-20 noisy runs of every sensor,
where RK4 at one step per sample (the integrator this truth had before) is 7.4-7.5e-5 sigma off.

It applies where the reference orbit is the run's own: the ideal truth without blade scatter.
Scatter, the realistic aircraft and the settling flights keep fast_eom.fly's RK4.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..integrate import fly_over_runs
from ..orbit_deviation import OrbitDeviationMaps, build_maps, check_maps
from . import fast_eom
from .fast_eom import _JIT, _eval_run, _f64, _scratch, _unkept_snapshot

# RK4 steps per sample of the one-sample map whose Jacobians give Phi and Gamma.
REFERENCE_SUBSTEPS = 4


def deviation_maps_of(rotor, trim) -> OrbitDeviationMaps:
    """The articulated rotor's deviation maps about its trim (~1 s at 128 samples/rev)."""
    return build_maps(rotor, trim, substeps=REFERENCE_SUBSTEPS)


# --- the flight kernel ---------------------------------------------------------------------------
@njit(**_JIT)
def _fly_chunk(lo, hi, x0, phase0, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
               trim_load, lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, x_orbit,
               f_orbit, step_t, keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag,
               s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end,
               singular):
    """Fly runs lo..hi-1 over len(t_s) samples; sample k is phase (phase0 + k) mod N of the
    orbit. Per sample: f(t_k, x_k, w_k) with the snapshot (fast_eom._eval_run), then
    x_k+1 = x*_k+1 + step_k [d_k; f_k - f*_k; w_k] (orbit_deviation.py; step_t: its transpose)."""
    n_x = x0.shape[1]
    n_t = t_s.shape[0]
    n_ph = f_orbit.shape[0]
    n_w = w.shape[1]
    n_rec = n_t - k_rec
    scratch = _scratch(free.shape[0])
    xst = np.empty((1, n_x))
    fk = np.empty((1, n_x))
    v = np.empty(2 * n_x + n_w)      # [d_k; f_k - f*_k; w_k]
    (t_flap, t_lag, t_pitch, t_tip_flap, t_tip_lag, t_tip_pitch, t_hub, t_rot, t_acc, t_omega,
     t_alpha, t_mass) = _unkept_snapshot()
    for r in range(lo, hi):
        for j in range(n_x):
            xst[0, j] = x0[r, j]
            if store_states:
                states[r, 0, j] = x0[r, j]
        ok = True
        for k in range(n_t):
            ph = (phase0 + k) % n_ph
            wi = r * n_t + k if has_w else 0
            record = keep and k >= k_rec
            if record:
                js = r * n_rec + (k - k_rec)
                ok = _eval_run(r, xst, 0, t_s[k], controls, w, wi, has_w, mpl_b, lag_c_b,
                               k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j, r_hinge,
                               weights, sec_twist, free, True, False, fk, js, s_flap, s_lag,
                               s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot, s_acc,
                               s_omega, s_alpha, t_mass, scratch)
            else:
                ok = _eval_run(r, xst, 0, t_s[k], controls, w, wi, has_w, mpl_b, lag_c_b,
                               k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j, r_hinge,
                               weights, sec_twist, free, False, False, fk, 0, t_flap, t_lag,
                               t_pitch, t_tip_flap, t_tip_lag, t_tip_pitch, t_hub, t_rot, t_acc,
                               t_omega, t_alpha, t_mass, scratch)
            if not ok:
                break
            for j in range(n_x):
                v[j] = xst[0, j] - x_orbit[ph, j]
                v[n_x + j] = fk[0, j] - f_orbit[ph, j]
            for j in range(n_w):
                v[2 * n_x + j] = w[wi, j] if has_w else 0.0
            for i in range(n_x):
                xst[0, i] = x_orbit[ph + 1, i]
            for j in range(v.shape[0]):      # column by column: i inner, vectorised
                vj = v[j]
                for i in range(n_x):
                    xst[0, i] += step_t[ph, j, i] * vj
            if store_states:
                for j in range(n_x):
                    states[r, k + 1, j] = xst[0, j]
        singular[r] = not ok
        for j in range(n_x):
            x_end[r, j] = xst[0, j]


@njit(parallel=True, **_JIT)
def _fly_parallel(x0, phase0, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
                  trim_load, lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, x_orbit,
                  f_orbit, step_t, keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag,
                  s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end,
                  singular, n_chunks):
    nb = x0.shape[0]
    for c in prange(n_chunks):
        _fly_chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x0, phase0, t_s, controls, w,
                   has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par,
                   fus_j, r_hinge, weights, sec_twist, free, x_orbit, f_orbit, step_t, keep, k_rec,
                   s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot,
                   s_acc, s_omega, s_alpha, store_states, states, x_end, singular)


def fly(rotor, maps: OrbitDeviationMaps, x0, n_samples: int, controls, *, first_phase=0,
        noise=None, keep_from=None, store_states=True, parallel=None):
    """Fly runs x0 (B, n_x) of `rotor` (the one `maps` was built for, its own blades) over
    n_samples samples from orbit phase first_phase, in one kernel call.

    controls (B, 4); noise (B, n_samples, 12) held loads or None; keep_from: None (no
    snapshots) or the first sample whose snapshot is kept. Returns what fast_eom.fly returns.
    """
    x0 = np.asarray(x0, float)
    if x0.ndim != 2 or x0.shape[1] != rotor.n_x:
        raise ValueError(f'x0 must be (B, {rotor.n_x}), got {x0.shape}')
    n_ph = maps.samples_per_rev
    nb, n_x = x0.shape
    n_t = int(n_samples)
    x0 = _f64(x0, x0.shape)
    first_phase = int(first_phase) % n_ph
    t_s = (first_phase + np.arange(n_t)) * maps.dt
    controls = _f64(controls, (nb, 4))
    if not np.all(controls == controls[:1]):
        raise ValueError('the deviation flight needs the trim controls, the same for every run')
    f = rotor.evaluate(maps.x_orbit[first_phase:first_phase + 1],
                       np.array([first_phase * maps.dt]), controls[:1])
    check_maps(maps, rotor.n_x, rotor.params.rotor_speed, (first_phase, f[0]))
    mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load = fast_eom._blade_arrays(rotor, None, nb)
    lam_i, kx, ky = (_f64(v, (nb,)).copy() for v in fast_eom.inflow(rotor, controls[:, 3]))
    has_w = noise is not None
    w = (_f64(noise, (nb, n_t, 12)).reshape(nb * n_t, 12) if has_w else np.zeros((1, 12)))
    keep, k_rec, snap, states, x_end, singular = fast_eom.flight_outputs(nb, n_t, n_x, keep_from,
                                                                         store_states)
    args = (x0, first_phase, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
            trim_load, lam_i, kx, ky, fast_eom.pack_parameters(rotor),
            _f64(rotor.fus_inertia, (3, 3)), _f64(rotor.r_hinge, rotor.r_hinge.shape),
            _f64(rotor.weights, rotor.weights.shape), fast_eom.section_twist(rotor),
            np.ascontiguousarray(rotor.free, np.int64), maps.x_orbit, maps.f_orbit, maps.step_t,
            keep, k_rec, *snap, bool(store_states), states, x_end, singular)
    fly_over_runs(_fly_chunk, _fly_parallel, nb, args, parallel)
    if singular.any():
        raise np.linalg.LinAlgError('Singular matrix')
    return (states if store_states else x_end), (dict(zip(fast_eom.SNAPSHOT_NAMES, snap))
                                                 if keep else None)
