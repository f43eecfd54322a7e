"""Fixed-step RK4 integration of the nonlinear truth, batched over independent runs.

Sample k is taken at t_k = k dt, dt = 2 pi / (Omega N) (N samples per revolution). Each sample
interval is split into `substeps` RK4 steps. Process noise w_k is held over the sample interval
(a band-limited white sequence), and the sensors read the state, and the accelerations the
held noise causes, at t_k (see linearize.py for the matching discrete noise model).
"""
from __future__ import annotations

import numpy as np

MIN_SAMPLES_PER_REV, MAX_SAMPLES_PER_REV = 32, 512


def check_samples_per_rev(samples_per_rev: int) -> int:
    if not (isinstance(samples_per_rev, (int, np.integer))
            and MIN_SAMPLES_PER_REV <= samples_per_rev <= MAX_SAMPLES_PER_REV):
        raise ValueError(f'samples_per_rev = {samples_per_rev!r}: must be an integer in '
                         f'{MIN_SAMPLES_PER_REV}..{MAX_SAMPLES_PER_REV}')
    return int(samples_per_rev)


def default_substeps(samples_per_rev: int) -> int:
    """Keep the internal step at or below 1/128 rev (pitch mode ~4.4/rev: omega h < 0.25)."""
    return max(1, int(np.ceil(128 / samples_per_rev)))


# The process-noise loads are a held white sequence: its (one-sided, low-frequency) spectral
# density is 2 sigma^2 dt. The parameter files give sigma at this reference sampling; at N
# samples/rev the held sequence's sigma is scaled by sqrt(N / N_ref), so the spectral density,
# i.e. the physics of the unmodelled loads, does not change with the sampling (N = 128: as given).
NOISE_REFERENCE_SAMPLES_PER_REV = 128


def held_noise_sigma(noise_sigma, samples_per_rev: int) -> np.ndarray:
    """Standard deviation of the held process-noise loads at `samples_per_rev` (same density)."""
    return np.asarray(noise_sigma, float) * np.sqrt(samples_per_rev / NOISE_REFERENCE_SAMPLES_PER_REV)


def fly_over_runs(chunk, parallel_kernel, n_runs: int, args: tuple, parallel=None) -> None:
    """The flight kernels' dispatch (rigid fast_eom.fly, elastic fast_rotor.fly): every run in
    this thread, ``chunk(0, n_runs, *args)``, or split over numba's threads,
    ``parallel_kernel(*args, n_threads)``. parallel None: split when there are several runs
    and several threads; a run's result is the same either way."""
    from numba import get_num_threads

    threads = get_num_threads()
    if parallel is None:
        parallel = n_runs > 1 and threads > 1
    if parallel and threads > 1 and n_runs > 1:
        parallel_kernel(*args, min(n_runs, threads))
    else:
        chunk(0, n_runs, *args)


def sample_interval(rotor, samples_per_rev: int) -> float:
    return 2.0 * np.pi / (rotor.params.rotor_speed * samples_per_rev)


def rk4_interval(rotor, x, t, dt, controls, w=None, blade=None, substeps=1, snapshot=False):
    """Advance x over one sample interval [t, t + dt]; optionally return the snapshot at t."""
    h = dt / substeps
    snap = None
    for i in range(substeps):
        ti = t + i * h
        if i == 0 and snapshot:
            k1, snap = rotor.evaluate(x, ti, controls, w, blade, snapshot=True)
        else:
            k1 = rotor.evaluate(x, ti, controls, w, blade)
        k2 = rotor.evaluate(x + 0.5 * h * k1, ti + 0.5 * h, controls, w, blade)
        k3 = rotor.evaluate(x + 0.5 * h * k2, ti + 0.5 * h, controls, w, blade)
        k4 = rotor.evaluate(x + h * k3, ti + h, controls, w, blade)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return (x, snap) if snapshot else x


INTEGRATION_METHODS = ('kernel', 'loop')


def integrate(rotor, x0, controls, n_samples, samples_per_rev, *, noise=None, blade=None,
              substeps=None, t0=0.0, keep=None, method=None):
    """Integrate from x0 (B, n_x) over n_samples sample intervals.

    noise: (B, n_samples, 12) held loads or None. keep: callable(snapshot) -> array to store per
    sample (e.g. the sensor channels), or None. Returns (states (B, n_samples + 1, n_x),
    kept (B, n_samples, ...) or None).
    method: 'loop' steps rk4_interval sample by sample in Python (any rotor); 'kernel' flies
    every run to its end inside one numba call (rotors with a `fly` method: the articulated
    rotor on its numba backend), the same arithmetic in the same order, so bit for bit the
    loop's result, without its Python cost per sample. None: the kernel where there is one.
    """
    if method is None:
        method = 'kernel' if getattr(rotor, 'can_fly', False) else 'loop'
    if method not in INTEGRATION_METHODS:
        raise ValueError(f'method = {method!r}: use one of {INTEGRATION_METHODS}')
    dt = sample_interval(rotor, samples_per_rev)
    substeps = substeps or default_substeps(samples_per_rev)
    if method == 'kernel':
        if not getattr(rotor, 'can_fly', False):
            raise ValueError(f"method 'kernel' needs a rotor with a flight kernel, not {type(rotor).__name__}"
                             f" (backend {getattr(rotor, 'backend', None)!r})")
        nb = np.shape(x0)[0]
        t_start = t0 + np.arange(n_samples) * dt      # t0 + k dt, as the loop's
        states, snap = rotor.fly(x0, t_start, np.full(n_samples, dt), np.broadcast_to(controls, (nb, 4)),
                                 substeps=substeps, noise=noise, blade=blade,
                                 keep_from=None if keep is None else 0)
        if keep is None:
            return states, None
        value = keep(snap)
        return states, value.reshape((nb, n_samples) + value.shape[1:])
    x = np.array(x0, float)
    states = np.empty((x.shape[0], n_samples + 1, x.shape[1]))
    states[:, 0] = x
    kept = None
    for k in range(n_samples):
        t = t0 + k * dt
        w = None if noise is None else noise[:, k]
        if keep is not None:
            x, snap = rk4_interval(rotor, x, t, dt, controls, w, blade, substeps, snapshot=True)
            value = keep(snap)
            if kept is None:
                kept = np.empty((x.shape[0], n_samples) + value.shape[1:])
            kept[:, k] = value
        else:
            x = rk4_interval(rotor, x, t, dt, controls, w, blade, substeps)
        states[:, k + 1] = x
    return states, kept
