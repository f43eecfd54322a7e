"""Periodic linear (filter) model of one elastic-rotor hypothesis about its own trim (E1-E5).

x = deviation of the modal state from the hypothesis's own trimmed orbit, w = the held
distributed loads (6), y = the sensors (hub loads):

    x' = F(t) x + G(t) w,      y_k = y*_k + H_k x_k + D_k w_k

F, G, H, D are central differences of the nonlinear rotor (rotor.py) and the sensor snapshot
along the orbit (hums_truth.linearize._jacobians, the rigid rotor's routine). The discrete forms
are the rigid rotor's (linearize.py): "zoh" (default; Phi = exp(F dt) with F at the middle of the
sample interval, Gamma = int exp(F s) ds G exactly by Van Loan's augmented exponential),
"first_order" (the paper's E4/E5) and "step_map" (Jacobians of the truth integrator's one-sample
map). The result is a hums_truth.linearize.LinearRotorModel, so hums_mmae.system.discrete_model
turns it into the bank's DiscreteModel unchanged.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..integrate import default_substeps, rk4_interval, sample_interval
from ..linearize import DISCRETIZATIONS, LinearRotorModel, _jacobians
from .rotor import N_W


def state_steps(rotor) -> np.ndarray:
    """Central-difference steps: modal displacements and rates (x Omega)."""
    return np.concatenate([np.full(2 * rotor.n, 1e-6), np.full(2 * rotor.n, 1e-6 * rotor.omega)])


def linearize(rotor, trim, sensors, discretization: str = 'zoh') -> LinearRotorModel:
    """Linear periodic model of `rotor` (ElasticRotor) about `trim` (ElasticTrim) for `sensors`."""
    if discretization not in DISCRETIZATIONS:
        raise ValueError(f'discretization {discretization!r}: use one of {DISCRETIZATIONS}')
    n_ph = trim.samples_per_rev
    dt = sample_interval(rotor, n_ph)
    controls = trim.controls
    x_orbit = trim.orbit[:n_ph]
    t = np.arange(n_ph) * dt
    w0 = np.zeros((n_ph, N_W))
    x_step = state_steps(rotor)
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
            nx, p = g_d.shape[1], g_d.shape[2]
            aug = np.zeros((n_ph, nx + p, nx + p))
            aug[:, :nx, :nx] = f_d * dt
            aug[:, :nx, nx:] = g_d * dt
            e = expm(aug)
            phi, gamma = e[:, :nx, :nx], e[:, :nx, nx:]
        else:
            phi, gamma = expm(f * dt), g * dt
    return LinearRotorModel(rotor.name, sensors.channels, phi, gamma, h, d, y_trim, trim.orbit,
                            rotor.noise_sigma.copy(), sensors.sigma.copy(), f, g, dt, discretization)
