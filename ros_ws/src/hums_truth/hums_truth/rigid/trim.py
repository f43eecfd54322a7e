"""Propulsive trim and the periodic orbit, by Newton shooting over one revolution.

Unknowns: collective theta_0.75, cyclic theta_1c, theta_1s, shaft (fuselage) forward tilt alpha_s,
and the state at azimuth 0. Conditions: the state returns to itself after one revolution (a
periodic orbit of the coupled rotor-fuselage system) and the mean hub loads on the airframe meet
the targets (Johnson, Helicopter Theory 6.3, propulsive trim):
    mean force along the flight path   = fuselage drag  0.5 rho V^2 f
    mean force normal to the path (up) = fuselage weight (the blades' weight is in the hub loads)
    mean hub roll and pitch moments    = 0
The side force and the shaft torque are balanced by the airframe (tail rotor, bank angle): the
steady airframe loads ("trim_load") are unknowns too, fixed by a zero mean offset of the fuselage
against its hold springs.
The Jacobian is by central differences, all columns integrated as one batch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controls import CONTROL_NAMES, TrimError
from ..integrate import check_samples_per_rev, integrate


@dataclass(frozen=True)
class Trim:
    controls: np.ndarray        # (4,) theta_0.75, theta_1c, theta_1s, alpha_s [rad]
    orbit: np.ndarray           # (N + 1, n_x) periodic state at the samples (orbit[N] ~ orbit[0])
    mean_wrench: np.ndarray     # (6,) mean hub loads on the airframe, body axes [N, N m]
    residual: float             # largest normalised trim condition residual
    periodicity: float          # |x(T) - x(0)| max norm
    samples_per_rev: int
    trim_load: np.ndarray       # (6,) steady airframe generalized loads

    @property
    def thrust(self) -> float:
        """Mean rotor force normal to the flight path on the airframe [N]."""
        fx, fz, a = self.mean_wrench[0], self.mean_wrench[2], self.controls[3]
        return float(-fx * np.sin(a) + fz * np.cos(a))

    def as_dict(self) -> dict:
        return {**{k: float(v) for k, v in zip(CONTROL_NAMES, self.controls)},
                'thrust_N': self.thrust, 'residual': self.residual,
                'periodicity': self.periodicity}


def _hub(snap):
    return snap['hub_wrench']


def _conditions(rotor, x0, controls, trim_load, samples_per_rev):
    """Trim conditions for a batch of candidate (x0, controls, trim_load) columns."""
    saved = rotor.trim_load
    rotor.trim_load = trim_load            # (B, 6): one candidate per column
    try:
        states, wrench = integrate(rotor, x0, controls, samples_per_rev, samples_per_rev, keep=_hub)
    finally:
        rotor.trim_load = saved
    mean = wrench.mean(axis=1)
    a = controls[:, 3]
    along = mean[:, 0] * np.cos(a) + mean[:, 2] * np.sin(a)
    normal = -mean[:, 0] * np.sin(a) + mean[:, 2] * np.cos(a)
    load_scale = rotor.target_lift
    moment_scale = load_scale * rotor.params.blade_length * 0.05
    loads = np.stack([(along - rotor.target_propulsive) / load_scale,
                      (normal - rotor.target_lift) / load_scale,
                      mean[:, 3] / moment_scale, mean[:, 4] / moment_scale], axis=1)
    omega = rotor.params.rotor_speed
    scale = np.concatenate([np.ones(rotor.n_free), np.full(rotor.n_free, 1.0 / omega)])
    periodic = (states[:, -1] - states[:, 0]) * scale
    # the airframe holds its trimmed position: zero mean offset of the free fuselage coordinates
    fus = [j for j, idx in enumerate(rotor.free) if idx < 6]
    offset = states[:, :-1, fus].mean(axis=1)
    return np.concatenate([periodic, loads, offset], axis=1), states, mean


def solve_trim(rotor, samples_per_rev=128, *, guess=None, tol=1e-10, max_iter=25) -> Trim:
    """Trim `rotor` (its trim_load is set in place) and return the periodic orbit."""
    n = check_samples_per_rev(samples_per_rev)
    nx = rotor.n_x
    n_fus = sum(1 for idx in rotor.free if idx < 6)
    force = -np.array([rotor.target_propulsive, 0.0, rotor.target_lift])
    trim_load = np.concatenate([force, np.cross(rotor.hub, force)])
    trim_load[5] = 0.6 * rotor.target_lift * rotor.params.radius * 0.1   # shaft torque estimate
    if guess is None:
        controls = np.array([0.15, 0.0, -0.06, 0.05])
        x0 = np.zeros(nx)
        for j, idx in enumerate(rotor.free):
            if idx in (6, 9):
                x0[j] = 0.04                                   # coning
        rotor.trim_load = trim_load
        states, _ = integrate(rotor, x0[None], controls[None], 4 * n, n)  # settle transients
        x0 = states[0, -1]
    else:
        controls, x0 = np.array(guess.controls, float), guess.orbit[0].copy()
        trim_load = guess.trim_load.copy()
    # unknowns: controls (4), x0 (nx), the airframe loads on its free coordinates
    fus_cols = [idx for idx in rotor.free if idx < 6]
    unknown = np.concatenate([controls, x0, trim_load[fus_cols]])
    step = np.concatenate([np.full(4, 1e-6), np.full(rotor.n_free, 1e-7),
                           np.full(rotor.n_free, 1e-5), np.full(n_fus, 1e-2)])

    def split(cols):
        loads = np.tile(trim_load, (cols.shape[0], 1))
        loads[:, fus_cols] = cols[:, 4 + nx:]
        return cols[:, 4:4 + nx], cols[:, :4], loads

    residual_norm = np.inf
    for _ in range(max_iter):
        cols = np.concatenate([unknown[None], unknown + np.diag(step), unknown - np.diag(step)])
        g, states, mean = _conditions(rotor, *split(cols), n)
        residual = g[0]
        residual_norm = np.max(np.abs(residual))
        if residual_norm < tol:
            break
        m = len(unknown)
        jac = (g[1:m + 1] - g[m + 1:]).T / (2.0 * step)
        delta = np.linalg.lstsq(jac, -residual, rcond=None)[0]
        if not np.all(np.isfinite(delta)):
            raise TrimError(f'{rotor.name}: trim Newton step is not finite')
        unknown = unknown + delta
    x0, controls, loads = split(unknown[None])
    rotor.trim_load = loads[0]
    g, states, mean = _conditions(rotor, x0, controls, loads, n)
    residual_norm = float(np.max(np.abs(g[0, nx:])))
    periodicity = float(np.max(np.abs(states[0, -1] - states[0, 0])))
    if not (residual_norm < 1e-6 and periodicity < 1e-6):
        raise TrimError(f'{rotor.name}: trim did not converge (load residual {residual_norm:.2e}, '
                        f'periodicity {periodicity:.2e})')
    return Trim(controls[0].copy(), states[0], mean[0], residual_norm, periodicity, n,
                rotor.trim_load.copy())
