"""A Monte-Carlo cell whose bank's calibration holds several flight regimes.

Each run of the truth is filtered by the calibrated bank of the regime its *measured* flight
state (the truth record's indicated airspeed and gross-weight estimate, hums_truth/flight_state.py)
falls in (core/regime_decisions.py); a run in no calibrated regime is flagged
(`no_baseline_for_regime`) and left out of p_FA / p_D / p_I, never counted as a detection.
study/rigid.py study_cell sends such cells here; a calibration of one baseline for every flight
state stays on the plain path (core/montecarlo.py), bit for bit as before.
"""
from __future__ import annotations

import time

import numpy as np

from hums_mmae.core.regime_decisions import monte_carlo_cell_by_regime
from hums_mmae.core.regimes import FlightState, select_regime


def cell_settings(setup, fault, fidelity, aircraft, revs) -> dict:
    """What a cell's result says of the bank and the truth it was run with (the rigid cell's,
    study/rigid.py, and the per-regime cell's alike)."""
    return {'sensors': setup.sensors.label, 'noise': setup.sensors.noise, 'level': setup.level,
            'true': 'baseline' if fault is None else fault.label(),
            'truth_fidelity': fidelity.label, 'aircraft': int(aircraft),
            'process_noise_scale': setup.process_noise_scale,
            'measurement_noise_scale': setup.measurement_noise_scale,
            'calibration': setup.calibration_path, 'known_inputs': setup.known_inputs,
            'gust_model': setup.gust_model, 'revs_per_run': revs}


def needs_regimes(cal_set) -> bool:
    """A calibration whose baseline depends on the flight state (not one for every state)."""
    return cal_set is not None and not (len(cal_set.calibrations) == 1
                                        and cal_set.regimes[0].every_flight_state)


def regime_study_cell(setup, cal_set, fault, fidelity, params, *, runs, seed, batch, tol,
                      min_runs, scatter, aircraft, flights, revs, simulate_truth) -> dict:
    """study_cell's result for a calibration of several regimes (see the module docstring):
    the cell's fields plus runs_per_regime, flagged_runs, flags and flag_reasons."""
    import dataclasses
    t0 = time.perf_counter()
    setups = [dataclasses.replace(setup, regime=r.name) for r in cal_set.regimes]
    banks = {}

    def bank_for(index):      # built when a run first needs it: a regime never flown costs nothing
        if index not in banks:
            banks[index] = setups[index].bank()
        return banks[index]

    timing = {'truth_s': 0.0}

    def simulate(n_runs, batch_seed):
        t = time.perf_counter()
        rec = simulate_truth(params, fault, setup.sensors, n_runs=n_runs, n_revs=revs,
                             samples_per_rev=setup.samples_per_rev, seed=batch_seed,
                             scatter=scatter, fidelity=fidelity, aircraft=aircraft, flights=flights)
        timing['truth_s'] += time.perf_counter() - t
        a = rec.airspeed_kt if rec.airspeed_kt is not None else np.full(n_runs, np.nan)
        w = rec.gross_weight_kg if rec.gross_weight_kg is not None else np.full(n_runs, np.nan)
        selections = [select_regime(cal_set.regimes, FlightState(float(x), float(y)))
                      for x, y in zip(a, w)]
        return rec.z, setup.inputs_from_record(rec, params), selections

    names = setup.names
    true_index = names.index('baseline' if fault is None else fault.name)
    out = monte_carlo_cell_by_regime(simulate, bank_for, names, cal_set.regimes, true_index, 0,
                                     max_runs=runs, batch=min(batch, runs), n_revs=revs,
                                     samples_per_rev=setup.samples_per_rev, tol=tol,
                                     min_runs=min(min_runs, runs), seed=seed)
    total = time.perf_counter() - t0
    counts = np.asarray(out['identified_counts'])
    out.update(cell_settings(setup, fault, fidelity, aircraft, revs))
    out.update({
        'identified_model': names[int(np.argmax(counts))] if counts.sum() else None,
        'timing_s': {'truth': timing['truth_s'], 'cell_total': total,
                     'bank_and_decisions': total - timing['truth_s']},
    })
    return out
