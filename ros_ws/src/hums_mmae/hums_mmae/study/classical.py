"""The classical HUMS detector's Monte-Carlo cell beside the bank's (docs/method.md 5.1).

`classical_study_cell` flies the SAME truth runs as `study.rigid.study_cell` with the same
arguments (the batches' seeds are montecarlo.batch_seed(seed, b), the batch size and the
stopping rule are the bank cell's; common random numbers, so the two detectors' differences are
paired) and decides them with core/classical.ClassicalDetector:
- trained on `training_runs` healthy runs (default 30, as `hums calibrate --simulate` and the
  K = 30 calibration of case 9) of the same aircraft and truth, flown with a different seed: by
  default case 9's calibration stream (study/calibrated.CALIBRATION_SEED + aircraft), so the
  detector learns from the very flights the calibrated bank of case 9 learns from;
- signatures from the filters' own models: y*_j - y*_0 of BankSetup's models (a calibration
  shifts every y*_j by the same baseline, so it leaves them unchanged);
- the known regressor: each run's tacho-measured mean rotor speed deviation, from the truth
  record's sample times at phase 0 (the tacho pulses), never the truth's internal rotor speed
  (with a constant speed, the ideal truth, the detector drops it).
The result has the keys of study_cell's result where they mean the same (p_fa / p_d / p_i,
the confusion row, counts, seeds, the convergence figures, the truth settings) and a
`classical` section (the detector's summary: threshold, shrinkage, d' per fault, training).
"""
from __future__ import annotations

import time

import numpy as np

from hums_mmae.core.classical import DEFAULT_HARMONICS, DEFAULT_P_FA, ClassicalDetector, complete_runs, mean_rotor_speed
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.montecarlo import agresti_coull_se, batch_seed
from hums_truth.acquisition import DEFAULT_RUN_REVS, check_run_revs

TRAINING_RUNS = 30                  # healthy runs of the detector's fit (hums calibrate's K)
STUDY_THRESHOLDS = ('chi2', 'leave_one_out', 'held_out')
SPEED_REGRESSOR = 'tacho_rotor_speed_deviation'
HELD_OUT_STREAM = 10_000            # batch_seed(training_seed, HELD_OUT_STREAM + s): held-out runs


def model_signatures(models) -> dict:
    """{hypothesis name: (N, m) y*_j - y*_0} of the damaged hypotheses (models[0]: baseline)."""
    y_base = np.asarray(models[0].y0)
    return {m.name: np.asarray(m.y0) - y_base for m in models[1:]}


def tacho_speed_deviation(rec, nominal_speed: float) -> np.ndarray:
    """(runs, 1) each run's mean rotor speed from its tacho pulses (the phase-0 sample times),
    relative to the nominal speed, minus 1."""
    return (mean_rotor_speed(rec.tacho_times()) / float(nominal_speed) - 1.0)[:, None]


def classical_study_cell(setup, fault_name: str, *, runs=150, seed=0, batch=50, tol=0.03,
                         min_runs=50, severity=None, scatter=0.0, truth='ideal', aircraft=0,
                         flights=None, training_runs=TRAINING_RUNS, training_seed=None,
                         harmonics=DEFAULT_HARMONICS, window_revs=None, p_fa=DEFAULT_P_FA,
                         threshold='chi2', identification='glrt', shrinkage='auto',
                         speed_regressor=True, training_sessions=1, revs=DEFAULT_RUN_REVS,
                         training_flights=None) -> dict:
    """Monte-Carlo cell of the classical detector on study_cell's truth runs (module doc).

    threshold: 'chi2' (the design p_FA's chi-square quantile), 'leave_one_out' (over the
    training runs) or 'held_out' (`training_runs` more healthy runs, not in the fit, flown in as
    many sessions with seeds of their own). training_seed: default CALIBRATION_SEED + aircraft. training_sessions: the
    training runs flown as that many separate truth calls (sessions s = 0..S-1 of
    training_runs / S runs, seeds batch_seed(training_seed, s); 1: one call with training_seed
    itself, hums calibrate's flights). The realistic truth draws its governor oscillation phase
    per call and flight condition, so one call's runs share 3 rotor-speed profiles: more
    sessions show the detector more of the between-flight variation. revs: the single run's
    length in revolutions (default the paper's 5), the training runs' as well: the synchronous
    average of a longer run has a smaller spread, so the detector learns from runs of the length
    it decides. training_flights: the FlightCache of the training (and held-out) runs, default
    `flights` (the cells of one aircraft, truth and length in every true case train on the
    same healthy runs: study/cells.training_flights keeps them across truth groups)."""
    from hums_mmae.core.bank_setup import true_fault
    from hums_mmae.study.calibrated import CALIBRATION_SEED
    from hums_truth.fidelity import Fidelity, truth_spec
    from hums_truth.rigid.truth import simulate_truth

    revs = check_run_revs(revs)
    if threshold not in STUDY_THRESHOLDS:
        raise ParameterError(f'threshold = {threshold!r}: one of {", ".join(STUDY_THRESHOLDS)}')
    if not (isinstance(training_runs, (int, np.integer)) and training_runs >= 3):
        raise ParameterError(f'training_runs = {training_runs!r}: at least 3 healthy runs')
    params = setup.params()
    fidelity = truth if isinstance(truth, Fidelity) else truth_spec(truth, setup.params_path)
    fault = true_fault(fault_name, setup.level if severity is None else None, severity)
    n = setup.samples_per_rev
    training_seed = CALIBRATION_SEED + int(aircraft) if training_seed is None else int(training_seed)
    timing = {'truth_s': 0.0}

    training_flights = flights if training_flights is None else training_flights

    def fly(f, n_runs, run_seed, cache=flights):
        t = time.perf_counter()
        rec = simulate_truth(params, f, setup.sensors, n_runs=n_runs, n_revs=revs,
                             samples_per_rev=n, seed=run_seed,
                             scatter=scatter, fidelity=fidelity, aircraft=aircraft, flights=cache)
        timing['truth_s'] += time.perf_counter() - t
        speed = (tacho_speed_deviation(rec, params.rotor_speed) if speed_regressor
                 else np.zeros((n_runs, 0)))
        return rec.z, speed

    t0 = time.perf_counter()
    names = setup.names
    models = setup.models()
    detector = ClassicalDetector(model_signatures(models), n, channels=setup.sensors.channels,
                                 harmonics=harmonics, window_revs=window_revs, p_fa=p_fa,
                                 shrinkage=shrinkage, identification=identification,
                                 baseline_name=names[0])
    if detector.names != tuple(names):
        raise ParameterError(f'the models {detector.names} are not the bank {names}')
    t_models = time.perf_counter() - t0
    t1 = time.perf_counter()
    if not (isinstance(training_sessions, (int, np.integer))
            and 1 <= training_sessions <= training_runs):
        raise ParameterError(f'training_sessions = {training_sessions!r}: 1..training_runs')
    session_seeds = ([training_seed] if training_sessions == 1 else
                     [batch_seed(training_seed, s) for s in range(int(training_sessions))])
    # the held-out runs of the threshold: as many sessions, seeds of their own (a held-out run
    # flown in a training session would share its flights' speed profiles)
    held_out_seeds = [batch_seed(training_seed, HELD_OUT_STREAM + s)
                      for s in range(int(training_sessions))]

    def healthy(seeds):
        sizes = np.diff(np.linspace(0, int(training_runs), len(seeds) + 1).round().astype(int))
        parts = [fly(None, int(k), s_seed, training_flights) for k, s_seed in zip(sizes, seeds)]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    detector.fit(*healthy(session_seeds), threshold='chi2' if threshold == 'held_out' else threshold)
    if threshold == 'held_out':
        z_held, speed_held = healthy(held_out_seeds)
        keep = complete_runs(z_held, n, window_revs)
        detector.calibrate_threshold(z_held[keep], speed_held[keep])
    t_fit = time.perf_counter() - t1

    true_index = names.index('baseline' if fault is None else fault.name)
    batch, min_runs = min(int(batch), int(runs)), min(int(min_runs), int(runs))
    if not (batch >= 1 and runs >= 1 and tol > 0):
        raise ParameterError(f'need batch >= 1, runs >= 1, tol > 0; got batch={batch}, runs={runs}, '
                             f'tol={tol}')
    n_hyp = len(names)
    counts = np.zeros(n_hyp, dtype=np.int64)
    d2_sum, dist_sum = 0.0, np.zeros(n_hyp)
    seeds, n_flown, n_decided, incomplete, se = [], 0, 0, 0, np.inf
    run_statistics = {'statistic': [], 'nearest': []}
    t2 = time.perf_counter()
    while n_flown < runs:   # montecarlo.monte_carlo_cell's batches and stopping rule
        size = min(batch, int(runs) - n_flown)
        seeds.append(batch_seed(seed, len(seeds)))
        if seeds[-1] in session_seeds + held_out_seeds:
            raise ParameterError(f'the cell seed {seed} flies a training seed ({seeds[-1]})')
        z, speed = fly(fault, size, seeds[-1])
        keep = complete_runs(z, n, window_revs)
        incomplete += int(np.count_nonzero(~keep))
        dec = detector.decide(z[keep], speed[keep])
        counts += np.bincount(dec.identified, minlength=n_hyp)
        # per run the detection statistic and the nearest signature (equal-p_FA comparisons)
        run_statistics['statistic'] += dec.d2.tolist()
        run_statistics['nearest'] += (1 + np.argmin(dec.distances[:, 1:], axis=1)).tolist()
        d2_sum += float(dec.d2.sum())
        dist_sum += dec.distances.sum(axis=0)
        n_flown += size
        n_decided += int(np.count_nonzero(keep))
        se = agresti_coull_se(int(counts.max()), max(n_decided, 1))
        if n_flown >= min_runs and se <= tol:
            break
    total = time.perf_counter() - t2
    if n_decided == 0:
        raise ParameterError('no complete run to decide')
    damaged = np.arange(n_hyp) != 0
    detected_fraction = float(counts[damaged].sum() / n_decided)
    is_baseline = true_index == 0
    summary = detector.summary()
    summary.update({'training_seed': training_seed, 'training_sessions': int(training_sessions),
                    'training_session_seeds': session_seeds,
                    'held_out_seeds': held_out_seeds if threshold == 'held_out' else None,
                    'regressors': [SPEED_REGRESSOR] if speed_regressor else [],
                    'mean_d2': d2_sum / n_decided,
                    'mean_distance': (dist_sum / n_decided).tolist()})
    return {
        'detector': 'classical', 'names': list(names), 'true_index': true_index,
        'baseline_index': 0, 'n_runs': n_decided, 'identified_counts': counts.tolist(),
        'confusion_row': (counts / n_decided).tolist(),
        'p_fa': detected_fraction if is_baseline else None,
        'p_d': None if is_baseline else detected_fraction,
        'p_i': None if is_baseline else float(counts[true_index] / n_decided),
        'identification_prob': float(counts.max() / n_decided), 'std_error': float(se),
        'converged': bool(se <= tol), 'seeds': seeds, 'incomplete_runs': incomplete,
        'sensors': setup.sensors.label, 'noise': setup.sensors.noise, 'level': setup.level,
        'true': 'baseline' if fault is None else fault.label(),
        'truth_fidelity': fidelity.label, 'aircraft': int(aircraft), 'revs_per_run': revs,
        'identified_model': names[int(np.argmax(counts))],
        'classical': summary, 'run_statistics': run_statistics,
        'timing_s': {'models': t_models, 'fit': t_fit, 'truth': timing['truth_s'],
                     'detector_and_decisions': t_fit + total - timing['truth_s'],
                     'cell_total': t_fit + total},
    }
