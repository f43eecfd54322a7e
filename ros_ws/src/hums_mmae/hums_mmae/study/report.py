"""The study report: one Markdown page embedding the figures, with the tables and the settings."""
from __future__ import annotations

from pathlib import Path

from hums_truth.rigid.faults import CASE3_SEVERITY


def _rate(v):
    return '-' if v is None else f'{v:.2f}'


def _table_md(rows: dict) -> list[str]:
    names = list(next(iter(rows.values()))['identified_counts'])
    lines = ['| truth | runs | ' + ' | '.join(f'id. {n}' for n in names) + ' | p_FA | p_D | p_I |',
             '|---' * (len(names) + 5) + '|']
    for truth, r in rows.items():
        counts = ' | '.join(str(r['identified_counts'][n]) for n in names)
        lines.append(f"| {truth} | {r['runs']} | {counts} | {_rate(r['p_fa'])} | {_rate(r['p_d'])} "
                     f"| {_rate(r['p_i'])} |")
    return lines


def write_report(summary: dict, out: Path) -> Path:
    s = summary['settings']
    lines = ['# HUMS MMAE study report', '',
             'Every number below was computed by `hums study all` with the settings listed; '
             'rerun that command to reproduce it (results are cached per cell).', '',
             '## Settings', '',
             f"- Monte Carlo: at most {s['runs']} runs per cell, stop when the Agresti-Coull "
             f"standard error of the identification probability is <= {s['tol']} after at least "
             f"{s['min_runs']} runs; study seed {s['seed']} (each cell derives its own seed from its "
             'settings).',
             f"- {s['samples_per_rev']} samples per revolution, single run = 5 revolutions, verdict "
             f"on the 5th (E10, E11); probability floor p_min = {s['p_min']} (E9).",
             '- Filters: each hypothesis linearized about its own trim, exact ZOH discretization, '
             "process noise Q = the truth's held-load intensity (scale 1) unless stated.",
             f"- Tip noise levels [m, rad]: {', '.join(f'{v:g}' for v in s['noise_levels'])}; hub "
             'loads 1 kN / 1 kN m; accelerometers 0.007 g.',
             '- Case 3/4/7 damage: ' + ', '.join(f'{k} {v:g}' for k, v in CASE3_SEVERITY.items())
             + ' (fractions; pitch bearing: damping multiplier).',
             f"- Cells: {summary['cells']['total']} ({summary['cells']['cached']} from cache); "
             f"time {summary['timing_s']['total']:.0f} s.", '']
    for fig in summary['figures']:
        lines += [f"![{fig['path']}]({fig['path']})", '', f"*{fig['caption']}*", '']
    cases = summary['cases']
    for key, title in (('3_hub_table', 'Case 3: hub loads, Monte-Carlo identification'),
                       ('4_accel_table', 'Case 4: fuselage accelerometers, Monte-Carlo identification')):
        if key in cases:
            lines += [f'## {title}', ''] + _table_md(cases[key]) + ['']
    if '2_statistical_experiment' in cases:
        lines += ['## Case 2: runs needed (lag damper -50 %)', '']
        for noise, e in cases['2_statistical_experiment']['lag_damper'].items():
            lines.append(f"- sigma {noise}: single-run p_FA {e['p_fa']:.3f}, p_D {e['p_d']:.3f} -> "
                         f"{e['message']}")
        lines.append('')
    if '7_robustness' in cases:
        lines += ['## Case 7: robustness to blade-to-blade scatter', '',
                  'The truth gets +-20 % scatter of every blade parameter a fault can change, per '
                  'blade and run; the filters know nothing of it, with their process noise nominal '
                  'or raised (Q x 9). Compare each table with the nominal one above it.', '']
        for sensors, variants in cases['7_robustness'].items():
            for name, rows in variants.items():
                lines += [f'### {sensors}: {name}', ''] + _table_md(rows) + ['']
    if '5_elastic_crack' in cases:
        lines += ['## Case 5: elastic blade crack location (hub loads)', '']
        crack = cases['5_elastic_crack']
        lines += ['Filters: undamaged and cracks at x/R = 0.15, 0.35, 0.55, 0.75; a true crack counts '
                  'as identified (p_I) when the bank names the nearest filter location.', '',
                  '| true crack x/R | runs | identified most | share | p_FA | p_D | p_I |',
                  '|---|---|---|---|---|---|---|']
        for truth, r in crack.items():
            lines.append(f"| {truth} | {r['runs']} | {r['identified']} | "
                         f"{r['identified_probability']:.2f} | {_rate(r['p_fa'])} | {_rate(r['p_d'])} | "
                         f"{_rate(r['p_i'])} |")
        lines.append('')
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path
