"""The truth flown as its deviation from the trimmed orbit: one model evaluation per sample.

The ideal truths (the articulated rotor without blade scatter, rigid/deviation.py; the elastic
rotor, elastic/deviation.py) are a rotor flown from its own trimmed periodic orbit x*(t),
perturbed by the held process-noise loads w_k. Written for the deviation d = x - x* with the
nonlinear terms kept (the E1 split of docs/method.md, without dropping anything):

    d' = F(t) d + G(t) w + n(t, d, w),   n = f(t, x* + d, w) - f(t, x*, 0) - F d - G w

F, G: the Jacobians of the nonlinear equations of motion f on the orbit (central differences,
as linearize.py's). Over a sample interval, with w held, variation of constants gives exactly

    d_k+1 = Phi_k d_k + Gamma_k w_k + int_0^dt Phi(t_k+1, t_k + s) n(t_k + s) ds

and the kernels hold n at its value at the sample's start (exponential Euler, Hochbruck &
Ostermann 2010, Acta Numerica 19):

    d_k+1 = Phi_k d_k + Gamma_k w_k + Psi_k n_k
          = (Phi_k - Psi_k F_k) d_k + Psi_k (f(t_k, x_k, w_k) - f*_k) + (Gamma_k - Psi_k G_k) w_k

Phi_k, Gamma_k: the Jacobians of the one-sample map on the orbit, RK4 at `substeps` steps per
sample; Psi_k = int_0^dt exp(F s) ds with F at the middle of the interval (linearize.py's
zero-order hold, for the identity input). The linear part is then that RK4's, and the only
approximation is n held over the sample: n is second order in (d, w), so its error is small
twice over. The one evaluation of f per sample is the one the sensors need at t_k anyway (the
snapshot), so a flight costs one evaluation of the full nonlinear model and one matrix-vector
product (n_x x (2 n_x + p)) per sample, against RK4's four evaluations.

Where the reference orbit is not the run's own (blade scatter, the realistic aircraft's
tolerances, inflow and rotor speed) n is no longer small and the truth keeps RK4.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from .cache import cache_dir, source_hash
from .integrate import sample_interval
from .linearize import _jacobians, _steps


@dataclass(frozen=True)
class OrbitDeviationMaps:
    """The per-phase maps of the deviation step, for one trimmed rotor at N samples/rev."""

    x_orbit: np.ndarray     # (N + 1, n_x) the trimmed orbit at the samples
    f_orbit: np.ndarray     # (N, n_x) the state derivative on it (no noise)
    # (N, 2 n_x + p, n_x): the step's matrix [Phi - Psi F | Psi | Gamma - Psi G], transposed:
    # the kernels add it column by column (r inner: vectorises without reassociating a sum)
    step_t: np.ndarray
    dt: float

    @property
    def samples_per_rev(self) -> int:
        return self.f_orbit.shape[0]

    def arrays(self) -> dict:
        return {'x_orbit': self.x_orbit, 'f_orbit': self.f_orbit, 'step_t': self.step_t,
                'dt': self.dt}

    @classmethod
    def from_arrays(cls, data) -> OrbitDeviationMaps:
        return cls(np.ascontiguousarray(data['x_orbit']), np.ascontiguousarray(data['f_orbit']),
                   np.ascontiguousarray(data['step_t']), float(data['dt']))


_MEMORY: dict = {}


def maps_source_hash(kernel_module_file) -> str:
    """Hash of the deviation step's own sources (this file and a rotor's kernel module): a part
    of the maps' cache key beside the trim's, so editing the step leaves the trims valid."""
    return source_hash([Path(__file__), Path(kernel_module_file)])


def cached_maps(prefix: str, key: str, build) -> OrbitDeviationMaps:
    """Maps from memory, else from <cache>/<prefix>-<key>.npz, else build() and store them
    (atomically, a temporary file per process: study workers may build the same maps)."""
    if key not in _MEMORY:
        path = cache_dir() / f'{prefix}-{key}.npz'
        if path.exists():
            with np.load(path) as data:
                maps = OrbitDeviationMaps.from_arrays(data)
        else:
            maps = build()
            tmp = path.with_name(f'{path.stem}.{os.getpid()}.tmp.npz')
            np.savez(tmp, **maps.arrays())
            tmp.replace(path)
        _MEMORY[key] = maps
    return _MEMORY[key]


def _rk4(evaluate, x, t, dt, w, substeps):
    """RK4 over [t, t + dt] (rows of x at their own t) with w held: integrate.rk4_interval's."""
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = evaluate(x, ti, w)
        k2 = evaluate(x + 0.5 * h * k1, ti + 0.5 * h, w)
        k3 = evaluate(x + 0.5 * h * k2, ti + 0.5 * h, w)
        k4 = evaluate(x + h * k3, ti + h, w)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def build_maps(rotor, trim, *, substeps: int, evaluate=None, x_step=None) -> OrbitDeviationMaps:
    """The deviation maps of `rotor` about its trim: central differences of the nonlinear model
    on the orbit. evaluate(x (B, n_x), t (B,), w (B, p)) -> f (B, n_x): the derivative the
    flight kernel evaluates (default rotor.evaluate with the trim controls)."""
    n_ph = trim.samples_per_rev
    dt = sample_interval(rotor, n_ph)
    if evaluate is None:
        def evaluate(x, tt, w):
            return rotor.evaluate(x, tt, trim.controls, w)
    x_orbit = np.ascontiguousarray(trim.orbit, float)
    x_ph = x_orbit[:n_ph]
    t = np.arange(n_ph) * dt
    p = len(rotor.noise_sigma)
    w0 = np.zeros((n_ph, p))
    x_step = _steps(rotor) if x_step is None else np.asarray(x_step, float)
    w_step = np.maximum(rotor.noise_sigma, 1.0)

    def deriv(x, w, tt):
        return evaluate(x, tt, w)

    def one_sample(x, w, tt):
        return _rk4(evaluate, x, tt, dt, w, substeps)

    f_jac, g_jac = _jacobians(deriv, x_ph, w0, t, x_step, w_step)          # F_k, G_k at t_k
    phi, gamma = _jacobians(one_sample, x_ph, w0, t, x_step, w_step)       # the one-sample map
    x_mid = _rk4(evaluate, x_ph, t, 0.5 * dt, w0, substeps)
    f_mid, _ = _jacobians(deriv, x_mid, w0, t + 0.5 * dt, x_step, w_step)
    n_x = x_ph.shape[1]
    aug = np.zeros((n_ph, 2 * n_x, 2 * n_x))      # Van Loan: expm([[F, I], [0, 0]] dt) -> Psi
    aug[:, :n_x, :n_x] = f_mid * dt
    aug[:, :n_x, n_x:] = np.eye(n_x) * dt
    psi = expm(aug)[:, :n_x, n_x:]
    step = np.concatenate([phi - psi @ f_jac, psi, gamma - psi @ g_jac], axis=2)
    return OrbitDeviationMaps(x_orbit, np.ascontiguousarray(deriv(x_ph, w0, t)),
                              np.ascontiguousarray(np.swapaxes(step, 1, 2)), float(dt))


def check_maps(maps: OrbitDeviationMaps, n_x: int, rotor_speed: float, f_phase) -> None:
    """ValueError unless `maps` are of this rotor: state size, sampling, and f_phase (the
    derivative recomputed on the orbit at the flight's first phase) equal to the maps' own."""
    if maps.step_t.shape[2] != n_x or not np.isclose(
            maps.dt * maps.samples_per_rev * rotor_speed, 2.0 * np.pi, rtol=1e-12):
        raise ValueError('the deviation maps were built for another rotor')
    phase, f = f_phase
    if not np.allclose(f, maps.f_orbit[phase], rtol=0.0, atol=1e-9 * np.abs(maps.f_orbit).max()):
        raise ValueError('the deviation maps are not of this rotor and controls (another fault, '
                         'crack, parameters or trim)')
