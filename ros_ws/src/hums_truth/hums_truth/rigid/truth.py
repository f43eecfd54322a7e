"""Truth simulation: the nonlinear rotor flown from its trimmed orbit with noise, many runs at once.

Runs are independent: run i of a call with seed s draws its process noise and sensor noise from
numpy's PCG64 seeded by SeedSequence([s, i]) (record.run_generators), so a run's data do not
depend on how many runs are simulated together. Optional blade-to-blade scatter multiplies
every blade parameter that a fault can change (stiffness, dampers, mass) by
1 + scatter * U(-1, 1), per blade and run; such a rotor is off its trim, so `settle_revs`
noise-free revolutions are flown first.
The runs without scatter are flown as their deviation from the trimmed orbit, with one
evaluation of the nonlinear model per sample (deviation.py); runs with scatter by RK4.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..flight_state import measured_flight_states
from ..flights import ALL_GROUPS, channel_index
from ..integrate import INTEGRATION_METHODS, check_samples_per_rev, held_noise_sigma, integrate, sample_interval
from ..record import TruthRecord, run_generators
from . import deviation
from .faults import BLADE_PARAMETERS
from .hypotheses import deviation_maps, trimmed_rotor


def simulate_truth(params, fault, sensors, *, n_runs=1, n_revs=5, samples_per_rev=128, seed=0,
                   first_run=0, scatter=0.0, settle_revs=None, process_noise=True,
                   fidelity=None, aircraft=0, method=None, flights=None,
                   run_changes=None, onset=None) -> TruthRecord:
    """Fly `n_runs` independent single runs of the truth (fault may be None) and measure them.

    fidelity: a hums_truth.fidelity.Fidelity; with any effect on, the run is rigid/realistic.py's
    (the same process and sensor noise draws, plus the effects); None or ideal: this model.
    aircraft: the seed of the as-built aircraft (tolerances, sensor calibration, flights).
    method: 'deviation' (the default without scatter: the deviation from the trimmed orbit, one
    evaluation per sample, deviation.py), or integrate.integrate's RK4 ('kernel': whole flights
    in one numba call, the default with scatter; 'loop': the Python loop over samples, the same
    data bit for bit). The deviation agrees with RK4 to ~1e-4 sensor sigma (deviation.py).
    run_changes: (runs,) the fault's change per run (faults.fault_change; a fault growing over
    flight hours, campaign.py) about the fault's trim; realistic truths only.
    flights: a hums_truth.flights.FlightCache: the flight is integrated once for every sensor
    group and later calls with other sensors (or the same) read it back; the record is bit for
    bit the one without the cache.
    onset: a rigid/onset.FaultOnset: the fault starts during the run (a step or a ramp at a
    chosen time; before it the run is the undamaged one of the same seed); ideal truths fly it
    by the deviation method, realistic ones by the kernel.
    """
    n = check_samples_per_rev(samples_per_rev)
    if not (isinstance(n_runs, (int, np.integer)) and n_runs >= 1):
        raise ValueError(f'n_runs = {n_runs!r}: must be a positive integer')
    if not (isinstance(n_revs, (int, np.integer)) and n_revs >= 1):
        raise ValueError(f'n_revs = {n_revs!r}: must be a positive integer')
    if not (0.0 <= scatter <= 0.2):
        raise ValueError(f'scatter = {scatter!r}: blade-to-blade variation must be in [0, 0.2]')
    if fidelity is not None and not fidelity.ideal:
        if scatter > 0.0:
            raise ValueError('scatter and truth fidelity effects are exclusive: use tolerances')
        from .realistic import simulate_realistic
        return simulate_realistic(params, fault, sensors, fidelity, aircraft=aircraft,
                                  n_runs=n_runs, n_revs=n_revs, samples_per_rev=n, seed=seed,
                                  first_run=first_run, settle_revs=settle_revs,
                                  process_noise=process_noise, method=method, flights=flights,
                                  run_changes=run_changes, onset=onset)
    if run_changes is not None:
        raise ValueError('run_changes (a fault change per run, rigid/realistic.py) needs a '
                         'realistic truth: the ideal truth flies its fault\'s own trim')
    rotor, trim = trimmed_rotor(params, fault, n)
    method = _method(method, scatter, rotor)
    n_samples = n_revs * n
    if onset is not None:
        onset.check_run(n_samples * sample_interval(rotor, n), fault)
        if method != 'deviation':
            raise ValueError(f"a fault onset in the ideal truth is flown by the deviation "
                             f"method, not {method!r} (nor with blade scatter)")
    gens = run_generators(seed, n_runs, first_run)
    sigma_w = held_noise_sigma(rotor.noise_sigma, n) if process_noise else np.zeros_like(rotor.noise_sigma)
    w = np.stack([g.standard_normal((n_samples, sigma_w.size)) for g in gens]) * sigma_w
    v = np.stack([g.standard_normal((n_samples, len(sensors.channels))) for g in gens]) * sensors.sigma
    key, clean = None, None
    if flights is not None:
        key = flights.key('rigid-ideal', dataclasses.asdict(params),
                          None if fault is None else dataclasses.asdict(fault), n_runs, n_revs, n,
                          seed, first_run, scatter, settle_revs, process_noise, method,
                          *(() if onset is None else (onset.as_dict(),)))
        hit = flights.get(key)
        if hit is not None:
            clean = hit[0][..., channel_index(sensors)]
    if clean is None:
        measured = sensors if flights is None else ALL_GROUPS
        if onset is None:
            clean = _fly(params, fault, rotor, trim, gens, w, n, n_samples, scatter, settle_revs,
                         method, measured)
        else:
            clean = _fly_onset(params, fault, onset, w, n, n_samples,
                               sample_interval(rotor, n), measured)
        if flights is not None:
            flights.put(key, clean, np.zeros(0))
            clean = clean[..., channel_index(sensors)]
    k = np.arange(n_samples)
    # the ideal truth flies the design condition, read by ideal sensors (flight_state.py)
    states = measured_flight_states([params] * n_runs, None, aircraft=aircraft, run_seed=seed,
                                    first_run=first_run)
    return TruthRecord(clean + v, clean, k % n, k * sample_interval(rotor, n), sensors.channels,
                       n, (int(seed), int(first_run)), flight_condition=np.zeros(n_runs, int),
                       **states)


TRUTH_METHODS = ('deviation',) + INTEGRATION_METHODS


def _method(method, scatter, rotor):
    """The integrator of an ideal flight: `method`, or the default (module docstring)."""
    if method is None:
        return 'deviation' if scatter == 0.0 and rotor.can_fly else ('kernel' if rotor.can_fly else 'loop')
    if method not in TRUTH_METHODS:
        raise ValueError(f'method = {method!r}: use one of {TRUTH_METHODS}')
    if method == 'deviation' and (scatter > 0.0 or not rotor.can_fly):
        raise ValueError("method 'deviation' flies the trimmed rotor's own blades with the numba "
                         "backend: not with blade scatter (use 'kernel')")
    return method


def _fly_onset(params, fault, onset, w, n, n_samples, dt, measured):
    """Noise-free channels of a fault that starts during the run (rigid/onset.py): the
    segments of constant blade by the deviation method, each about its own trimmed orbit with
    its own controls, from the state where the last one ended, the same noise draws."""
    segments = onset.segments(fault, n_samples, dt, n)
    stops = [k0 for k0, _ in segments[1:]] + [n_samples]
    n_runs = w.shape[0]
    x, pieces = None, []
    for (k0, seg_fault), k1 in zip(segments, stops):
        rotor, trim = trimmed_rotor(params, seg_fault, n)
        maps = deviation_maps(params, seg_fault, n)
        x0 = np.repeat(trim.orbit[:1], n_runs, axis=0) if x is None else x
        x, snap = deviation.fly(rotor, maps, x0, k1 - k0,
                                np.broadcast_to(trim.controls, (n_runs, 4)), first_phase=k0 % n,
                                noise=w[:, k0:k1], keep_from=0, store_states=False)
        value = measured.measure(snap)
        pieces.append(value.reshape((n_runs, k1 - k0) + value.shape[1:]))
    return np.concatenate(pieces, axis=1)


def _fly(params, fault, rotor, trim, gens, w, n, n_samples, scatter, settle_revs, method, measured):
    """Noise-free channels (runs, samples, m) of `measured` along the flown runs: the blade
    scatter drawn (after the noise draws of gens), the settling revolutions, the flight."""
    n_runs = len(gens)
    blade = None
    x0 = np.repeat(trim.orbit[:1], n_runs, axis=0)
    if method == 'deviation':
        maps = deviation_maps(params, fault, n)
        _, snap = deviation.fly(rotor, maps, x0, n_samples, np.broadcast_to(trim.controls, (n_runs, 4)),
                                noise=w, keep_from=0, store_states=False)
        value = measured.measure(snap)
        return value.reshape((n_runs, n_samples) + value.shape[1:])
    if scatter > 0.0:
        blade = {}
        for name in BLADE_PARAMETERS:
            u = np.stack([g.uniform(-1.0, 1.0, 2) for g in gens])
            blade[name] = rotor.blade[name][None, :] * (1.0 + scatter * u)
        settle = 2 if settle_revs is None else settle_revs
        if settle:
            states, _ = integrate(rotor, x0, trim.controls, settle * n, n, blade=blade,
                                  method=method)
            x0 = states[:, -1]
    _, clean = integrate(rotor, x0, trim.controls, n_samples, n, noise=w, blade=blade,
                         keep=measured.measure, method=method)
    return clean
