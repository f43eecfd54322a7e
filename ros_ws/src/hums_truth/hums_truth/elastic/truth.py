"""Truth simulation of the elastic rotor: the nonlinear rotor with the truth's (larger) mode set,
flown from its own trimmed orbit with held process noise, many runs at once.

As the rigid rotor (hums_truth.rigid.truth): run i of a call with seed s draws its process noise
and then its sensor noise from PCG64(SeedSequence([s, i])), so a run's data do not depend on how
many runs are simulated together. The truth differs from the filters in: more modes per blade
(data/elastic.yaml modes.truth vs modes.filter), the structural equations exact in the total
pitch (modes.truth_structure; the filters' are second order), the nonlinear equations instead
of their linearization, and its own trim.

Truth fidelity (hums_truth.fidelity, docs/elastic.md): of its effects only `sensors` (scale factor,
bias, outliers, sample-time jitter of the installed hub-load sensors) applies here, because it
acts on the sensor output alone. The rotor-side effects are rigid/realistic.py's, flown through
the articulated rotor's kernel (per-blade parameters, the inflow it reads, a varying rotor
speed); the elastic rotor has none of those inputs (ELASTIC_EFFECTS).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..fidelity import FidelityError, apply_sensor_effects
from ..integrate import INTEGRATION_METHODS, check_samples_per_rev, held_noise_sigma, integrate, sample_interval
from ..record import TruthRecord, run_generators
from . import deviation
from .deviation import deviation_maps
from .hypotheses import reference_output, role_modes, trimmed_rotor
from .params import Crack, ElasticParams
from .threads import single_blas_thread

ELASTIC_EFFECTS = ('sensors',)
TRUTH_METHODS = ('deviation',) + INTEGRATION_METHODS


def simulate_truth(ep: ElasticParams, crack: Crack | None, sensors, *, n_runs=1, n_revs=5,
                   samples_per_rev=128, seed=0, first_run=0, process_noise=True,
                   n_modes: int | None = None, substeps=None, fidelity=None,
                   aircraft: int = 0, method=None, flights=None) -> TruthRecord:
    """Fly `n_runs` independent single runs of the truth (crack may be None) and measure them.

    fidelity: a hums_truth.fidelity.Fidelity with at most the effects of ELASTIC_EFFECTS on
    (FidelityError otherwise); aircraft: the seed of the installed sensors' calibration.
    method: 'deviation' (the default: the deviation from the trimmed orbit, one evaluation of
    the rotor per sample, deviation.py), or integrate.integrate's RK4 ('kernel': whole flights
    in fast_rotor's numba kernel; 'loop': rotor.py's numpy equations sample by sample, the same
    data to rounding).
    flights: a hums_truth.flights.FlightCache: a flight (the noise-free channels of these
    sensors) already flown with the same arguments is read back, bit for bit; the noise and the
    sensors' own errors are drawn as always."""
    n = check_samples_per_rev(samples_per_rev)
    if not (isinstance(n_runs, (int, np.integer)) and n_runs >= 1):
        raise ValueError(f'n_runs = {n_runs!r}: must be a positive integer')
    if not (isinstance(n_revs, (int, np.integer)) and n_revs >= 1):
        raise ValueError(f'n_revs = {n_revs!r}: must be a positive integer')
    if fidelity is not None:
        check_elastic_fidelity(fidelity)
    n_modes = int(n_modes or role_modes(ep, 'truth'))
    rotor, trim = trimmed_rotor(ep, crack, n_modes, n, ep.truth_structure)
    if method is None:
        method = 'deviation' if rotor.can_fly else 'loop'
    if method not in TRUTH_METHODS:
        raise ValueError(f'method = {method!r}: use one of {TRUTH_METHODS}')
    if method == 'deviation' and (not rotor.can_fly or substeps is not None):
        raise ValueError("method 'deviation' needs the flight kernel's rotor (structure 'exact') "
                         "and no substeps (it takes one evaluation per sample)")
    n_samples = n_revs * n
    gens = run_generators(seed, n_runs, first_run)
    sigma_w = held_noise_sigma(rotor.noise_sigma, n) if process_noise else np.zeros_like(rotor.noise_sigma)
    w = np.stack([g.standard_normal((n_samples, sigma_w.size)) for g in gens]) * sigma_w
    v = np.stack([g.standard_normal((n_samples, len(sensors.channels))) for g in gens]) * sensors.sigma
    key, clean = None, None
    if flights is not None:
        key = flights.key('elastic', ep.as_dict(), None if crack is None else dataclasses.asdict(crack),
                          list(sensors.channels), n_runs, n_revs, n, seed, first_run, process_noise,
                          n_modes, substeps, method)
        hit = flights.get(key)
        if hit is not None:
            clean = hit[0]
    if clean is None:
        x0 = np.repeat(trim.orbit[:1], n_runs, axis=0)
        if method == 'deviation':
            _, _, maps = deviation_maps(ep, crack, n_modes, n, ep.truth_structure)
            _, snap = deviation.fly(rotor, maps, x0, n_samples, trim.controls, noise=w,
                                    keep_from=0, store_states=False)
            value = sensors.measure(snap)
            clean = value.reshape((n_runs, n_samples) + value.shape[1:])
        else:
            with single_blas_thread():
                _, clean = integrate(rotor, x0, trim.controls, n_samples, n, noise=w,
                                     keep=sensors.measure, substeps=substeps, method=method)
        if flights is not None:
            flights.put(key, clean, np.zeros(0))  # read-only from here, as a hit would be
    k = np.arange(n_samples)
    t = k * sample_interval(rotor, n)
    if fidelity is not None and fidelity.on('sensors'):
        clean, v = apply_sensor_effects(clean, v, np.broadcast_to(t, clean.shape[:2]), sensors,
                                        fidelity, aircraft=aircraft, seed=seed, first_run=first_run)
    return TruthRecord(clean + v, clean, k % n, t, sensors.channels, n, (int(seed), int(first_run)))


def check_elastic_fidelity(fidelity) -> None:
    """FidelityError naming the effects the elastic truth does not have, and why."""
    missing = [e for e in sorted(fidelity.enabled) if e not in ELASTIC_EFFECTS]
    if missing:
        raise FidelityError(
            f'truth effect(s) {", ".join(missing)} not available on the elastic truth: only '
            f'{", ".join(ELASTIC_EFFECTS)} (the rotor-side effects need per-blade parameters, an '
            'injected inflow and a varying rotor speed in the elastic rotor; docs/elastic.md)')


def trimmed_output(ep: ElasticParams, crack: Crack | None, sensors, samples_per_rev: int = 128,
                   n_modes: int | None = None) -> np.ndarray:
    """Noise-free sensor channels (N, m) along the hypothesis's own trimmed orbit (truth modes)."""
    return reference_output(ep, crack, sensors, samples_per_rev, n_modes)
