"""Single runs and Monte-Carlo cells of the articulated rotor (study cases 1, 3, 4).

A cell is one (sensor set, noise, bank damage level, true fault) combination: the truth
(hums_truth.rigid.truth, nonlinear, fresh seeds per batch) is flown for all runs of a batch as
arrays and the bank filters the batch at once (montecarlo.monte_carlo_cell).
"""
from __future__ import annotations

import time

import numpy as np

from hums_mmae.core.bank_setup import BankSetup, true_fault
from hums_mmae.core.decisions import fitness_per_revolution, single_run_decision
from hums_mmae.core.montecarlo import monte_carlo_cell
from hums_sensors import SensorSet
from hums_truth.acquisition import DEFAULT_RUN_REVS, check_run_revs
from hums_truth.rigid.truth import simulate_truth


def sensor_set(names, noise: float | None) -> SensorSet:
    """Sensor set with one noise sigma for the tip group (the study variable); others nominal."""
    sensors = SensorSet.from_names(names)
    if noise is None:
        return sensors
    if 'tip' not in sensors.names and len(sensors.names) == 1:
        return SensorSet.from_names(sensors.names, {sensors.names[0]: noise})
    return SensorSet.from_names(sensors.names, {'tip': noise} if 'tip' in sensors.names else {})


def single_run(setup: BankSetup, fault_name: str, level=None, severity=None, seed=0, blade=0,
               scatter=0.0, truth='ideal', aircraft=0, revs=DEFAULT_RUN_REVS) -> dict:
    """One single run of `revs` revolutions: truth, bank, per-revolution fitness and the
    verdict (E10, E11 over the last revolution)."""
    from hums_truth.fidelity import truth_spec
    revs = check_run_revs(revs)
    params = setup.params()
    fidelity = truth_spec(truth, setup.params_path)
    if severity is None and setup.severities is not None and fault_name not in (None, 'none'):
        severity = setup.severities[fault_name]
    fault = true_fault(fault_name, level if level is not None else setup.level, severity, blade)
    bank = setup.bank()
    rec = simulate_truth(params, fault, setup.sensors, n_runs=1, n_revs=revs,
                         samples_per_rev=setup.samples_per_rev, seed=seed, scatter=scatter,
                         fidelity=fidelity, aircraft=aircraft)
    bank.reset(1)
    hist = bank.run(rec.z, u=setup.inputs_from_record(rec, params))
    q = fitness_per_revolution(hist.prob, setup.samples_per_rev)[0]
    decision = single_run_decision(hist.prob, setup.samples_per_rev, revolution=revs)
    names = setup.names
    true_name = 'baseline' if fault is None else fault.name
    identified = names[int(decision.identified[0])]
    return {
        'names': list(names), 'true': true_name,
        'true_label': 'baseline' if fault is None else fault.label(),
        'identified': identified, 'detected': bool(decision.detected[0]),
        'correct': identified == true_name,
        'fitness_per_revolution': q.tolist(),
        'rejected_samples': int((hist.rejected != 0).sum()),
        'time_s': rec.t_s.tolist(), 'prob': hist.prob[0].tolist(),
        'truth_fidelity': fidelity.label, 'aircraft': int(aircraft),
        'calibration': setup.calibration_path, 'revs_per_run': revs,
    }


def plot_single_run(result: dict, path, setup: BankSetup) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    prob = np.asarray(result['prob'])
    n = setup.samples_per_rev
    revs = np.arange(prob.shape[0]) / n
    fig, (ax, axq) = plt.subplots(2, 1, figsize=(10.5, 6.5), sharex=True,
                                  gridspec_kw={'height_ratios': [3, 1.4]})
    for j, name in enumerate(result['names']):
        ax.plot(revs, prob[:, j], lw=1.4, label=name)
    n_revs = len(result['fitness_per_revolution'])
    for r in range(1, n_revs):
        ax.axvline(r, color='0.6', lw=0.7, ls=':')
    ax.axvspan(n_revs - 1, n_revs, color='0.9', zorder=0, label='inspection interval $t_d$')
    ax.set_ylabel('hypothesis probability $p_j$')
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    verdict = 'DAMAGE' if result['detected'] else 'no damage'
    noise = ', '.join(f'{k} {v:g}' for k, v in setup.sensors.noise.items())
    ax.set_title(f"Single run, {setup.sensors.label} sensors (noise sigma {noise}), truth: "
                 f"{result['true_label']}\nverdict: {verdict}, identified {result['identified']}",
                 fontsize=10)
    q = np.asarray(result['fitness_per_revolution'])
    width = 0.8 / q.shape[1]
    for j, name in enumerate(result['names']):
        axq.bar(np.arange(q.shape[0]) + 0.1 + (j + 0.5) * width, q[:, j], width, label=name)
    axq.set_ylabel('fitness $q_j$: mean probability per rev')
    axq.set_xlabel('rotor revolutions (tacho-aligned)')
    axq.set_ylim(0, 1)
    for ax_ in (ax, axq):
        ax_.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study_cell(setup: BankSetup, fault_name: str, *, runs=150, seed=0, batch=50, tol=0.03,
               min_runs=50, severity=None, scatter=0.0, truth='ideal', aircraft=0,
               flights=None, revs=DEFAULT_RUN_REVS, onset=None) -> dict:
    """Monte-Carlo cell (docs/method.md section 5) with timing of its parts.

    onset: a hums_truth rigid/onset.FaultOnset: the fault starts during each run (issue 32);
    the verdict is still the last revolution's decision.

    revs: the single run's length in revolutions (default the paper's 5); the verdict is the
    decision of its last revolution (E10, E11).

    truth: the truth's fidelity (hums_truth.fidelity.truth_spec: ideal, realistic or effect
    names, or a Fidelity), aircraft: the as-built aircraft's seed. flights: a
    hums_truth.flights.FlightCache shared with the other cells flying the same truth runs (the
    same seed and truth): each batch is integrated once for all of them."""
    from hums_truth.fidelity import Fidelity, truth_spec
    revs = check_run_revs(revs)
    params = setup.params()
    fidelity = truth if isinstance(truth, Fidelity) else truth_spec(truth, setup.params_path)
    fault = true_fault(fault_name, setup.level if severity is None else None, severity)
    from hums_mmae.study.regime_cell import needs_regimes, regime_study_cell
    cal_set = setup.calibration_set(params) if setup.regime is None else None
    if needs_regimes(cal_set):   # a baseline per flight regime: each run its regime's bank
        if onset is not None:
            raise ValueError('a fault onset in a cell of flight regimes is not built')
        return regime_study_cell(setup, cal_set, fault, fidelity, params, runs=runs, seed=seed,
                                 batch=batch, tol=tol, min_runs=min_runs, scatter=scatter,
                                 aircraft=aircraft, flights=flights, revs=revs,
                                 simulate_truth=simulate_truth)
    t0 = time.perf_counter()
    bank = setup.bank()
    t_models = time.perf_counter() - t0
    timing = {'truth_s': 0.0}

    def simulate(n_runs, batch_seed):
        t = time.perf_counter()
        rec = simulate_truth(params, fault, setup.sensors, n_runs=n_runs, n_revs=revs,
                             samples_per_rev=setup.samples_per_rev, seed=batch_seed, scatter=scatter,
                             fidelity=fidelity, aircraft=aircraft, flights=flights,
                             onset=onset)
        timing['truth_s'] += time.perf_counter() - t
        if setup.known_inputs == 'none':
            return rec.z
        if setup.warm_start_revs:     # E30: the filters start from the pre-run speed's response
            return (rec.z, setup.inputs_from_record(rec, params),
                    setup.history_from_record(rec, params))
        return rec.z, setup.inputs_from_record(rec, params)

    names = setup.names
    true_index = names.index('baseline' if fault is None else fault.name)
    t1 = time.perf_counter()
    evidence = setup.evidence_decision(setup.calibration(params))    # E31 or E37, None: E11
    innovations = setup.decision == 'innovation_tsa'   # E37 averages the baseline's innovations
    e31_counts = np.zeros(len(setup.names), dtype=np.int64)
    run_statistics = {'statistic': [], 'nearest': []}   # E37's per run: equal-p_FA comparisons
    if evidence is None:
        decide = None
    elif innovations:
        def decide(hist):   # and E31's decision of the same runs, paired (its statistics in E37's)
            used = hist.rejected == 0
            e31_counts[:] += np.bincount(evidence.evidence.decide(hist.log_lik, used),
                                         minlength=len(e31_counts))
            innovations_0 = hist.norm_residual[:, :, 0, :]   # the baseline filter's
            stats = evidence.statistics(innovations_0, hist.phase, used)
            run_statistics['statistic'] += [None if not np.isfinite(t) else float(t)
                                            for t in stats[0]]
            run_statistics['nearest'] += [int(j) for j in stats[1]]
            return evidence.decide(hist.log_lik, innovations_0, hist.phase, used, stats)
    else:
        def decide(hist):
            return evidence.decide(hist.log_lik, hist.rejected == 0)
    cell = monte_carlo_cell(simulate, bank, true_index, 0, max_runs=runs, batch=min(batch, runs),
                            n_revs=revs, samples_per_rev=setup.samples_per_rev, tol=tol,
                            min_runs=min(min_runs, runs), seed=seed, decide=decide,
                            store_residuals=innovations)
    total = time.perf_counter() - t1
    out = cell.to_dict()
    from hums_mmae.study.regime_cell import cell_settings
    out.update(cell_settings(setup, fault, fidelity, aircraft, revs))
    if onset is not None:
        out['onset'] = onset.as_dict()
    if innovations:
        out['e31_identified_counts'] = e31_counts.tolist()
        spread = evidence.realized_p_fa_interval()   # E48: the calibration's own p_FA spread
        out['innovation_decision'] = {'threshold': evidence.threshold,
                                      'separability': evidence.separability.tolist(),
                                      'shrinkage': evidence.shrinkage,
                                      'calibration_runs': evidence.calibration_runs,
                                      'realized_p_fa_90': None if spread is None else list(spread)}
        out['run_statistics'] = run_statistics
    out.update({
        'identified_model': names[int(np.argmax(cell.identified_counts))],
        'timing_s': {'models': t_models, 'truth': timing['truth_s'],
                     'bank_and_decisions': total - timing['truth_s'], 'cell_total': total},
    })
    return out
