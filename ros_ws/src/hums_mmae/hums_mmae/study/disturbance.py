"""Study case 10 (`hums study disturbance`, issue 27 item 7): the banks in the acquisition
environments, beside the classical HUMS detector.

The case-3 bank (docs/method.md 7.1, section 8) on the realistic truth of fresh aircraft
(case_names.CASE10_AIRCRAFT) in each acquisition environment (hums_truth.fidelity.ENVIRONMENTS:
calm air, light turbulence at 1000 ft and at 100 ft), with single runs of 5 and 50 revolutions
(the verdict: E10, E11 over the run's last revolution). Columns, per sensor set:
- `ideal`: the bank on the ideal truth (its own model): the matched-model reference, the same
  in every environment;
- `calibrated`: today's bank (input-blind), calibrated on CALIBRATION_RUNS healthy runs of the
  same aircraft in the same environment, of the same length (case_names says why that many;
  `hums calibrate --simulate`:
  y*_j,cal = y_cal + (y*_j - y*_0), Q/R scales that whiten its innovations; docs/calibration.md);
- `disturbance_aware`: disturbance_aware_setup's bank, calibrated the same way;
- `disturbance_aware_e31`: the same bank started from its forced response to the measured rotor
  speed before the run (E30, core/warm_start.py) and deciding by its run evidence thresholded
  at the design p_FA 0.05 learnt from the same calibration runs (E31, core/decisions.py);
- `disturbance_aware_e37`: the same bank (and start) detecting on the time-synchronous average
  of its baseline filter's innovations (E36) at the design p_FA 0.05, its threshold the
  calibration runs' leave-one-out quantile, the detected run named by E31's ratios (E37,
  core/innovation_decision.py);
- `tacho_aware_e37`: the same decision on the innovations of the same bank without the gust's
  shaping states (E16's known inputs and E30 kept): the TSA and C_s take the gust instead, and
  the filters no longer take up part of the faults' periodic signatures with gust states;
- `classical`: the classical detector (docs/method.md 5.1) trained on the same healthy runs;
- `recommended` (derived, RECOMMENDED): on each sensor set the row of the E37 column chosen for
  it, read by the goals and the classical comparison as a bank of its own.
Every column of an aircraft, environment and length flies the same truth runs (common random
numbers: CellSpec.truth_seed), so the columns' differences are paired. Rows: p_FA (undamaged
truth), p_I per case-3 fault and the smallest p_D over the faults; each the mean over the
aircraft with two errors: the runs' binomial standard error of that mean and the standard
error over the aircraft (their spread / sqrt(A)), which also carries the aircraft-to-aircraft
variation (issue 27: the noise seed alone moved a calibrated hub cell's p_FA by 0.17-0.20).
Beside them, `bound`: the separability of the cell, what the sensors allow. d'_j =
sqrt(s_j^T C^-1 s_j) of each fault (core/classical.py: the features are harmonics 0-2 of each
channel over the run, C their healthy covariance learnt from the same calibration runs, with
the rotor speed regressed out), and what an equal-prior minimum-error decision on those
features can reach at best: a healthy run is taken for fault j with probability at least
Phi(-d'_j / 2) whatever the other faults (a pair's error is a lower bound of the J-way one),
so p_FA >= max_j Phi(-d'_j / 2) and p_I_j <= Phi(d'_j / 2). A threshold detector (the classical
one) trades p_FA for p_D instead and can sit below the bound's p_FA with a smaller p_D.
Its d' are of the classical features (the raw synchronous averages): a detector on other
features, the filters' innovations of E36 with the gust states' model of the disturbance, can
exceed it (measured on the tip sensors in turbulence, docs/method.md case 10).
The columns whose cells keep their runs' statistics (the classical detector, E37) are also read
at an equal p_FA (EQUAL_P_FA: each threshold set on its own healthy test runs, the rows
'equal ...'): the two statistics compared at one operating point.
Cells are study cells (study/cells.py: cached by their settings, run on Dask by
study/runner.py); the calibrations are cached beside them (cells.cell_calibration).
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.study.bank_variants import disturbance_aware_setup  # noqa: F401 - defined there
from hums_mmae.study.case_names import (
    CASE10_AIRCRAFT,
    CASE10_CALIBRATION_RUNS,
    CASE10_COLUMNS,
    CASE10_ENVIRONMENTS,
    CASE10_REVS,
    CASE10_RUNS,
    CASE10_SENSORS,
)
from hums_mmae.study.cells import CellSpec
from hums_truth.rigid.faults import CASE3_SEVERITY

FAULTS = tuple(CASE3_SEVERITY)
TRUTHS = ('none',) + FAULTS
CALIBRATION_RUNS = CASE10_CALIBRATION_RUNS   # K healthy runs (case_names says why 100)
COLUMNS = {
    'ideal': 'ideal bank, ideal truth',
    'calibrated': "today's bank, calibrated",
    'disturbance_aware': 'disturbance-aware bank, calibrated',
    # the same with the warm start (E30) and the evidence decision (E31), bank_variants
    'disturbance_aware_e31': 'disturbance-aware bank + warm start (E30) + evidence decision (E31), calibrated',
    # the same bank deciding by E36/E37 (core/innovation_decision.py)
    'disturbance_aware_e37': 'disturbance-aware bank + E30 + innovation-average decision (E36, E37), calibrated',
    'tacho_aware_e37': 'tacho-aware bank without gust states + E30 + E36, E37, calibrated',
    'classical': 'classical detector',
}
# E37's columns need K >= 1 / p_FA - 1 = 19 calibration runs (its threshold is the calibration
# runs' leave-one-out quantile)
E37_COLUMNS = ('disturbance_aware_e37', 'tacho_aware_e37')
E37_MIN_CALIBRATION_RUNS = 19
# the grid's default (case_names.CASE10_COLUMNS: E31's column asked for by name)
DEFAULT_COLUMNS = CASE10_COLUMNS
METRICS = ('p_fa',) + tuple(f'p_i {f}' for f in FAULTS) + ('smallest p_d',)
# the bound column (module docstring): computed from the classical cells' d', not a cell
BOUND_COLUMN = ('bound', "separability bound (d', equal priors)")
SEPARABILITY_METRICS = tuple(f"d' {f}" for f in FAULTS)
# Detectors at an equal p_FA: a column whose cells keep each run's detection statistic and
# nearest signature (the classical detector's d^2, E37's max_j T_j) is also read with its
# threshold set on the cell's own healthy test runs, so that at most EQUAL_P_FA of them are
# detected: the detectors then compare at one operating point, each statistic's separability
# apart from how well its own threshold was learnt (an oracle threshold: not a deployable rule)
EQUAL_P_FA = 0.05
EQUAL_P_FA_METRICS = ('equal p_fa',) + tuple(f'equal p_i {f}' for f in FAULTS) + \
    ('equal mean p_i',)


# The goals case 10 is held to (issue 27; docs/method.md section 8, case 10). A p_FA goal is met
# when the mean over the aircraft is at most its limit, a p_I goal when it is at least; a goal
# over several sensor sets (the "on hub or accel") is met when one of them meets it.
PAPER_REVS, LONG_REVS = CASE10_REVS         # 5 (the paper's single run) and 50 revolutions
CLASSICAL_MARGIN = 0.05   # "on no cell worse than the classical detector by more than 0.05"


@dataclasses.dataclass(frozen=True)
class Goal:
    """One goal of a case-10 row: `metric` (a METRICS name) of (environment, revs) against
    `limit`, on any of `sensors`."""
    environment: str
    revs: int
    metric: str
    limit: float
    sensors: tuple

    def met(self, value: float) -> bool:
        # p_FA at most the limit, p_I at least; 1e-9: a rate printed at the limit meets it
        if self.metric == 'p_fa':
            return value <= self.limit + 1e-9
        return value >= self.limit - 1e-9


GOALS = (
    Goal('calm', PAPER_REVS, 'p_fa', 0.25, ('hub',)),
    Goal('calm', PAPER_REVS, 'p_fa', 0.05, ('accel',)),
    Goal('calm', PAPER_REVS, 'p_i pitch_link', 0.95, ('hub', 'accel')),
    Goal('calm', PAPER_REVS, 'p_i moisture', 0.95, ('hub', 'accel')),
    Goal('calm', PAPER_REVS, 'p_i lag_damper', 0.90, ('hub', 'accel')),
    Goal('light_1000ft', LONG_REVS, 'p_fa', 0.25, ('hub',)),
    Goal('light_1000ft', LONG_REVS, 'p_fa', 0.05, ('accel',)),
    Goal('light_100ft', LONG_REVS, 'p_fa', 0.40, ('hub',)),
    Goal('light_100ft', LONG_REVS, 'p_fa', 0.18, ('accel',)),
    Goal('light_100ft', LONG_REVS, 'p_i pitch_link', 0.93, ('hub', 'accel')),
    Goal('light_100ft', LONG_REVS, 'p_i lag_damper', 0.93, ('hub', 'accel')),
)
REFERENCE_COLUMNS = ('ideal', 'classical', BOUND_COLUMN[0])   # not the bank under test

# The bank case 10 recommends on each sensor set, chosen on aircraft 553-555 before 568-570 and
# 573-575 were flown (docs/method.md case 10, item 10): E37 on the disturbance-aware bank, and
# on the accelerometers without the gust's shaping states, which there take up the faults'
# periodic signatures (E36's d' of the pitch bearing 2.3 with them, 4.9 without, at 100 ft).
# The report reads it as a column of its own (the row of the chosen column on each sensor set)
# and checks the goals and the classical comparison on it (docs/method.md case 10 has the
# `hums calibrate` / `hums fly` options of each).
RECOMMENDED = {'tip': 'disturbance_aware_e37', 'hub': 'disturbance_aware_e37',
               'accel': 'tacho_aware_e37'}
RECOMMENDED_COLUMN = ('recommended', 'recommended bank per sensor set: E37, without the gust '
                                     'states on the accelerometers')


def _row_metric(table: dict, sensors: str, env: str, revs, column: str, metric: str):
    """The mean over the aircraft of one entry of the table, None where it was not run."""
    stats = (table.get(sensors, {}).get(env, {}).get(str(revs), {}).get(column) or {}).get(metric)
    return None if stats is None else float(stats['mean'])


def goal_checks(table: dict, columns) -> list[dict]:
    """Every goal of GOALS whose row was run: per column (the banks under test, the classical
    detector and the bound beside them) the value on each of its sensor sets and whether it
    meets the goal. The bound is the equal-prior point of the classical features (module
    docstring): a bound short of a goal says those features' separability is, not that no
    detector can reach it (E37 exceeded it on the tip sensors)."""
    banks = [c for c in columns if c not in REFERENCE_COLUMNS]
    out = []
    for goal in GOALS:
        entry = {'goal': dataclasses.asdict(goal), 'columns': {}}
        for column in banks + ['classical', BOUND_COLUMN[0]]:
            values = {s: v for s in goal.sensors
                      if (v := _row_metric(table, s, goal.environment, goal.revs, column,
                                           goal.metric)) is not None}
            if values:
                entry['columns'][column] = {'values': values,
                                            'met': any(goal.met(v) for v in values.values())}
        if any(c in entry['columns'] for c in banks):
            out.append(entry)
    return out


def classical_comparison(table: dict, columns, margin: float = CLASSICAL_MARGIN) -> list[dict]:
    """Each bank column against the classical detector on every row run with both: p_FA and the
    mean p_I over the faults at their own learnt thresholds, and the mean p_I at an equal p_FA
    where both keep their runs' statistics (EQUAL_P_FA). `worse`: behind by more than `margin`
    in p_FA or in mean p_I at the learnt thresholds (the goal's reading); `worse_at_equal_p_fa`:
    behind by more than `margin` in mean p_I at the equal p_FA (None where not read), which
    tells a worse statistic from a threshold at another operating point (a detector whose
    threshold lets no healthy run through is 'ahead' in p_FA while it names few faults).
    `cause` of a row that is worse: 'operating point' when it is not behind at the equal p_FA
    (the two thresholds sit at different p_FA, the statistic is not the weaker), 'statistic'
    when it is behind there too, None where that was not read or the row is not worse."""
    banks = [c for c in columns if c not in REFERENCE_COLUMNS]
    out = []
    for sensors, envs in table.items():
        for env, by_revs in envs.items():
            for revs, by_column in by_revs.items():
                if not by_column.get('classical'):
                    continue

                def rates(column):
                    p_fa = _row_metric(table, sensors, env, revs, column, 'p_fa')
                    p_i = [_row_metric(table, sensors, env, revs, column, f'p_i {f}')
                           for f in FAULTS]
                    mean_p_i = None if any(v is None for v in p_i) else float(np.mean(p_i))
                    equal = _row_metric(table, sensors, env, revs, column, 'equal mean p_i')
                    return p_fa, mean_p_i, equal

                c_fa, c_pi, c_equal = rates('classical')
                for column in banks:
                    if not by_column.get(column):
                        continue
                    b_fa, b_pi, b_equal = rates(column)
                    if None in (b_fa, b_pi, c_fa, c_pi):
                        continue
                    worse = bool(b_fa - c_fa > margin + 1e-9 or c_pi - b_pi > margin + 1e-9)
                    equal_worse = None if None in (b_equal, c_equal) \
                        else bool(c_equal - b_equal > margin + 1e-9)
                    cause = None if not worse or equal_worse is None \
                        else 'statistic' if equal_worse else 'operating point'
                    out.append({'sensors': sensors, 'environment': env, 'revs': int(revs),
                                'column': column, 'p_fa': b_fa, 'classical_p_fa': c_fa,
                                'mean_p_i': b_pi, 'classical_mean_p_i': c_pi,
                                'equal_mean_p_i': b_equal, 'classical_equal_mean_p_i': c_equal,
                                'worse': worse, 'worse_at_equal_p_fa': equal_worse,
                                'cause': cause})
    return out


def separability_bound(d_prime: dict) -> dict:
    """{metric: value} of the bound column from {fault: d'} (module docstring)."""
    from scipy.stats import norm
    out = {f"d' {f}": float(d) for f, d in d_prime.items()}
    out['p_fa'] = float(max(norm.cdf(-d / 2.0) for d in d_prime.values()))
    out.update({f'p_i {f}': float(norm.cdf(d / 2.0)) for f, d in d_prime.items()})
    return out


@dataclasses.dataclass(frozen=True)
class Grid:
    """The part of case 10 to run (the defaults: the whole case)."""
    sensors: tuple = CASE10_SENSORS
    environments: tuple = CASE10_ENVIRONMENTS
    revs: tuple = CASE10_REVS
    aircraft: tuple = CASE10_AIRCRAFT
    runs: int = CASE10_RUNS
    seed: int = 0
    columns: tuple = DEFAULT_COLUMNS
    calibration_runs: int = CALIBRATION_RUNS   # K of the calibrations and the classical training

    def __post_init__(self):
        from hums_truth.acquisition import check_run_revs
        from hums_truth.fidelity import ENVIRONMENTS
        bad = [s for s in self.sensors if s not in CASE10_SENSORS]
        if bad or not self.sensors:
            raise ValueError(f'sensors {list(self.sensors)}: from {", ".join(CASE10_SENSORS)}')
        bad = [e for e in self.environments if e not in ENVIRONMENTS]
        if bad or not self.environments:
            raise ValueError(f'environments {list(self.environments)}: from {", ".join(ENVIRONMENTS)}')
        for r in self.revs:
            check_run_revs(r, 'revs')
        if not self.revs or not self.aircraft:
            raise ValueError('at least one run length and one aircraft')
        if not (isinstance(self.runs, int) and self.runs >= 1):
            raise ValueError(f'runs = {self.runs!r}: runs per cell, >= 1')
        if not (isinstance(self.calibration_runs, int) and self.calibration_runs >= 3):
            raise ValueError(f'calibration_runs = {self.calibration_runs!r}: >= 3 healthy runs')
        bad = [c for c in self.columns if c not in COLUMNS]
        if bad or not self.columns:
            raise ValueError(f'columns {list(self.columns)}: from {", ".join(COLUMNS)}')
        e37 = [c for c in self.columns if c in E37_COLUMNS]
        if e37 and self.calibration_runs < E37_MIN_CALIBRATION_RUNS:
            raise ValueError(f'column {e37[0]}: its threshold needs calibration_runs '
                             f'>= {E37_MIN_CALIBRATION_RUNS} (got {self.calibration_runs})')


def column_spec(column: str, sensors: str, environment: str, revs: int, aircraft: int,
                truth: str, runs: int, seed: int = 0,
                calibration_runs: int = CALIBRATION_RUNS) -> CellSpec:
    """The study cell of one column (COLUMNS) for one true case. Every run is kept (min_runs =
    runs): the aircraft's rates are compared at the same number of runs."""
    base = dict(sensors=sensors, severities='case3', level=None, truth=truth, runs=runs,
                min_runs=runs, seed=seed, revs=revs, aircraft=aircraft)
    if column == 'ideal':
        return CellSpec(**base)
    realistic = dict(base, truth_model=environment, calibration_runs=calibration_runs)
    if column == 'calibrated':
        return CellSpec(**realistic)
    if column in ('disturbance_aware', 'disturbance_aware_e31') + E37_COLUMNS:
        return CellSpec(**realistic, bank=column)
    if column == 'classical':
        return CellSpec(**realistic, detector='classical')
    raise ValueError(f'column {column!r}: one of {", ".join(COLUMNS)}')


def grid_specs(grid: Grid) -> dict:
    """(column, sensors, environment, revs, aircraft, truth) -> CellSpec; the ideal column's
    environment is None (its truth has none), one cell shared by every environment's row."""
    specs = {}
    for revs in grid.revs:                   # the 5-revolution cells first: a partial run has them
        for sensors in grid.sensors:
            for aircraft in grid.aircraft:
                for truth in TRUTHS:
                    for column in grid.columns:
                        envs = (None,) if column == 'ideal' else grid.environments
                        for env in envs:
                            specs[(column, sensors, env, revs, aircraft, truth)] = column_spec(
                                column, sensors, env, revs, aircraft, truth, grid.runs, grid.seed,
                                grid.calibration_runs)
    return specs


def _mean_and_errors(values, ns) -> dict | None:
    """Mean over the aircraft of rates p_a (n_a runs each), the runs' binomial standard error of
    that mean, sqrt(sum_a p_a (1 - p_a) / n_a) / A, and the standard error over the aircraft,
    std_a(p_a) / sqrt(A) (None for one aircraft)."""
    pairs = [(float(v), int(n)) for v, n in zip(values, ns) if v is not None]
    if not pairs:
        return None
    p = np.array([v for v, _ in pairs])
    n = np.array([k for _, k in pairs])
    a = len(p)
    return {'mean': float(p.mean()),
            'se_runs': float(np.sqrt(np.sum(p * (1 - p) / np.maximum(n, 1))) / a),
            'se_aircraft': float(p.std(ddof=1) / np.sqrt(a)) if a >= 2 else None,
            'aircraft': a, 'runs': int(n.sum())}


def summarize(results: dict, grid: Grid) -> dict:
    """sensors -> environment -> revs -> column -> metric -> {mean, se_runs, se_aircraft,
    per_aircraft} (METRICS: p_fa, p_i per fault, the smallest p_d over the faults)."""
    out: dict = {}
    for sensors in grid.sensors:
        for env in grid.environments:
            for revs in grid.revs:
                row = out.setdefault(sensors, {}).setdefault(env, {}).setdefault(str(revs), {})
                for column in grid.columns:
                    cell_env = None if column == 'ideal' else env
                    per: dict = {m: {} for m in METRICS}
                    ns: dict = {m: {} for m in METRICS}
                    for ac in grid.aircraft:
                        got = {t: results.get((column, sensors, cell_env, revs, ac, t)) for t in TRUTHS}
                        if got['none'] is not None:
                            per['p_fa'][ac], ns['p_fa'][ac] = got['none']['p_fa'], got['none']['n_runs']
                        for f in FAULTS:
                            if got[f] is not None:
                                per[f'p_i {f}'][ac], ns[f'p_i {f}'][ac] = got[f]['p_i'], got[f]['n_runs']
                        damaged = [got[f] for f in FAULTS if got[f] is not None]
                        if len(damaged) == len(FAULTS):
                            worst = min(damaged, key=lambda r: r['p_d'])
                            per['smallest p_d'][ac] = worst['p_d']
                            ns['smallest p_d'][ac] = worst['n_runs']
                    equal = {ac: equal_p_fa_point(
                        {t: results.get((column, sensors, cell_env, revs, ac, t)) for t in TRUTHS})
                        for ac in grid.aircraft}
                    for ac, point in equal.items():
                        for m, (v, n) in (point or {}).items():
                            per.setdefault(m, {})[ac], ns.setdefault(m, {})[ac] = v, n
                    metrics = {}
                    for m in per:
                        stats = _mean_and_errors(list(per[m].values()), list(ns[m].values()))
                        if stats is not None:
                            stats['per_aircraft'] = {str(a): v for a, v in per[m].items()}
                        metrics[m] = stats
                    row[column] = metrics
                if 'classical' in grid.columns:
                    row[BOUND_COLUMN[0]] = _bound_metrics(results, sensors, env, revs, grid)
    return out


def add_recommended(table: dict) -> dict:
    """{sensors: RECOMMENDED's column} of the sensor sets whose recommended column the table has;
    on each of their rows that column's entries also appear as RECOMMENDED_COLUMN's (the same
    objects: a derived column, never a cell of its own)."""
    chosen = {}
    for sensors, envs in table.items():
        column = RECOMMENDED.get(sensors)
        for by_revs in envs.values():
            for row in by_revs.values():
                if row.get(column) is not None:
                    row[RECOMMENDED_COLUMN[0]] = row[column]
                    chosen[sensors] = column
    return chosen


def equal_p_fa_point(cells: dict, p_fa: float = EQUAL_P_FA) -> dict | None:
    """{metric: (value, runs)} of EQUAL_P_FA_METRICS for one aircraft's cells of a column
    ({true case: cell result}), None unless each keeps its runs' statistics. The threshold is
    the healthy runs' statistic ranked floor(p_fa n) + 1 from the top: at most p_fa n of them
    lie above it; a run whose statistic is missing (None: E37's average without every phase)
    is never detected. p_I of fault j: its runs above the threshold whose nearest signature is
    j's."""
    if any(c is None or 'run_statistics' not in c for c in cells.values()):
        return None

    def stats(cell):
        r = cell['run_statistics']
        t = np.array([-np.inf if v is None else v for v in r['statistic']], dtype=float)
        return t, np.asarray(r['nearest'], dtype=int)

    healthy, _ = stats(cells['none'])
    n = healthy.size
    if n == 0:
        return None
    threshold = np.sort(healthy)[::-1][min(int(np.floor(p_fa * n)), n - 1)]
    out = {'equal p_fa': (float(np.mean(healthy > threshold)), n)}
    for f in FAULTS:
        t, nearest = stats(cells[f])
        true_index = cells[f]['names'].index(f)
        out[f'equal p_i {f}'] = (float(np.mean((t > threshold) & (nearest == true_index))), t.size)
    out['equal mean p_i'] = (float(np.mean([out[f'equal p_i {f}'][0] for f in FAULTS])),
                             sum(out[f'equal p_i {f}'][1] for f in FAULTS))
    return out


def _bound_metrics(results, sensors, env, revs, grid) -> dict:
    """The bound column of a row: per aircraft from the d' of its classical cell's fit (every
    fault's cell is fitted on the same healthy runs: the undamaged one's is taken)."""
    per: dict = {}
    for ac in grid.aircraft:
        r = results.get(('classical', sensors, env, revs, ac, 'none'))
        d_prime = ((r or {}).get('classical') or {}).get('separability')
        if d_prime:
            per[ac] = separability_bound(d_prime)
    metrics = {}
    for m in METRICS + SEPARABILITY_METRICS:
        values = [v[m] for v in per.values() if m in v]
        if not values:
            if not per:   # no classical cell run: every rate 'not run'
                metrics[m] = None
            continue      # else a rate the bound does not have (the smallest p_D): '-'
        a = len(values)
        metrics[m] = {'mean': float(np.mean(values)), 'se_runs': None,
                      'se_aircraft': float(np.std(values, ddof=1) / np.sqrt(a)) if a >= 2 else None,
                      'aircraft': a, 'runs': None,
                      'per_aircraft': {str(ac): v[m] for ac, v in per.items() if m in v}}
    return metrics


def cell_timing(results: dict) -> dict:
    """Mean seconds per cell (the cell's own run, its calibration apart) by run length and
    column, over the cells run now (not those read from the cache)."""
    times: dict = {}
    for (column, _, _, revs, _, _), r in results.items():
        if r is None or r.get('cached'):
            continue
        t = r.get('timing_s', {})
        times.setdefault(str(revs), {}).setdefault(column, []).append(
            (t.get('cell_total', 0.0) + t.get('models', 0.0), r.get('calibration_time_s', 0.0)))
    return {revs: {c: {'cells': len(v), 'cell_s': float(np.mean([a for a, _ in v])),
                       'calibration_s': float(np.sum([b for _, b in v]))}
                   for c, v in cols.items()} for revs, cols in times.items()}


def disturbance_study(out_dir, grid: Grid | None = None, scheduler=None, log=print) -> dict:
    """Run (or read back) every cell of the grid, then the table: out/case10.json, case10.md."""
    from hums_mmae.study.report import case10_md
    from hums_mmae.study.runner import run_cells
    grid = grid or Grid()
    t0 = time.perf_counter()
    specs = grid_specs(grid)
    keys = list(specs)
    log(f'case 10: {len(keys)} cells ({grid.runs} runs each)')
    results = dict(zip(keys, run_cells([specs[k] for k in keys], scheduler)))
    summary = {'grid': dataclasses.asdict(grid), 'calibration_runs': grid.calibration_runs,
               'columns': {**{c: COLUMNS[c] for c in grid.columns},
                           **(dict([BOUND_COLUMN]) if 'classical' in grid.columns else {})},
               'table': summarize(results, grid), 'cell_timing_s': cell_timing(results),
               'cells': {'total': len(keys),
                         'cached': sum(1 for r in results.values() if r.get('cached'))}}
    checked = tuple(grid.columns)
    chosen = add_recommended(summary['table'])
    if chosen:   # a derived column: the goals and the comparison read it too
        summary['recommended'] = {'label': RECOMMENDED_COLUMN[1], 'columns': chosen}
        checked += (RECOMMENDED_COLUMN[0],)
    summary['goals'] = goal_checks(summary['table'], checked)
    summary['classical_comparison'] = classical_comparison(summary['table'], checked)
    summary['classical_margin'] = CLASSICAL_MARGIN
    e37 = [c for c in grid.columns if c in E37_COLUMNS]
    if e37:   # E48: one aircraft's p_FA about E37's design
        from hums_mmae.core.innovation_decision import realized_pfa_interval
        from hums_mmae.study.bank_variants import BANK_VARIANTS
        design = BANK_VARIANTS[e37[0]]['design_p_fa']
        summary['e37_realized_p_fa_90'] = {
            'design_p_fa': design,
            'interval': list(realized_pfa_interval(grid.calibration_runs, design))}
    summary['timing_s'] = time.perf_counter() - t0
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'case10.json').write_text(json.dumps(summary, indent=1, default=float))
    (out / 'case10.md').write_text('\n'.join(case10_md(summary)) + '\n')
    summary['report'] = str(out / 'case10.md')
    return summary
