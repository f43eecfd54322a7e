"""Trim of the hingeless rotor on its fixed shaft, by Newton shooting over one revolution.

Unknowns: collective theta_0.75, cyclic theta_1c, theta_1s, shaft forward tilt alpha_s and the
modal state at azimuth 0. Conditions (the rigid rotor's propulsive trim, rigid/trim.py, without the
airframe): the state returns to itself after one revolution (periodic orbit), and the mean hub
loads on the shaft give
    force along the flight path   = fuselage drag 0.5 rho V^2 f
    force normal to the path (up) = fuselage weight (the blades' weight is in the hub loads)
    hub roll and pitch moments    = 0   (moment trim: the hingeless hub carries moments)
The Jacobian is by central differences, all columns integrated as one batch; the Newton step
is halved while it does not reduce the residual.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controls import CONTROL_NAMES, TrimError
from ..integrate import check_samples_per_rev, integrate


@dataclass(frozen=True)
class ElasticTrim:
    controls: np.ndarray        # (4,) theta_0.75, theta_1c, theta_1s, alpha_s [rad]
    orbit: np.ndarray           # (N + 1, n_x) periodic state at the samples
    mean_wrench: np.ndarray     # (6,) mean hub loads on the shaft, F0 axes
    residual: float             # largest normalised load-condition residual
    periodicity: float          # max |x(T) - x(0)| (scaled state)
    samples_per_rev: int
    iterations: int = 0

    @property
    def thrust(self) -> float:
        fx, fz, a = self.mean_wrench[0], self.mean_wrench[2], self.controls[3]
        return float(-fx * np.sin(a) + fz * np.cos(a))

    def as_dict(self) -> dict:
        return {**{k: float(v) for k, v in zip(CONTROL_NAMES, self.controls)},
                'thrust_N': self.thrust, 'propulsive_N': float(self.mean_wrench[0] * np.cos(self.controls[3])
                                                               + self.mean_wrench[2] * np.sin(self.controls[3])),
                'mean_hub_mx_Nm': float(self.mean_wrench[3]), 'mean_hub_my_Nm': float(self.mean_wrench[4]),
                'residual': self.residual, 'periodicity': self.periodicity,
                'iterations': self.iterations}


def _hub_blades(snap):
    return snap['hub_wrench_blades']


def _scale(rotor):
    return np.concatenate([np.ones(2 * rotor.n), np.full(2 * rotor.n, 1.0 / rotor.omega)])


def blade_index(rotor) -> np.ndarray:
    """(2, 2n) state indices of each blade's [eta, etadot] in the rotor state vector."""
    n = rotor.n
    j = np.arange(n)
    return np.stack([np.concatenate([b * n + j, 2 * n + b * n + j]) for b in (0, 1)])


def _load_conditions(rotor, mean, controls):
    """The four load conditions (B, 4) from the mean hub wrench (B, 6) (linear in it)."""
    a = controls[:, 3]
    along = mean[:, 0] * np.cos(a) + mean[:, 2] * np.sin(a)
    normal = -mean[:, 0] * np.sin(a) + mean[:, 2] * np.cos(a)
    scale = rotor.target_lift
    moment_scale = scale * rotor.ep.radius * 0.05
    return np.stack([(along - rotor.target_propulsive) / scale, (normal - rotor.target_lift) / scale,
                     mean[:, 3] / moment_scale, mean[:, 4] / moment_scale], axis=1)


def _fly(rotor, x0, controls, samples_per_rev, substeps):
    """One revolution of candidate columns: states (B, N + 1, n_x), per-blade mean wrench (B, 2, 6)."""
    states, wrench = integrate(rotor, x0, controls, samples_per_rev, samples_per_rev,
                               keep=_hub_blades, substeps=substeps)
    return states, wrench.mean(axis=1)


def conditions(rotor, x0, controls, samples_per_rev, substeps=None):
    """Trim conditions (B, n_x + 4) for a batch of candidate (x0 (B, n_x), controls (B, 4))."""
    states, mean_b = _fly(rotor, x0, controls, samples_per_rev, substeps)
    mean = mean_b.sum(axis=1)
    periodic = (states[:, -1] - states[:, 0]) * _scale(rotor)
    return np.concatenate([periodic, _load_conditions(rotor, mean, controls)], axis=1), states, mean


def _jacobian(rotor, unknown, step, samples_per_rev, substeps):
    """Forward-difference Jacobian of the conditions. The blades are uncoupled (fixed shaft,
    frozen inflow), so one column perturbs the same state index of both blades and the per-blade
    periodicity and hub wrench separate the two effects: 4 + 2n columns instead of 4 + 4n."""
    nx = rotor.n_x
    bidx = blade_index(rotor)
    half = bidx.shape[1]
    cols = np.repeat(unknown[None], 1 + 4 + half, axis=0)
    for c in range(4):
        cols[1 + c, c] += step[c]
    for j in range(half):
        for b in (0, 1):
            cols[5 + j, 4 + bidx[b, j]] += step[4 + bidx[b, j]]
    states, mean_b = _fly(rotor, cols[:, 4:], cols[:, :4], samples_per_rev, substeps)
    scale = _scale(rotor)
    periodic = (states[:, -1] - states[:, 0]) * scale
    base_loads = _load_conditions(rotor, mean_b[:1].sum(axis=1), cols[:1, :4])[0]
    g0 = np.concatenate([periodic[0], base_loads])
    jac = np.zeros((nx + 4, 4 + nx))
    for c in range(4):
        g = np.concatenate([periodic[1 + c],
                            _load_conditions(rotor, mean_b[1 + c:2 + c].sum(axis=1), cols[1 + c:2 + c, :4])[0]])
        jac[:, c] = (g - g0) / step[c]
    ctrl0 = cols[:1, :4]
    for j in range(half):
        k = 5 + j
        for b in (0, 1):
            i = bidx[b, j]
            col = 4 + i
            rows = bidx[b]
            jac[rows, col] = (periodic[k, rows] - periodic[0, rows]) / step[col]
            d_mean = (mean_b[k, b] - mean_b[0, b])[None]
            # the load conditions are affine in the mean wrench: difference of the linear part
            jac[nx:, col] = (_load_conditions(rotor, d_mean, ctrl0)[0]
                             - _load_conditions(rotor, 0 * d_mean, ctrl0)[0]) / step[col]
    return g0, jac, states[0], mean_b[0].sum(axis=0)


def solve_trim(rotor, samples_per_rev=128, *, guess=None, tol=1e-9, max_iter=30,
               substeps=None) -> ElasticTrim:
    """Trim `rotor` (ElasticRotor); guess = (controls, x0) of a nearby trim (e.g. the undamaged
    blade's) or None."""
    n = check_samples_per_rev(samples_per_rev)
    nx = rotor.n_x
    controls = np.array([0.17, -0.012, -0.088, 0.154])     # near the undamaged trim
    x0 = np.zeros(nx)
    if guess is not None:
        controls = np.array(guess[0], float)
        if np.shape(guess[1]) == (nx,):
            x0 = np.array(guess[1], float)
    unknown = np.concatenate([controls, x0])
    scale = _scale(rotor)
    step = np.concatenate([np.full(4, 1e-7), 1e-6 / scale])
    it, norm = 0, np.inf
    for _ in range(max_iter):
        it += 1
        g0, jac, _, _ = _jacobian(rotor, unknown, step, n, substeps)
        norm = float(np.max(np.abs(g0)))
        if norm < tol:
            break
        delta = np.linalg.solve(jac, -g0)
        if not np.all(np.isfinite(delta)):
            raise TrimError(f'{rotor.name}: trim Newton step is not finite')
        # halve the step while it does not reduce the residual (a batch of trial lengths)
        lengths = 0.5 ** np.arange(4)
        trial = unknown[None] + lengths[:, None] * delta[None]
        gt, _, _ = conditions(rotor, trial[:, 4:], trial[:, :4], n, substeps)
        norms = np.max(np.abs(gt), axis=1)
        k = int(np.argmax(norms < norm)) if np.any(norms < norm) else int(np.argmin(norms))
        unknown = trial[k]
        if norms[k] < tol:
            break
    g, states, mean = conditions(rotor, unknown[None, 4:], unknown[None, :4], n, substeps)
    residual = float(np.max(np.abs(g[0, nx:])))
    periodicity = float(np.max(np.abs(g[0, :nx])))
    if not (residual < 1e-6 and periodicity < 1e-6):
        raise TrimError(f'{rotor.name}: trim did not converge (load residual {residual:.2e}, '
                        f'periodicity {periodicity:.2e}) after {it} iterations')
    return ElasticTrim(unknown[:4].copy(), states[0], mean[0], residual, periodicity, n, it)
