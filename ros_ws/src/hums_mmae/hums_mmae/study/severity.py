"""`hums study severity` (issue 31 item 2): the severity estimate's bias, rms error and 90 %
interval coverage per fault and sensor set, at three true severities per fault, on the ideal
and the realistic truth (docs/method.md 4.2, E21-E23).

Per cell (sensor set, fault, true change c0 = factor x the case-3 bank's change, truth):
- the bank: on the ideal truth the case-3 bank itself (its own model); on the realistic truth
  the demo's bank, disturbance-aware (study/disturbance.py) and calibrated on 30 healthy runs of
  the same aircraft (study/cells.cell_calibration, the case-10 rule);
- the severity sub-bank of the true fault over the grid 0 .. 2 x the bank's change (core/
  severity.py, 9 points: the three true changes lie on it) runs on every run, whatever the
  identification; the 5-hypothesis bank's identification is counted beside (p_I), since the
  node estimates the identified fault's severity only;
- the truth of a run: c0 on the ideal truth; on the realistic truth c0 times the run's own
  severity spread (1 + 0.25 U(-1, 1), hums_truth realistic.run_fault_changes: the same draws
  the truth flew), the change the blade had in that run.
Bias and rms are in the fault's physical unit (percent, or the factor), coverage the fraction of
runs whose interval holds the run's true change, with its binomial standard error.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.core import severity as sv
from hums_truth.acquisition import DEFAULT_RUN_REVS
from hums_truth.rigid.faults import CASE3_SEVERITY

FAULTS = tuple(CASE3_SEVERITY)
FACTORS = (0.5, 1.0, 1.5)         # below, at and above the bank's change
SENSORS = ('hub', 'accel')
TRUTHS = ('ideal', 'realistic')
AIRCRAFT = 1                      # the demo's aircraft
CALIBRATION_RUNS = 30
BATCH = 25


def true_change(fault_name: str, factor: float) -> float:
    """factor x the case-3 bank's change; a reduction that would reach sv.REDUCE_MAX (the lag
    damper's 68 % x 1.5) is taken halfway between the bank's change and REDUCE_MAX instead."""
    ref = sv.case3_references()[fault_name]
    c = float(factor * ref)
    if sv.kind(fault_name) == 'reduce' and c >= sv.REDUCE_MAX:
        c = 0.5 * (ref + sv.REDUCE_MAX)
    return c


def cell_setup(sensors: str, truth: str, aircraft: int = AIRCRAFT,
               calibration_runs: int = CALIBRATION_RUNS):
    """The cell's BankSetup (module docstring), calibrated for a realistic truth."""
    from hums_mmae.study.cells import CellSpec, cell_calibration
    if truth == 'ideal':
        return CellSpec(sensors=sensors, severities='case3', level=None).bank_setup()
    spec = CellSpec(sensors=sensors, severities='case3', level=None, truth_model=truth,
                    aircraft=aircraft, bank='disturbance_aware', calibration_runs=calibration_runs)
    setup = spec.bank_setup()
    return dataclasses.replace(setup, calibration_path=str(cell_calibration(spec, setup)))


def severity_cell(setup, estimator: sv.SeverityEstimator, fault_name: str, factor: float,
                  truth: str, *, aircraft: int = AIRCRAFT, runs: int = 50, seed: int = 0,
                  bank=None) -> dict:
    """One cell (module docstring); bank: the 5-hypothesis bank for p_I (built if None)."""
    from hums_mmae.core.decisions import single_run_decision
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.realistic import run_fault_changes
    from hums_truth.rigid.truth import simulate_truth
    t0 = time.perf_counter()
    params = setup.params()
    fidelity = truth_spec(truth, setup.params_path)
    ref = sv.case3_references()[fault_name]
    c0 = true_change(fault_name, factor)
    grid = np.asarray(estimator.grids[fault_name])
    near = np.abs(grid - c0) <= 1e-9 * ref
    if near.any():     # the grid point itself (its trim is the sub-bank's, already cached)
        c0 = float(grid[np.argmax(near)])
    fault = sv.fault_of_change(fault_name, c0)
    bank = setup.bank() if bank is None else bank
    names = setup.names
    true_c, est, identified = [], [], []
    t_truth = t_filter = 0.0
    cell_seed = int(np.random.SeedSequence([seed, FAULTS.index(fault_name), int(factor * 1000),
                                            TRUTHS.index(truth) if truth in TRUTHS else 9]
                                           ).generate_state(1)[0])
    done = 0
    while done < runs:
        n = min(BATCH, runs - done)
        t = time.perf_counter()
        rec = simulate_truth(params, fault, setup.sensors, n_runs=n, n_revs=DEFAULT_RUN_REVS,
                             samples_per_rev=setup.samples_per_rev, seed=cell_seed,
                             first_run=done, fidelity=fidelity, aircraft=aircraft)
        t_truth += time.perf_counter() - t
        t = time.perf_counter()
        u = setup.inputs_from_record(rec, params)
        if fidelity.ideal:
            true_c.extend([c0] * n)
        else:
            true_c.extend(run_fault_changes(fault, fidelity, aircraft, cell_seed, done, n).tolist())
        est.extend(estimator.estimate(fault_name, rec.z, u))
        bank.reset(n)
        hist = bank.run(rec.z, u=u, store_residuals=False)
        decision = single_run_decision(hist.prob, setup.samples_per_rev, revolution=5)
        identified.extend(names[int(i)] for i in decision.identified)
        t_filter += time.perf_counter() - t
        done += n
    return summarise(fault_name, np.asarray(true_c), est, identified, {
        'sensors': setup.sensors.label, 'truth': truth, 'aircraft': aircraft if truth != 'ideal'
        else None, 'factor': factor, 'true_change': c0,
        'true_value': sv.physical(fault_name, c0), 'grid': list(estimator.grids[fault_name]),
        'timing_s': {'truth': t_truth, 'filters': t_filter,
                     'total': time.perf_counter() - t0}})


def summarise(fault_name: str, true_c, estimates, identified, extra: dict) -> dict:
    """Bias, rms error (physical units), the interval's coverage with its standard error."""
    true_c = np.asarray(true_c, dtype=float)
    c = np.array([e.change for e in estimates])
    lo = np.array([e.low for e in estimates])
    hi = np.array([e.high for e in estimates])
    scale = 100.0 if sv.quantity(fault_name)['unit'] == '%' else 1.0   # physical() is affine
    inside = (lo <= true_c) & (true_c <= hi)
    n = len(c)
    cov = float(inside.mean())
    return {
        'fault': fault_name, **sv.quantity(fault_name), **extra, 'runs': n,
        'bias': float(scale * np.mean(c - true_c)),
        'rms_error': float(scale * np.sqrt(np.mean((c - true_c) ** 2))),
        'sd_of_estimate': float(scale * np.std(c)),
        'coverage': cov, 'coverage_se': float(np.sqrt(max(cov * (1 - cov), 0.25 / n) / n)),
        'below_interval': float(np.mean(true_c < lo)), 'above_interval': float(np.mean(true_c > hi)),
        'mean_width': float(scale * np.mean(hi - lo)),
        'mean_posterior_sd': float(scale * np.mean([e.sd for e in estimates])),
        'at_grid_top': float(np.mean([e.at_bound for e in estimates])),
        'p_i': float(np.mean([i == fault_name for i in identified])),
        'mean_true_value': float(np.mean(sv.physical(fault_name, true_c))),
        'mean_estimate_value': float(np.mean(sv.physical(fault_name, c))),
    }


def severity_study(sensors=SENSORS, faults=FAULTS, factors=FACTORS, truths=TRUTHS, runs=40,
                   aircraft=AIRCRAFT, seed=0, out=None, log=print) -> dict:
    """Every cell of the grid in turn; JSON-ready summary (and DIR/severity.json, .md)."""
    t0 = time.perf_counter()
    rows = []
    done_rows = {}
    if out is not None:       # cells already in DIR/severity_cells.jsonl of the same runs and seed
        cells_file = Path(out) / 'severity_cells.jsonl'
        if cells_file.exists():
            for line in cells_file.read_text().splitlines():
                r = json.loads(line)
                done_rows[(r['truth'], r['sensors'], r['fault'], r['factor'], r['runs'], seed)] = r
    for truth in truths:
        for s in sensors:
            t = time.perf_counter()
            setup = cell_setup(s, truth, aircraft)
            estimator = sv.SeverityEstimator(setup, sv.case3_references())
            bank = setup.bank()
            log(f'{truth} {s}: bank set up in {time.perf_counter() - t:.1f} s')
            for f in faults:
                for k in factors:
                    hit = done_rows.get((truth, setup.sensors.label, f, k, runs, seed))
                    if hit is not None:
                        rows.append(hit)
                        continue
                    row = severity_cell(setup, estimator, f, k, truth, aircraft=aircraft,
                                        runs=runs, seed=seed, bank=bank)
                    rows.append(row)
                    if out is not None:
                        Path(out).mkdir(parents=True, exist_ok=True)
                        with open(Path(out) / 'severity_cells.jsonl', 'a') as fh:
                            fh.write(json.dumps(row) + '\n')
                    log(f"  {f} x{k}: bias {row['bias']:+.3g} rms {row['rms_error']:.3g} "
                        f"({row['unit']}) coverage {row['coverage']:.2f} +- "
                        f"{row['coverage_se']:.2f}, p_I {row['p_i']:.2f} "
                        f"({row['timing_s']['total']:.1f} s)")
    summary = {'rows': rows, 'runs_per_cell': runs, 'aircraft': aircraft, 'seed': seed,
               'timing_s': time.perf_counter() - t0}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'severity.json').write_text(json.dumps(summary, indent=1))
        (out / 'severity.md').write_text(markdown(summary))
        summary['report'] = str(out / 'severity.md')
    return summary


def markdown(summary: dict) -> str:
    lines = [f"Severity estimate (E21-E23): {summary['runs_per_cell']} runs per cell, realistic "
             f"truth of aircraft {summary['aircraft']}; bias and rms in the fault's unit; "
             'coverage of the 90 % interval +- its standard error', '',
             '| truth | sensors | fault | true | bias | rms | coverage | width | p_I |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in summary['rows']:
        lines.append(f"| {r['truth']} | {r['sensors']} | {r['fault']} ({r['quantity']}) | "
                     f"{r['true_value']:.3g} {r['unit']} | {r['bias']:+.3g} | {r['rms_error']:.3g} "
                     f"| {r['coverage']:.2f} +- {r['coverage_se']:.2f} | {r['mean_width']:.3g} | "
                     f"{r['p_i']:.2f} |")
    return '\n'.join(lines) + '\n'
