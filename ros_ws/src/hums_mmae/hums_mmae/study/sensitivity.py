"""Rotor-model sensitivity tables beside study cases 3 and 4 (issue 15 items 1 and 3).

Each table runs the case-3 bank (hub loads, case 3; accelerometers, case 4) on a variant of the
rotor model, truth and filters alike (a pilot's aircraft is one rotor: the filters are built from
the same parameter file as the truth), side by side with the packaged model:

    pitch damper   rotor.pitch_damper_rate total (the packaged, physical choice: the bearing damper
                   resists the bearing's whole rotation rate, swashplate command + elastic) vs
                   elastic (the pitch-link deflection rate only). True cases: undamaged and the
                   pitch-bearing friction (damping x1.5). Reported: p_I of the friction fault,
                   and how far the baseline and friction hypotheses mix (the share of runs and the
                   mean fitness q, E10, each gives the other).
    airframe hold  the split hold (position and heading loops at fuselage.hold_frequency_position
                   0.1 Hz, attitude at 0.5 Hz) vs the former hold (every loop at 0.5 Hz, whose
                   yaw damping damped the collective lag mode). True cases: undamaged and the lag
                   damper at -68 %. Reported: p_FA, p_D, p_I and the baseline / lag-damper mixing.

A variant is a list of (section, key, value) edits of data/articulated.yaml; its edited copy is
written once under <HUMS_CACHE_DIR>/params/ (named by a hash of the edits), so the cell cache,
the model cache and the truth all key on the edited parameters.
"""
from __future__ import annotations

import json
from pathlib import Path

from hums_mmae.study.bank_variants import rotor_params_path  # noqa: F401 - defined there

SENSORS = ('hub', 'accel')
CASE_OF_SENSORS = {'hub': 'case3', 'accel': 'case4'}
PITCH_DAMPER_VARIANTS = {'total': (), 'elastic': (('rotor', 'pitch_damper_rate', 'elastic'),)}
HOLD_VARIANTS = {'split': (), 'former': (('fuselage', 'hold_frequency_position', 0.5),)}
HOLD_LABELS = {'split': 'split hold: position/heading 0.1 Hz, attitude 0.5 Hz',
               'former': 'former hold: every loop 0.5 Hz'}
PITCH_DAMPER_TRUTHS = ('none', 'pitch_bearing')
HOLD_TRUTHS = ('none', 'lag_damper')


def _specs(s, variants: dict, truths, table: str) -> dict:
    return {(table, sensors, variant, truth): s.spec(sensors=sensors, severities='case3', truth=truth,
                                                     rotor_overrides=overrides)
            for sensors in SENSORS for variant, overrides in variants.items() for truth in truths}


def pitch_damper_specs(s) -> dict:
    """Cells of the pitch-damper table; key ('pitch_damper', sensors, rate, truth)."""
    return _specs(s, PITCH_DAMPER_VARIANTS, PITCH_DAMPER_TRUTHS, 'pitch_damper')


def hold_specs(s) -> dict:
    """Cells of the airframe-hold table; key ('hold', sensors, hold, truth)."""
    return _specs(s, HOLD_VARIANTS, HOLD_TRUTHS, 'hold')


def _share(result: dict, name: str) -> float:
    return result['identified_counts'][result['names'].index(name)] / result['n_runs']


def _fitness(result: dict, name: str) -> float:
    return float(result['mean_q'][result['names'].index(name)])


def _mixing_table(results: dict, table: str, variants, fault: str) -> dict:
    """sensors -> variant -> {runs, p_FA, p_D, p_I, the baseline's and the fault's share of runs
    and mean fitness in the undamaged and the faulty cell}; a variant not run is left out."""
    out = {}
    for sensors in SENSORS:
        rows = {}
        for variant in variants:
            none = results.get((table, sensors, variant, 'none'))
            faulty = results.get((table, sensors, variant, fault))
            if none is None or faulty is None:
                continue
            rows[variant] = {
                'runs': [none['n_runs'], faulty['n_runs']],
                'p_fa': none['p_fa'], 'p_d': faulty['p_d'], 'p_i': faulty['p_i'],
                'undamaged_as_fault': _share(none, fault),
                'fault_as_baseline': _share(faulty, 'baseline'),
                'q_undamaged': {'baseline': _fitness(none, 'baseline'), fault: _fitness(none, fault)},
                'q_fault': {'baseline': _fitness(faulty, 'baseline'), fault: _fitness(faulty, fault)},
            }
        if rows:
            out[sensors] = rows
    return out


def pitch_damper_table(results: dict) -> dict:
    return {'fault': 'pitch_bearing', 'variants': list(PITCH_DAMPER_VARIANTS),
            'sensors': _mixing_table(results, 'pitch_damper', PITCH_DAMPER_VARIANTS, 'pitch_bearing')}


def hold_table(results: dict) -> dict:
    return {'fault': 'lag_damper', 'variants': dict(HOLD_LABELS),
            'sensors': _mixing_table(results, 'hold', HOLD_VARIANTS, 'lag_damper')}


def _rate(v):
    return '-' if v is None else f'{v:.2f}'


def table_md(table: dict, variant_title: str, labels: dict | None = None) -> list[str]:
    """Markdown rows of pitch_damper_table / hold_table."""
    fault = table['fault']
    lines = [f'| sensors | {variant_title} | runs | p_FA | p_D | p_I {fault} | undamaged -> {fault} '
             f'| {fault} -> baseline | q baseline / q {fault}, undamaged truth '
             f'| q baseline / q {fault}, {fault} truth |', '|---' * 10 + '|']
    for sensors, rows in table['sensors'].items():
        for variant, r in rows.items():
            qu, qf = r['q_undamaged'], r['q_fault']
            lines.append(
                f"| {sensors} | {(labels or {}).get(variant, variant)} | {r['runs'][0]} / {r['runs'][1]} "
                f"| {_rate(r['p_fa'])} | {_rate(r['p_d'])} | {_rate(r['p_i'])} "
                f"| {r['undamaged_as_fault']:.2f} | {r['fault_as_baseline']:.2f} "
                f"| {qu['baseline']:.2f} / {qu[fault]:.2f} | {qf['baseline']:.2f} / {qf[fault]:.2f} |")
    return lines


def run_sensitivity(settings=None, scheduler: str | None = 'local', tables=('pitch_damper', 'hold'),
                    out: str | Path | None = None) -> dict:
    """Run (or read back from the cell cache) the cells of `tables`; the tables as a dict."""
    from hums_mmae.study.cases import StudySettings
    from hums_mmae.study.runner import run_cells
    s = settings or StudySettings()
    specs = {}
    if 'pitch_damper' in tables:
        specs.update(pitch_damper_specs(s))
    if 'hold' in tables:
        specs.update(hold_specs(s))
    keys = list(specs)
    results = dict(zip(keys, run_cells([specs[k] for k in keys], scheduler)))
    summary = {}
    if 'pitch_damper' in tables:
        summary['pitch_damper'] = pitch_damper_table(results)
    if 'hold' in tables:
        summary['hold'] = hold_table(results)
    summary['timing_s'] = {' '.join(map(str, k)): r['timing_s'] for k, r in results.items()}
    if out is not None:
        Path(out).write_text(json.dumps(summary, indent=1))
    return summary


def main(argv=None) -> int:
    """`python -m hums_mmae.study.sensitivity [pitch_damper] [hold] [--runs N]`: the tables as
    JSON on stdout and as Markdown on stderr (the numbers of docs/rotor.md)."""
    import argparse
    import sys

    from hums_mmae.study.cases import StudySettings
    parser = argparse.ArgumentParser(prog='python -m hums_mmae.study.sensitivity')
    parser.add_argument('tables', nargs='*', default=['pitch_damper', 'hold'],
                        choices=('pitch_damper', 'hold'))
    parser.add_argument('--runs', type=int, default=150, help='maximum runs per cell')
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f'--runs = {args.runs}: a positive number of runs')
    summary = run_sensitivity(StudySettings(runs=args.runs), tables=tuple(args.tables or
                                                                          ('pitch_damper', 'hold')))
    if 'pitch_damper' in summary:
        print('\n'.join(table_md(summary['pitch_damper'], 'pitch damper rate')), file=sys.stderr)
    if 'hold' in summary:
        print('\n'.join(table_md(summary['hold'], 'airframe hold', HOLD_LABELS)), file=sys.stderr)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
