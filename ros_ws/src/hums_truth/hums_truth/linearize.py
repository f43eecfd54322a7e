"""Periodic linear models of one hypothesis about its own trimmed orbit (E1-E5, E14, E15).

With x the deviation from the hypothesis's own periodic orbit and w the held unmodelled loads,

    x'  = F(t) x + G(t) w                    (E1; the orbit carries the known forcing B u)
    y_k = y*_k + H_k x_k + D_k w_k           (the sensors' linearization, with feed-through)

F, G, H, D are central differences of the nonlinear truth (rigid/rotor.py, sensors) along the
orbit. F has the structure of E14, F = [[0, I], [-M^-1 K, -M^-1 C]]: `second_order` returns the
M, C, K that produce it. Discrete forms per sample (E3-E5):

    "zoh" (default)  Phi_k = exp(F dt) with F at the middle of the sample interval (E4, second
                     order in dt for the periodic coefficients); the held noise enters through
                     Gamma_k = int_0^dt exp(F s) ds G (exact zero-order hold, augmented-matrix
                     exponential, Van Loan 1978), so Q_d = Gamma Q_w Gamma^T is exact for it.
    "first_order"    the paper's E4/E5: Phi_k = exp(F_k dt), Gamma_k = G_k dt (F, G at t_k).
    "step_map"       the exact Jacobians of the truth integrator's one-sample map (reference;
                     used for the linearization-error check).

Known inputs (E16, `rotor_speed_inputs`): the rotor speed a tacho measures. With the samples
phase-locked to the tacho (sample k at azimuth 2 pi k / N), a rotor-speed deviation dOmega_k
held over sample k and the shaft's angular acceleration Omega'_k enter as

    x_{k+1} = Phi_k x_k + Gamma_k w_k + b_k [dOmega_k, Omega'_k]^T
    y_k     = y*_k + H_k x_k + D_k w_k + d_k [dOmega_k, Omega'_k]^T

b_k[:, 0], d_k[:, 0]: central differences, in Omega, of the integrator's one-sample map and of
the sensors along the orbit, with the sample interval 2 pi / (N Omega), the advance ratio
V / (Omega R) (airspeed held) and the induced velocity held (the inflow ratio ~ 1 / Omega) at
fixed controls: the governor's speed changes are faster than the pilot's retrim.
b_k[:, 1], d_k[:, 1]: the Euler moment Omega' (e S + I) of each blade on its lag hinge, a held
load like the unmodelled ones, so it enters through their Gamma and D columns.

Gust inputs (E17, `inflow_inputs`): a gust's inflow-ratio change lambda_0 + lambda_c r cos(psi)
held over sample k enters the same way, through b_k, d_k of central differences in lambda_0 and
lambda_c; the filters' gust shaping states drive them (hums_mmae core/gust.py).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from . import aero
from .integrate import default_substeps, held_noise_sigma, integrate, rk4_interval, sample_interval

DISCRETIZATIONS = ('zoh', 'first_order', 'step_map')


@dataclass(frozen=True)
class LinearRotorModel:
    """Discrete periodic model of one hypothesis for one sensor set, N phases."""

    name: str
    channels: tuple
    phi: np.ndarray        # (N, n, n)
    gamma: np.ndarray      # (N, n, p) held process-noise input
    h: np.ndarray          # (N, m, n)
    d: np.ndarray          # (N, m, p) process-noise feed-through into the sensors
    y_trim: np.ndarray     # (N, m) own trimmed output
    x_trim: np.ndarray     # (N + 1, n) own trimmed orbit
    noise_sigma: np.ndarray  # (p,) standard deviation of the held loads at this sampling
    sensor_sigma: np.ndarray  # (m,)
    f: np.ndarray          # (N, n, n) continuous F at the samples
    g: np.ndarray          # (N, n, p)
    dt: float
    discretization: str

    @property
    def samples_per_rev(self) -> int:
        return self.phi.shape[0]

    def monodromy(self) -> np.ndarray:
        out = np.eye(self.phi.shape[1])
        for phi in self.phi:
            out = phi @ out
        return out

    def floquet_multipliers(self) -> np.ndarray:
        return np.linalg.eigvals(self.monodromy())


def _steps(rotor):
    omega = rotor.params.rotor_speed
    n = rotor.n_free
    return np.concatenate([np.full(n, 1e-6), np.full(n, 1e-6 * omega)])


def _jacobians(fun, x, w, t, x_step, w_step):
    """Central differences of fun(x (B,nx), w (B,p), t (B,)) -> (B, k) about each phase."""
    n_ph, nx = x.shape
    p = w.shape[1]
    dx = np.eye(nx) * x_step
    dw = np.eye(p) * w_step
    xs = np.concatenate([x[:, None] + dx, x[:, None] - dx,
                         np.repeat(x[:, None], 2 * p, axis=1)], axis=1)
    ws = np.concatenate([np.repeat(w[:, None], 2 * nx, axis=1), w[:, None] + dw, w[:, None] - dw],
                        axis=1)
    cols = xs.shape[1]
    out = fun(xs.reshape(-1, nx), ws.reshape(-1, p), np.repeat(t, cols))
    out = out.reshape(n_ph, cols, -1)
    jx = (out[:, :nx] - out[:, nx:2 * nx]) / (2.0 * x_step[None, :, None])
    jw = (out[:, 2 * nx:2 * nx + p] - out[:, 2 * nx + p:]) / (2.0 * w_step[None, :, None])
    return np.swapaxes(jx, 1, 2), np.swapaxes(jw, 1, 2)


def linearize(rotor, trim, sensors, discretization: str = 'zoh', x_step=None) -> LinearRotorModel:
    """Linear periodic model of `rotor` (already trimmed: `trim`) for `sensors`.

    Any rotor with evaluate(x, t, controls, w, snapshot=...), noise_sigma, name and the rotor
    speed in params serves (the articulated rotor, the elastic rotor); x_step are its state's
    central-difference steps (default: the articulated rotor's)."""
    if discretization not in DISCRETIZATIONS:
        raise ValueError(f'discretization {discretization!r}: use one of {DISCRETIZATIONS}')
    n_ph = trim.samples_per_rev
    dt = sample_interval(rotor, n_ph)
    controls = trim.controls
    x_orbit = trim.orbit[:n_ph]
    t = np.arange(n_ph) * dt
    w0 = np.zeros((n_ph, len(rotor.noise_sigma)))
    x_step = _steps(rotor) if x_step is None else np.asarray(x_step, float)
    w_step = np.maximum(rotor.noise_sigma, 1.0)

    def deriv(x, w, tt):
        return rotor.evaluate(x, tt, controls, w)

    def output(x, w, tt):
        return sensors.measure(rotor.evaluate(x, tt, controls, w, snapshot=True)[1])

    f, g = _jacobians(deriv, x_orbit, w0, t, x_step, w_step)
    h, d = _jacobians(output, x_orbit, w0, t, x_step, w_step)
    y_trim = output(x_orbit, w0, t)
    substeps = default_substeps(n_ph)
    if discretization == 'step_map':
        def step(x, w, tt):
            return rk4_interval(rotor, x, tt, dt, controls, w, substeps=substeps)
        phi, gamma = _jacobians(step, x_orbit, w0, t, x_step, w_step)
    else:
        if discretization == 'zoh':
            x_mid = rk4_interval(rotor, x_orbit, t, 0.5 * dt, controls, substeps=substeps)
            f_d, g_d = _jacobians(deriv, x_mid, w0, t + 0.5 * dt, x_step, w_step)
        else:
            f_d, g_d = f, g
        nx, p = g_d.shape[1], g_d.shape[2]
        if discretization == 'zoh':
            aug = np.zeros((n_ph, nx + p, nx + p))
            aug[:, :nx, :nx] = f_d * dt
            aug[:, :nx, nx:] = g_d * dt
            e = expm(aug)
            phi, gamma = e[:, :nx, :nx], e[:, :nx, nx:]
        else:
            phi, gamma = expm(f_d * dt), g_d * dt
    return LinearRotorModel(rotor.name, sensors.channels, phi, gamma, h, d, y_trim, trim.orbit,
                            held_noise_sigma(rotor.noise_sigma, n_ph), sensors.sigma.copy(), f, g, dt,
                            discretization)


ROTOR_SPEED_INPUTS = ('rotor_speed_deviation', 'rotor_acceleration')   # [rad/s], [rad/s^2]
# central-difference step of the rotor speed, relative: 1e-4 Omega = 0.0034 rad/s, 2 % of the
# realistic governor oscillation (0.5 % of Omega), well inside its linear range
_SPEED_STEP = 1e-4


def rotor_speed_inputs(rotor, trim, sensors, lin: LinearRotorModel, euler_loads: np.ndarray):
    """(b (N, n, 2), d (N, m, 2)) of the rotor-speed inputs of E16 (module docstring).

    euler_loads (p,): the held loads per unit shaft angular acceleration [N m per rad/s^2]
    (the articulated rotor: e S + I of each blade on its lag-moment input, zero elsewhere)."""
    params = rotor.params
    n_ph = trim.samples_per_rev
    d_psi = 2.0 * np.pi / n_ph
    omega0, speed = params.rotor_speed, params.flight_speed
    x_orbit = trim.orbit[:n_ph]
    controls = np.repeat(trim.controls[None], n_ph, axis=0)
    alpha_s = controls[:, 3].copy()
    lam_i, kx, ky = (np.broadcast_to(v, (n_ph,)).astype(float)
                     for v in aero.momentum_inflow(params, rotor.thrust_coefficient, alpha_s))
    substeps = default_substeps(n_ph)
    step = _SPEED_STEP * omega0
    outputs = []
    for omega in (omega0 + step, omega0 - step):
        shifted = copy.copy(rotor)
        shifted.params = params.replace(rotor_speed=omega,
                                        advance_ratio=speed / (omega * params.radius))
        shifted._inflow_cache = (alpha_s, lam_i * (omega0 / omega), kx, ky)
        t = np.arange(n_ph) * d_psi / omega           # the same azimuths, at the new speed
        x_next = rk4_interval(shifted, x_orbit, t, d_psi / omega, controls, substeps=substeps)
        y = sensors.measure(shifted.evaluate(x_orbit, t, controls, snapshot=True)[1])
        outputs.append((x_next, y))
    (x_plus, y_plus), (x_minus, y_minus) = outputs
    euler = np.asarray(euler_loads, float)
    b = np.stack([(x_plus - x_minus) / (2.0 * step), lin.gamma @ euler], axis=-1)
    d = np.stack([(y_plus - y_minus) / (2.0 * step), lin.d @ euler], axis=-1)
    return b, d


# the inflow-ratio step of the gust inputs' central differences: the gusts' inflow ratios are
# ~3e-3 rms (light turbulence), the trim's 0.02-0.05
_INFLOW_STEP = 1e-4
GUST_INPUT_NAMES = ('inflow_mean', 'inflow_fore_aft')


def inflow_inputs(rotor, trim, sensors):
    """(b (N, n, 2), d (N, m, 2)) of a gust's inflow inputs (E17) along the orbit.

    A gust changes the disk's inflow ratio by lambda_0 + lambda_c r cos(psi) (the disk's linear fit
    of the field, fidelity.disk_inflow_weights) on top of the trim's Drees inflow, held over each
    sample like the truth's (rigid/realistic.py). Column 0 is the one-sample map's and the
    sensors' central difference in lambda_0 (the trim's fore-aft and lateral inflow ratios held
    in absolute terms), column 1 in lambda_c; the design rotor speed, controls fixed."""
    params = rotor.params
    n_ph = trim.samples_per_rev
    d_psi = 2.0 * np.pi / n_ph
    dt = d_psi / params.rotor_speed
    x_orbit = trim.orbit[:n_ph]
    controls = np.repeat(trim.controls[None], n_ph, axis=0)
    alpha_s = controls[:, 3].copy()
    lam_i, kx, ky = (np.broadcast_to(v, (n_ph,)).astype(float)
                     for v in aero.momentum_inflow(params, rotor.thrust_coefficient, alpha_s))
    lam_c, lam_s = kx * lam_i, ky * lam_i
    substeps = default_substeps(n_ph)
    t = np.arange(n_ph) * dt

    def response(lam_0, lam_fore_aft):
        shifted = copy.copy(rotor)
        # the rotor's inflow is lam_0 (1 + kx r cos psi + ky r sin psi): the ratios of the
        # absolute fore-aft and lateral terms to the mean
        shifted._inflow_cache = (alpha_s, lam_0, lam_fore_aft / lam_0, lam_s / lam_0)
        x_next = rk4_interval(shifted, x_orbit, t, dt, controls, substeps=substeps)
        y = sensors.measure(shifted.evaluate(x_orbit, t, controls, snapshot=True)[1])
        return x_next, y

    columns = []
    for d_mean, d_fore_aft in ((_INFLOW_STEP, 0.0), (0.0, _INFLOW_STEP)):
        x_plus, y_plus = response(lam_i + d_mean, lam_c + d_fore_aft)
        x_minus, y_minus = response(lam_i - d_mean, lam_c - d_fore_aft)
        columns.append(((x_plus - x_minus) / (2.0 * _INFLOW_STEP),
                        (y_plus - y_minus) / (2.0 * _INFLOW_STEP)))
    return (np.stack([c[0] for c in columns], axis=-1), np.stack([c[1] for c in columns], axis=-1))


def second_order(rotor, trim, lin: LinearRotorModel, phase: int):
    """M, C, K (E14) at one phase: K = -M A_q, C = -M A_qd from F = [[0, I], [A_q, A_qd]]."""
    dt = lin.dt
    _, snap = rotor.evaluate(trim.orbit[phase:phase + 1], np.array([phase * dt]), trim.controls,
                             snapshot=True)
    mass = snap['mass_matrix'][0]
    n = rotor.n_free
    f = lin.f[phase]
    return mass, -mass @ f[n:, n:], -mass @ f[n:, :n]


def linearization_error(rotor, trim, phi, delta0, scale) -> float:
    """How far the periodic linear model (E3) is from the nonlinear truth over one revolution:
    max_k |x_nl,k - x*_k - x_lin,k| / max_k |x_nl,k - x*_k| for the initial deviation
    ``delta0``, with x_lin,k+1 = Phi_k x_lin,k and the state weighted by ``scale`` (displacement,
    rate / Omega). The rigid and elastic checks differ only in the perturbation and scale."""
    n_ph = trim.samples_per_rev
    states, _ = integrate(rotor, trim.orbit[:1] + delta0, trim.controls, n_ph, n_ph)
    nonlinear = states[0] - trim.orbit
    linear = np.empty_like(nonlinear)
    linear[0] = delta0
    for k in range(n_ph):
        linear[k + 1] = phi[k] @ linear[k]
    return float(np.max(np.abs((nonlinear - linear) * scale)) / np.max(np.abs(nonlinear * scale)))
