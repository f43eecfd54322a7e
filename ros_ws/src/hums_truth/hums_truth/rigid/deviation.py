"""The ideal truth flown as its deviation from the trimmed orbit: one evaluation per sample.

The truth of the ideal runs is a rotor flown from its own trimmed periodic orbit x*(t) (the
hypothesis's trim), perturbed by the held process-noise loads w_k. Written for the deviation
d = x - x* with the nonlinear terms kept (the E1 split of docs/method.md, without dropping
anything):

    d' = F(t) d + G(t) w + n(t, d, w),   n = f(t, x* + d, w) - f(t, x*, 0) - F d - G w

F, G: the Jacobians of the nonlinear equations of motion f on the orbit (linearize.py's central
differences). Over a sample interval, with w held, variation of constants gives exactly

    d_k+1 = Phi_k d_k + Gamma_k w_k + int_0^dt Phi(t_k+1, t_k + s) n(t_k + s) ds

and this module holds n at its value at the sample's start (exponential Euler, Hochbruck &
Ostermann 2010):

    d_k+1 = Phi_k d_k + Gamma_k w_k + Psi_k n_k
          = (Phi_k - Psi_k F_k) d_k + (Gamma_k - Psi_k G_k) w_k + Psi_k (f(t_k, x_k, w_k) - f*_k)

Phi_k, Gamma_k: the Jacobians of the one-sample map on the orbit, from the RK4 step at
REFERENCE_SUBSTEPS steps per sample (the reference integration's); Psi_k = int_0^dt exp(F s) ds
with F at the middle of the interval (the zero-order hold of linearize.py's 'zoh', for the
identity input). The linear part is then the reference's, and the only approximation is n held
over the sample: n is second order in (d, w), so its error is small twice over. The one
evaluation of f per sample is the one the sensors need at t_k anyway (the snapshot), so a flight
costs one evaluation of the full nonlinear model and one (24 x 60) matrix-vector product per
sample, against RK4's four evaluations.

Measured against RK4 at 4 steps per sample (tests/truth/test_deviation_truth.py; `hums bench
--truth` reports it): 5.3e-5 sensor sigma at most over 20 noisy runs of every sensor, where
RK4 at one step per sample (the integrator the truth had before) is 7.4e-5 sigma off.

It applies where the reference orbit is the run's own: the ideal truth without blade scatter,
from phase-aligned sample times. Everything else (scatter, the realistic aircraft with its
inflow, rotor-speed and tolerance effects, the settling flights) keeps fast_eom.fly's RK4, where
the deviation would not be small.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy.linalg import expm

from ..integrate import fly_over_runs, rk4_interval, sample_interval
from ..linearize import _jacobians, _steps
from . import fast_eom
from .fast_eom import _JIT, _eval_run, _f64, _scratch

# RK4 steps per sample of the reference one-sample map whose Jacobians give Phi and Gamma.
REFERENCE_SUBSTEPS = 4


@dataclass(frozen=True)
class OrbitDeviationMaps:
    """The per-phase maps of the deviation step, for one trimmed rotor at N samples/rev."""

    x_orbit: np.ndarray     # (N + 1, n_x) the trimmed orbit at the samples
    f_orbit: np.ndarray     # (N, n_x) the state derivative on it (no noise)
    step: np.ndarray        # (N, n_x, 2 n_x + p): [Phi - Psi F | Psi | Gamma - Psi G]
    dt: float

    @property
    def samples_per_rev(self) -> int:
        return self.f_orbit.shape[0]


def build_maps(rotor, trim) -> OrbitDeviationMaps:
    """The deviation maps of `rotor` about its trim (central differences of the nonlinear model
    on the orbit; about 1 s for the articulated rotor at 128 samples/rev)."""
    n_ph = trim.samples_per_rev
    dt = sample_interval(rotor, n_ph)
    controls = trim.controls
    x_orbit = np.ascontiguousarray(trim.orbit, float)
    x_ph = x_orbit[:n_ph]
    t = np.arange(n_ph) * dt
    p = len(rotor.noise_sigma)
    w0 = np.zeros((n_ph, p))
    x_step, w_step = _steps(rotor), np.maximum(rotor.noise_sigma, 1.0)

    def deriv(x, w, tt):
        return rotor.evaluate(x, tt, controls, w)

    def one_sample(x, w, tt):
        return rk4_interval(rotor, x, tt, dt, controls, w, substeps=REFERENCE_SUBSTEPS)

    f_jac, g_jac = _jacobians(deriv, x_ph, w0, t, x_step, w_step)          # F_k, G_k at t_k
    phi, gamma = _jacobians(one_sample, x_ph, w0, t, x_step, w_step)       # the reference map
    x_mid = rk4_interval(rotor, x_ph, t, 0.5 * dt, controls, substeps=REFERENCE_SUBSTEPS)
    f_mid, _ = _jacobians(deriv, x_mid, w0, t + 0.5 * dt, x_step, w_step)
    n_x = x_ph.shape[1]
    aug = np.zeros((n_ph, 2 * n_x, 2 * n_x))      # Van Loan: expm([[F, I], [0, 0]] dt) -> Psi
    aug[:, :n_x, :n_x] = f_mid * dt
    aug[:, :n_x, n_x:] = np.eye(n_x) * dt
    psi = expm(aug)[:, :n_x, n_x:]
    step = np.concatenate([phi - psi @ f_jac, psi, gamma - psi @ g_jac], axis=2)
    f_orbit = deriv(x_ph, w0, t)
    return OrbitDeviationMaps(x_orbit, np.ascontiguousarray(f_orbit), np.ascontiguousarray(step),
                              float(dt))


# --- the flight kernel ---------------------------------------------------------------------------
@njit(**_JIT)
def _fly_chunk(lo, hi, x0, phase0, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
               trim_load, lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, x_orbit,
               f_orbit, step, keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag,
               s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end,
               singular):
    """Fly runs lo..hi-1 over len(t_s) samples; sample k is phase (phase0 + k) mod N of the
    orbit. Per sample: f(t_k, x_k, w_k) with the snapshot (fast_eom._eval_run), then
    x_k+1 = x*_k+1 + step_k [d_k; f_k - f*_k; w_k] (the module docstring's exponential Euler)."""
    n_x = x0.shape[1]
    n_t = t_s.shape[0]
    n_ph = f_orbit.shape[0]
    n_w = w.shape[1]
    n_rec = n_t - k_rec
    scratch = _scratch(free.shape[0])
    xst = np.empty((1, n_x))
    fk = np.empty((1, n_x))
    v = np.empty(2 * n_x + n_w)      # [d_k; f_k - f*_k; w_k]
    t_flap, t_lag, t_pitch = np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2))
    t_tip_flap, t_tip_lag, t_tip_pitch = np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2))
    t_hub, t_rot, t_acc = np.empty((1, 6)), np.empty((1, 3, 3)), np.empty((1, 3))
    t_omega, t_alpha, t_mass = np.empty((1, 3)), np.empty((1, 3)), np.empty((1, 1, 1))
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
                acc = 0.0
                for j in range(v.shape[0]):
                    acc += step[ph, i, j] * v[j]
                xst[0, i] = x_orbit[ph + 1, i] + acc
            if store_states:
                for j in range(n_x):
                    states[r, k + 1, j] = xst[0, j]
        singular[r] = not ok
        for j in range(n_x):
            x_end[r, j] = xst[0, j]


@njit(parallel=True, **_JIT)
def _fly_parallel(x0, phase0, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
                  trim_load, lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, x_orbit,
                  f_orbit, step, keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag,
                  s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end,
                  singular, n_chunks):
    nb = x0.shape[0]
    for c in prange(n_chunks):
        _fly_chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x0, phase0, t_s, controls, w,
                   has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par,
                   fus_j, r_hinge, weights, sec_twist, free, x_orbit, f_orbit, step, keep, k_rec,
                   s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot,
                   s_acc, s_omega, s_alpha, store_states, states, x_end, singular)


def _check_maps(rotor, maps, controls, phase):
    """The maps must be this rotor's, trimmed with these controls (the same for every run):
    the derivative on the orbit at `phase` is recomputed (one evaluation) and compared."""
    if maps.step.shape[1] != rotor.n_x or not np.isclose(
            maps.dt * maps.samples_per_rev * rotor.params.rotor_speed, 2.0 * np.pi, rtol=1e-12):
        raise ValueError('the deviation maps were built for another rotor')
    if not np.all(controls == controls[:1]):
        raise ValueError('the deviation flight needs the trim controls, the same for every run')
    f = rotor.evaluate(maps.x_orbit[phase:phase + 1], np.array([phase * maps.dt]), controls[:1])
    if not np.allclose(f[0], maps.f_orbit[phase], rtol=0.0,
                       atol=1e-9 * np.abs(maps.f_orbit).max()):
        raise ValueError('the deviation maps are not of this rotor and controls (another fault, '
                         'parameters or trim)')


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
    _check_maps(rotor, maps, controls, first_phase)
    mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load = fast_eom._blade_arrays(rotor, None, nb)
    lam_i, kx, ky = (_f64(v, (nb,)).copy() for v in fast_eom.inflow(rotor, controls[:, 3]))
    has_w = noise is not None
    w = (_f64(noise, (nb, n_t, 12)).reshape(nb * n_t, 12) if has_w else np.zeros((1, 12)))
    keep = keep_from is not None
    k_rec = int(keep_from) if keep else 0
    ns = nb * (n_t - k_rec) if keep else 1
    snap = (np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)),
            np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 6)), np.empty((ns, 3, 3)),
            np.empty((ns, 3)), np.empty((ns, 3)), np.empty((ns, 3)))
    states = np.empty((nb, n_t + 1, n_x) if store_states else (1, 1, n_x))
    x_end = np.empty((nb, n_x))
    singular = np.zeros(nb, np.bool_)
    args = (x0, first_phase, t_s, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
            trim_load, lam_i, kx, ky, fast_eom.pack_parameters(rotor),
            _f64(rotor.fus_inertia, (3, 3)), _f64(rotor.r_hinge, rotor.r_hinge.shape),
            _f64(rotor.weights, rotor.weights.shape), fast_eom.section_twist(rotor),
            np.ascontiguousarray(rotor.free, np.int64), maps.x_orbit, maps.f_orbit, maps.step,
            keep, k_rec, *snap, bool(store_states), states, x_end, singular)
    fly_over_runs(_fly_chunk, _fly_parallel, nb, args, parallel)
    if singular.any():
        raise np.linalg.LinAlgError('Singular matrix')
    return (states if store_states else x_end), (dict(zip(fast_eom.SNAPSHOT_NAMES, snap))
                                                 if keep else None)
