"""`hums study all` and one subcommand per case: cells -> results -> JSON, figures, report."""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from hums_mmae.study import cases as C
from hums_mmae.study import figures as F
from hums_mmae.study.case_names import CASES
from hums_mmae.study.report import write_report
from hums_mmae.study.runner import SideTask, run_cells_and
from hums_mmae.study.sensitivity import pitch_damper_specs, pitch_damper_table
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import CASE3_SEVERITY


def _specs_for(names, s):
    specs = {}
    if {'tip', 'experiment'} & set(names):
        specs.update(C.case1_specs(s))
    if 'hub' in names:     # the headline tables: the ideal and the realistic column
        specs.update(C.case34_specs(s, 'hub', 'case3'))
        specs.update(C.headline_realistic_specs(s, 'hub'))
    if 'accel' in names:
        specs.update(C.case34_specs(s, 'accel', 'case4'))
        specs.update(C.headline_realistic_specs(s, 'accel'))
        specs.update(pitch_damper_specs(s))      # the sensitivity table beside case 4
    if 'crack' in names:
        specs.update(C.case5_specs(s))
        specs.update(C.case5_specs(s, realistic=True))
    if 'realistic' in names:
        specs.update(C.case8_specs(s, s.case8_tiers))
    if 'robustness' in names:
        specs.update(C.case34_specs(s, 'hub', 'case3'))
        specs.update(C.case34_specs(s, 'accel', 'case4'))
        specs.update(C.case7_specs(s))
    return specs


CASE8_MISMATCH_RUNS = 2


def case8_mismatch_of(sensors: str, out, s) -> dict:
    """`hums model mismatch` of every case-8 truth model (aircraft 0) for one case-8 sensor set:
    truth model -> report (its PNG under out/mismatch; cached with the cells)."""
    from hums_mmae.study.mismatch import cached_model_mismatch
    from hums_truth.fidelity import EFFECTS
    return {model: cached_model_mismatch(sensors, model, aircraft=0, runs=CASE8_MISMATCH_RUNS,
                                         out=Path(out) / 'mismatch',
                                         samples_per_rev=s.samples_per_rev)
            for model in ('ideal',) + EFFECTS + ('realistic',)}


def _rigid_signatures(sensors: str, out, samples_per_rev: int) -> dict:
    from hums_truth.rigid.signatures import write_signatures
    return write_signatures(RotorParams.load(), SensorSet.from_names([sensors]), out,
                            samples_per_rev)


def _detectability_map(s) -> dict:
    from hums_mmae.study.detectability import MAP_RUNS, monte_carlo_map
    return monte_carlo_map(runs=min(s.runs, MAP_RUNS), seed=s.seed)   # cells cached


def _side_tasks(names, out, s) -> dict:
    """The study's work that needs no cell result, run among the cells (runner.SideTask)."""
    side = {}
    if 'crack' in names:   # the longest (~35 elastic cells, some trims): first
        side['detectability'] = SideTask(_detectability_map, (s,), first=True)
    if 'hub' in names:
        side['hub_time_histories'] = SideTask(_time_histories, ('hub', s))
    if 'realistic' in names:
        for sensors in C.CASE8_SENSORS:
            side[f'mismatch {sensors}'] = SideTask(case8_mismatch_of, (sensors, out, s))
    if 'signatures' in names:
        for sensors in SIGNATURE_SENSORS:
            side[f'signatures {sensors}'] = SideTask(_rigid_signatures,
                                                     (sensors, out, s.samples_per_rev))
        side['signatures elastic'] = SideTask(_elastic_signatures, (out,))
    return side


SIGNATURE_SENSORS = ('tip', 'hub', 'accel')


def _time_histories(sensors: str, s):
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.rigid import sensor_set, single_run
    setup = BankSetup(sensor_set(sensors, None), level=None, severities=CASE3_SEVERITY,
                      samples_per_rev=s.samples_per_rev, p_min=s.p_min)
    out = {}
    for truth in C.TRUTHS:
        severity = None if truth == 'none' else CASE3_SEVERITY[truth]
        out[truth] = single_run(setup, truth, severity=severity, seed=s.seed)
    return out


def run_study(out_dir, names=tuple(CASES), scheduler=None, settings=None) -> dict:
    s = settings or C.StudySettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    specs = _specs_for(names, s)
    keys = list(specs)
    cells, side = run_cells_and([specs[k] for k in keys], scheduler, _side_tasks(names, out, s))
    results = dict(zip(keys, cells))
    t_cells = time.perf_counter() - t0
    summary = {'settings': dataclasses.asdict(s), 'cases': {}, 'figures': []}
    figures = []
    if 'tip' in names or 'experiment' in names:
        c1 = C.case1_summary(results, s)
        summary['cases']['1_tip_contours'] = c1
        if 'tip' in names:
            figures += F.case1_figures(c1, out)
        if 'experiment' in names:
            c2 = C.case2_summary(results, s)
            summary['cases']['2_statistical_experiment'] = c2
            figures += F.case2_figures(c2, s.levels, s.noise_levels, out)
    for name, case, sensors in (('hub', 'case3', 'hub'), ('accel', 'case4', 'accel')):
        if name in names:
            head = C.headline_table(results, case, sensors)
            summary['cases'][f'{CASES[name]}_{sensors}_table'] = head['ideal']
            summary['cases'][f'{CASES[name]}_{sensors}_table_realistic'] = {
                'aircraft': head['aircraft'], 'rows': head['realistic']}
    if 'accel' in names:
        summary['cases']['4_pitch_damper_sensitivity'] = pitch_damper_table(results)
    if 'hub' in names:
        hist = side['hub_time_histories']
        figures.append(F.time_history_figure(
            hist, 'Case 3: hub loads, single-run hypothesis probabilities per true case',
            out / 'case3_time_histories.png', s.samples_per_rev,
            'One single run per true case with hub-load sensors (1 kN, 1 kN m): how fast and how '
            'clearly the true hypothesis takes over; the grey band is the inspection interval whose '
            'mean probability (E10) gives the verdict. All five runs use the same noise seed, so a '
            'noise outlier shows at the same instant in every panel.'))
        summary['cases']['3_hub_time_histories'] = {
            t: {k: v for k, v in h.items() if k not in ('prob', 'time_s')} for t, h in hist.items()}
    if 'robustness' in names:
        rob = {}
        for sensors, case in (('hub', 'case3'), ('accel', 'case4')):
            rob[sensors] = {'nominal': C.table(results, case, sensors)}
            for q in C.ROBUST_Q_SCALES:
                rob[sensors][f'scatter {C.ROBUST_SCATTER:g}, Q x{q:g}^2'] = C.table(
                    results, 'case7', sensors, C.ROBUST_SCATTER, q)
        summary['cases']['7_robustness'] = rob
    if 'realistic' in names:
        c8 = C.case8_summary(results, s, {sensors: side[f'mismatch {sensors}']
                                          for sensors in C.CASE8_SENSORS})
        summary['cases']['8_realistic_truth'] = c8
        figures.append(F.case8_figure(c8, out / 'case8_realistic_truth.png'))
        figures.append(F.case8_compensation_figure(c8, out / 'case8_compensation.png'))
    if 'crack' in names:
        summary['cases']['5_elastic_crack'] = C.crack_table(results)
        summary['cases']['5_elastic_crack_realistic'] = {
            'truth_model': C.CASE5_REALISTIC, 'aircraft': C.HEADLINE_AIRCRAFT,
            'rows': C.crack_table(results, realistic=True)}
        detect = side['detectability']
        summary['cases']['5_detectability_map'] = detect
        figures.append(F.detectability_map_figure(detect, out / 'detectability_map.png'))
    if 'signatures' in names:
        sig = {}
        for sensors in SIGNATURE_SENSORS:
            rep = side[f'signatures {sensors}']
            sig[sensors] = rep['peak_difference']
            figures.append((Path(rep['figure']), f'Fault signatures with {sensors} sensors: the '
                            'noise-free difference of each trimmed damaged rotor to the baseline over '
                            'one revolution (rows: faults, lines: levels). What the bank must see '
                            'through the noise; see docs/rotor.md for the physics of each.'))
        summary['cases']['6_signatures_peak'] = sig
        elastic = side['signatures elastic']
        if elastic is not None:
            summary['cases']['6_signatures_elastic'] = elastic[0]
            figures.append(elastic[1])
    summary['figures'] = [{'path': str(Path(p).name), 'caption': c} for p, c in figures]
    summary['timing_s'] = {'cells': t_cells, 'total': time.perf_counter() - t0}
    summary['cells'] = {'total': len(specs),
                        'cached': sum(1 for r in results.values() if r.get('cached'))}
    (out / 'study.json').write_text(json.dumps(summary, indent=1, default=_jsonable))
    write_report(summary, out)
    return summary


def _elastic_signatures(out):
    try:
        from hums_mmae.study.elastic import write_elastic_signatures
    except ImportError:
        return None
    rep = write_elastic_signatures(out)
    return rep, (Path(rep['figure']), 'Crack signatures of the elastic hingeless blade (5 % loss of '
                 'EI flap, EI chord and GJ in one element): hub-load difference of each true crack '
                 'location to the undamaged blade over one revolution. The signature is mostly '
                 'torsional (1/rev vertical force, torque, rolling moment) and shrinks almost '
                 'linearly from root to tip, which is why outboard cracks are hard to place.')


def _jsonable(value):
    import numpy as np
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(type(value).__name__)
