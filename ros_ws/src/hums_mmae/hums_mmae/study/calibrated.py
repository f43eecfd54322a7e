"""Study case 9 (`hums study calibrated`, issue 14): the calibrated baseline on the realistic truth.

The case-3 bank with the tip response (sigma 1e-3), hub loads and accelerometers, realistic
truth (every effect of docs/rotor.md, truth fidelity) on several aircraft. Per sensor set and
aircraft, p_FA (undamaged truth), p_D and p_I (the four case-3 faults) of:
- `ideal`: the ideal truth, uncalibrated: the matched-model reference;
- `uncalibrated`: the realistic truth, nominal bank (= case 8);
- `K=k`: calibrated on k = 1, 3, 10, 30 healthy runs of the same aircraft;
- `fleet`: calibrated on another aircraft (30 runs), flown on this one;
- `drift`: aircraft 0 calibrated with the lag dampers at -15 degC, flown at +15 degC (30 runs,
  +-5 degC per run at both: the -0.7 %/degC damper law gives a +-21 % damping change).
The calibration runs use their own seed stream (CALIBRATION_SEED + aircraft), never the cells'.
Calibrations are cached as files under <cache>/calibrations, cell results as JSON under
<cache>/case9 (a repeated study costs nothing; `runs` is part of every key).
"""
from __future__ import annotations

import copy
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.core.calibration import DEFAULT_HARMONICS
from hums_mmae.study.case_names import CASE9_AIRCRAFT, CASE9_K, CASE9_RUNS, CASE9_SENSORS
from hums_truth.cache import cache_dir
from hums_truth.rigid.faults import CASE3_SEVERITY
from hums_truth.rigid.hypotheses import _source_hash

CASE9_VERSION = 2     # 2: the realistic truth's runs drawn per aircraft (fidelity.aircraft_run_seed)
CALIBRATION_RULE = 4   # in the keys of calibrations and calibrated cells (2: the noise fit keeps
                       # Q nominal when no Q scale whitens the innovations; 3: runs beyond the
                       # outlier threshold are kept when they are a population, not rare:
                       # core/calibration.MAX_OUTLIER_FRACTION; 4: the gust and noise searches
                       # take at most core/calibration.NOISE_FIT_RUNS of the runs)
TRUTHS = ('none', 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture')
CALIBRATION_SEED = 90_000        # + aircraft: the calibration flights' noise
DRIFT_CAL_C, DRIFT_FLY_C, DRIFT_SPREAD_C = -15.0, 15.0, 5.0
WITHIN_IDEAL = 0.05              # "come within 0.05 of the ideal" (issue 14)


def _setup(sensors: str, calibration_path=None):
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.rigid import sensor_set
    return BankSetup(sensor_set(sensors, None), level=None, severities=CASE3_SEVERITY,
                     calibration_path=calibration_path)


def fidelity(model: str, damper_offset_c: float | None = None):
    """The truth: 'ideal' or 'realistic', optionally with the damper temperature offset."""
    from hums_truth.fidelity import truth_spec
    fid = truth_spec(model)
    if damper_offset_c is not None:
        mags = copy.deepcopy(fid.magnitudes)
        mags['damper_temperature'].update(offset_c=float(damper_offset_c),
                                          temperature_range_c=DRIFT_SPREAD_C)
        fid = type(fid)(mags, fid.enabled)
    return fid


def _key(*parts) -> str:
    text = json.dumps([CASE9_VERSION, _source_hash(), *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def calibration_file(sensors: str, aircraft: int, k: int, damper_offset_c=None) -> Path:
    """The calibration of `sensors` made from k healthy realistic runs of `aircraft` (cached)."""
    from hums_mmae.tools.calibrate import calibrate_runs, simulated_runs
    path = cache_dir() / 'calibrations'
    path.mkdir(parents=True, exist_ok=True)
    path = path / (f'{_key("cal", sensors, aircraft, k, damper_offset_c, DEFAULT_HARMONICS, CALIBRATION_RULE)}'
                   '.json')
    if path.exists():
        return path
    setup = _setup(sensors)
    z, prov = simulated_runs(setup, fidelity('realistic', damper_offset_c), aircraft, k,
                             CALIBRATION_SEED + aircraft)
    calibrate_runs(setup, z, prov, DEFAULT_HARMONICS).save(path)
    return path


def conditions(aircraft=CASE9_AIRCRAFT, ks=CASE9_K) -> list:
    """(label, flown aircraft, truth model, fly damper offset, calibration (aircraft, k, offset)
    or None) of every column of the case, in the order a partial run fills them."""
    out = []
    for ac in aircraft:
        out.append(('ideal', ac, 'ideal', None, None))
        out.append(('uncalibrated', ac, 'realistic', None, None))
        for k in ks:
            out.append((f'K={k}', ac, 'realistic', None, (ac, k, None)))
    if len(aircraft) >= 2:
        for ac in aircraft:
            other = aircraft[(aircraft.index(ac) + 1) % len(aircraft)]
            out.append((f'fleet (calibrated on aircraft {other})', ac, 'realistic', None,
                        (other, max(ks), None)))
    ac = aircraft[0]
    out.append(('drift: calibrated and flown at -15 degC', ac, 'realistic', DRIFT_CAL_C,
                (ac, max(ks), DRIFT_CAL_C)))
    out.append(('drift: calibrated at -15, flown at +15 degC', ac, 'realistic', DRIFT_FLY_C,
                (ac, max(ks), DRIFT_CAL_C)))
    return out


def cell_path(sensors, condition, truth, runs=CASE9_RUNS, seed=0) -> Path:
    """Where the result of a case-9 cell is cached."""
    _, ac, model, fly_offset, cal = condition
    cdir = cache_dir() / 'case9'
    cdir.mkdir(parents=True, exist_ok=True)
    if cal is not None:
        cal = (*cal, CALIBRATION_RULE)
    return cdir / f"{_key('cell', sensors, ac, model, fly_offset, cal, truth, runs, seed)}.json"


def run_cell(sensors, condition, truth, runs=CASE9_RUNS, seed=0) -> dict:
    """One case-9 cell (cached): the condition's bank on `runs` runs of the true case."""
    from hums_mmae.study.rigid import study_cell
    label, ac, model, fly_offset, cal = condition
    path = cell_path(sensors, condition, truth, runs, seed)
    key = path.stem
    if path.exists():
        return json.loads(path.read_text())
    t0 = time.perf_counter()
    cal_path = None if cal is None else str(calibration_file(sensors, *cal))
    t_cal = time.perf_counter() - t0
    setup = _setup(sensors, cal_path)
    severity = None if truth == 'none' else CASE3_SEVERITY[truth]
    cell_seed = int(key[:8], 16) % (2 ** 31)
    result = study_cell(setup, truth, runs=runs, seed=cell_seed, severity=severity,
                        min_runs=runs, truth=fidelity(model, fly_offset), aircraft=ac)
    result.update({'condition': label, 'calibration_aircraft': None if cal is None else cal[0],
                   'calibration_runs': None if cal is None else cal[1],
                   'calibration_time_s': t_cal, 'runs_per_cell': runs})
    if cal_path:
        from hums_mmae.core.calibration import Calibration
        result['calibration_summary'] = Calibration.load(cal_path).summary()
    path.write_text(json.dumps(result, default=float))
    return result


def case9(out_dir, sensors=CASE9_SENSORS, aircraft=CASE9_AIRCRAFT, ks=CASE9_K, runs=CASE9_RUNS,
          budget_s: float | None = None, log=print) -> dict:
    """Every cell the budget allows (in the order of `conditions`; cached cells always), the
    table, the figure."""
    t0 = time.perf_counter()
    rows, missing = [], []
    for s in sensors:
        for cond in conditions(aircraft, ks):
            for truth in TRUTHS:
                if budget_s is not None and time.perf_counter() - t0 > budget_s \
                        and not cell_path(s, cond, truth, runs).exists():   # cached: free
                    missing.append((s, cond[0], cond[1], truth))
                    continue
                r = run_cell(s, cond, truth, runs)
                rows.append({'sensors': s, 'condition': cond[0], 'aircraft': cond[1],
                             'truth': truth, 'n_runs': r['n_runs'], 'p_fa': r['p_fa'],
                             'p_d': r['p_d'], 'p_i': r['p_i'],
                             'calibration_runs': r.get('calibration_runs'),
                             'noise_scales': None if 'calibration_summary' not in r else [
                                 r['calibration_summary']['process_noise_scale'],
                                 r['calibration_summary']['measurement_noise_scale']]})
                log(f"case 9: {s} {cond[0]} aircraft {cond[1]} {truth}: p_fa {r['p_fa']} "
                    f"p_d {r['p_d']} p_i {r['p_i']}")
    ks = tuple(sorted(ks))   # cells run in the order given; tables and figure ascending
    summary = {'runs_per_cell': runs, 'rows': rows, 'missing': missing,
               'table': table(rows), 'runs_to_ideal': runs_to_ideal(rows, ks)}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary['figure'] = str(figure(summary, out / 'case9_calibration.png', ks))
    (out / 'case9.json').write_text(json.dumps(summary, indent=1, default=float))
    summary['timing_s'] = time.perf_counter() - t0
    return summary


def table(rows) -> dict:
    """sensors -> condition -> aircraft -> {p_fa, p_d (mean of the faults), p_i per fault}."""
    out: dict = {}
    for r in rows:
        cell = out.setdefault(r['sensors'], {}).setdefault(r['condition'], {}).setdefault(
            str(r['aircraft']), {'p_i': {}, 'p_d': {}})
        if r['truth'] == 'none':
            cell['p_fa'] = r['p_fa']
        else:
            cell['p_i'][r['truth']] = r['p_i']
            cell['p_d'][r['truth']] = r['p_d']
        cell['n_runs'] = r['n_runs']
    return out


def _mean_pi(cell):
    v = [x for x in cell.get('p_i', {}).values() if x is not None]
    return float(np.mean(v)) if len(v) == len(TRUTHS) - 1 else None


def runs_to_ideal(rows, ks=CASE9_K) -> dict:
    """sensors -> aircraft -> the smallest K whose p_FA and mean p_I are within 0.05 of the
    ideal's (or None: not within reach at the K run)."""
    t = table(rows)
    out: dict = {}
    for s, conds in t.items():
        for ac, ideal in conds.get('ideal', {}).items():
            res = {'ideal_p_fa': ideal.get('p_fa'), 'ideal_mean_p_i': _mean_pi(ideal), 'K': None,
                   'per_K': {}}
            for k in ks:
                c = conds.get(f'K={k}', {}).get(ac)
                if c is None or c.get('p_fa') is None or _mean_pi(c) is None \
                        or res['ideal_p_fa'] is None or res['ideal_mean_p_i'] is None:
                    continue
                d_fa, d_pi = c['p_fa'] - res['ideal_p_fa'], res['ideal_mean_p_i'] - _mean_pi(c)
                res['per_K'][k] = {'p_fa': c['p_fa'], 'mean_p_i': _mean_pi(c),
                                   'p_fa_excess': d_fa, 'p_i_shortfall': d_pi}
                if res['K'] is None and d_fa <= WITHIN_IDEAL and d_pi <= WITHIN_IDEAL:
                    res['K'] = k
            out.setdefault(s, {})[ac] = res
    return out


def figure(summary, path, ks=CASE9_K) -> Path:
    """Per sensor set (a row): p_FA and mean p_I vs K (calibrated, one colour per aircraft), with
    the ideal (dashed) and uncalibrated (dotted) levels; at K = max the fleet cell (square, the
    calibration of another aircraft) and the damper-drift pair of aircraft 0 (triangles: up
    calibrated and flown at -15 degC, down flown at +15 degC)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    t = summary['table']
    rows = [s for s in CASE9_SENSORS if s in t] + sorted(set(t) - set(CASE9_SENSORS))
    fig, axes = plt.subplots(max(len(rows), 1), 2, figsize=(11, 2.9 * max(len(rows), 1) + 0.8),
                             sharex=True, squeeze=False)
    k_max = max(ks)
    for row, s in enumerate(rows):
        conds = t[s]
        aircraft = sorted(conds.get('ideal', {}), key=int)
        for col, get in ((0, lambda c: c.get('p_fa')), (1, _mean_pi)):
            ax = axes[row, col]
            for ac in aircraft:
                color = f'C{int(ac) % 10}'
                pts = [(k, get(conds[f'K={k}'][ac])) for k in ks
                       if ac in conds.get(f'K={k}', {}) and get(conds[f'K={k}'][ac]) is not None]
                if pts:
                    ax.plot(*zip(*pts), 'o-', color=color)
                for name, ls in (('ideal', '--'), ('uncalibrated', ':')):
                    c = conds.get(name, {}).get(ac)
                    if c is not None and get(c) is not None:
                        ax.axhline(get(c), color=color, ls=ls, lw=1.2)
                for label, c in conds.items():
                    if label.startswith('fleet') and ac in c and get(c[ac]) is not None:
                        ax.plot(k_max * 1.15, get(c[ac]), 's', color=color, mfc='none', ms=8)
            for label, c in conds.items():
                for a, cell in c.items():
                    if label.startswith('drift') and get(cell) is not None:
                        marker = '^' if 'and flown' in label else 'v'
                        ax.plot(k_max * 1.3, get(cell), marker, color=f'C{int(a) % 10}', ms=8)
            ax.set_xscale('log')
            ax.set_xlim(min(ks) / 1.5, k_max * 1.6)   # also when no calibrated cell ran yet
            ax.set_xticks(ks, [str(k) for k in ks])
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
            ax.set_title(f'{s}: ' + ('false-alarm probability $p_{FA}$ (undamaged truth)'
                                     if col == 0 else
                                     'identification probability $p_I$, mean of the 4 faults'),
                         fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel(f'healthy calibration runs K (fleet, drift: K = {k_max})')
    n_ac = max((len(t[s].get('ideal', {})) for s in rows), default=0)
    handles = [Line2D([], [], color=f'C{a}', marker='o', label=f'aircraft {a}: calibrated')
               for a in range(n_ac)]
    handles += [Line2D([], [], color='k', ls='--', label='ideal truth (matched model)'),
                Line2D([], [], color='k', ls=':', label='realistic, uncalibrated'),
                Line2D([], [], color='k', marker='s', mfc='none', ls='',
                       label='fleet: calibrated on another aircraft'),
                Line2D([], [], color='k', marker='^', ls='',
                       label='aircraft 0, dampers at -15 degC in calibration and flight'),
                Line2D([], [], color='k', marker='v', ls='',
                       label='aircraft 0, calibrated at -15, flown at +15 degC')]
    fig.legend(handles=handles, loc='lower center', ncol=4, fontsize=7.5, frameon=False)
    fig.suptitle(f"Case 9: calibrated baseline on the realistic truth, case-3 bank "
                 f"({summary['runs_per_cell']} runs per cell)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
