"""The study report: one Markdown page embedding the figures, with the tables and the settings."""
from __future__ import annotations

from pathlib import Path

from hums_truth.rigid.faults import CASE3_SEVERITY


def _rate(v):
    return '-' if v is None else f'{v:.2f}'


def _rate_se(v, runs):
    """A rate with its binomial standard error sqrt(p (1 - p) / n)."""
    if v is None:
        return '-'
    return f'{v:.2f} ± {(v * (1.0 - v) / max(runs, 1)) ** 0.5:.2f}'


IDEAL_LABEL = 'ideal truth (matched model)'


def realistic_label(aircraft) -> str:
    return f'realistic truth (aircraft {aircraft})'


def _column(r: dict | None, names) -> list[str]:
    if r is None:
        return ['not run'] + ['-'] * 4
    counts = '/'.join(str(r['identified_counts'][n]) for n in names)
    return [str(r['runs']), _rate_se(r['p_fa'], r['runs']), _rate_se(r['p_d'], r['runs']),
            _rate_se(r['p_i'], r['runs']), counts]


def _headline_md(ideal: dict, realistic: dict) -> list[str]:
    """The case-3/4 table, the ideal and the realistic column side by side (rates ± their
    standard error; identified counts in the order of the bank's hypotheses)."""
    names = list(next(iter(ideal.values()))['identified_counts'])
    real = realistic.get('rows', {})
    label = realistic_label(realistic.get('aircraft', 0))
    head = ['runs', 'p_FA', 'p_D', 'p_I', 'identified']
    lines = [f"Identified counts in the bank's order: {', '.join(names)}. Rates ± standard error.", '',
             '| truth | ' + ' | '.join(f'{IDEAL_LABEL}: {h}' for h in head) + ' | '
             + ' | '.join(f'{label}: {h}' for h in head) + ' |',
             '|---' * (1 + 2 * len(head)) + '|']
    for truth, r in ideal.items():
        lines.append(f'| {truth} | ' + ' | '.join(_column(r, names) + _column(real.get(truth), names))
                     + ' |')
    return lines


def _crack_md(ideal: dict, realistic: dict | None) -> list[str]:
    rows = (realistic or {}).get('rows', {})
    label = realistic_label((realistic or {}).get('aircraft', 0))
    model = (realistic or {}).get('truth_model', 'sensors')
    head = ['runs', 'identified most', 'share', 'p_FA', 'p_D', 'p_I']

    def col(r):
        if r is None:
            return ['not run'] + ['-'] * 5
        n = r['runs']
        return [str(n), r['identified'], f"{r['identified_probability']:.2f}", _rate_se(r['p_fa'], n),
                _rate_se(r['p_d'], n), _rate_se(r['p_i'], n)]
    lines = [f'The {label} column is the elastic truth with its only truth-fidelity effect, '
             f'`{model}` (installed hub-load sensors: scale factor, bias, outliers, sample-time '
             'jitter). The rotor-side effects of the rigid realistic truth (tolerances, damper '
             'temperature, rotor speed, dynamic inflow, turbulence, flight condition, severity '
             'spread) are not modelled on the elastic blade: they need per-blade parameters, an '
             'injected inflow and a varying rotor speed in the elastic rotor (docs/elastic.md).', '',
             '| true crack x/R | ' + ' | '.join(f'{IDEAL_LABEL}: {h}' for h in head) + ' | '
             + ' | '.join(f'{label}: {h}' for h in head) + ' |',
             '|---' * (1 + 2 * len(head)) + '|']
    for truth, r in ideal.items():
        lines.append(f'| {truth} | ' + ' | '.join(col(r) + col(rows.get(truth))) + ' |')
    return lines


def _table_md(rows: dict) -> list[str]:
    names = list(next(iter(rows.values()))['identified_counts'])
    lines = ['| truth | runs | ' + ' | '.join(f'id. {n}' for n in names) + ' | p_FA | p_D | p_I |',
             '|---' * (len(names) + 5) + '|']
    for truth, r in rows.items():
        counts = ' | '.join(str(r['identified_counts'][n]) for n in names)
        lines.append(f"| {truth} | {r['runs']} | {counts} | {_rate(r['p_fa'])} | {_rate(r['p_d'])} "
                     f"| {_rate(r['p_i'])} |")
    return lines


def _case8_md(c8: dict) -> list[str]:
    faults = list(CASE3_SEVERITY)
    lines = ['## Case 8: realistic truth (truth fidelity effects), case-3 bank', '',
             f"Truth models of hums_truth.fidelity (docs/rotor.md); {c8['runs_per_cell']} runs per "
             'cell, so a rate p carries the standard error sqrt(p (1 - p) / n) '
             f"(at most {0.5 / max(c8['runs_per_cell'], 1) ** 0.5:.2f}). Q xk / R xk: the filters' "
             'process / sensor noise sigma scaled by k (covariance x k^2). Model error: '
             'rms(noise-free truth - baseline filter prediction), largest channel, over the noise '
             'sigma (aircraft 0); `-` = not measured.', '']
    for sensors, rows in c8['sensors'].items():
        mm = c8.get('mismatch', {}).get(sensors, {})
        lines += [f'### {sensors}', '',
                  '| truth | aircraft | Q | R | model error / sigma | runs | p_FA | '
                  + ' | '.join(f'{f} p_D / p_I' for f in faults) + ' |',
                  '|---' * (7 + len(faults)) + '|']
        for row in rows.values():
            cells = row['cells']
            err = mm.get(row['truth_model'], {}).get('model_error_over_sigma_max') \
                if row['aircraft'] == 0 else None
            none = cells.get('none', {})
            per_fault = ' | '.join(
                f"{_rate(cells[f]['p_d'])} / {_rate(cells[f]['p_i'])}" if f in cells else '-'
                for f in faults)
            runs = sorted({c['runs'] for c in cells.values()})
            lines.append(f"| {row['truth_model']} | {row['aircraft']} | x{row['q_scale']:g} | "
                         f"x{row['r_scale']:g} | {'-' if err is None else f'{err:.3g}'} | "
                         f"{'/'.join(map(str, runs))} | {_rate(none.get('p_fa'))} | {per_fault} |")
        lines.append('')
        if mm:
            lines += [f'Model error / signature of each fault on that fault\'s strongest {sensors} '
                      'channel (>= 1: the model error alone is as large as the fault):', '',
                      '| truth | model error / sigma | ' + ' | '.join(faults) + ' |',
                      '|---' * (2 + len(faults)) + '|']
            for model, m in mm.items():
                ratios = ' | '.join(f"{m['error_over_signature_on_its_channel'][f]:.2g}" for f in faults)
                lines.append(f"| {model} | {m['model_error_over_sigma_max']:.3g} | {ratios} |")
            sig = next(iter(mm.values()))['signature_over_sigma_max']
            lines += ['', 'Largest signature / sigma: ' + ', '.join(f'{f} {sig[f]:.3g}' for f in faults),
                      '']
    lines += _case8_verdicts(c8)
    if c8['missing']:
        lines += [f"Cells not run ({len(c8['missing'])}): "
                  + '; '.join(' '.join(str(v) for v in k[1:]) for k in c8['missing']), '']
    return lines


def _below(ideal, cell, key) -> bool:
    """cell[key] below ideal[key] by more than two standard errors of the difference."""
    a, b = ideal.get(key), cell.get(key)
    if a is None or b is None:
        return False
    se = (a * (1 - a) / ideal['runs'] + b * (1 - b) / cell['runs']) ** 0.5
    return a - b > 2 * max(se, 1e-9)


def _case8_masked(rows: dict) -> str:
    """The faults an effect hides: their p_D below the ideal truth's by more than two standard
    errors (a false-alarm count does not show them: the faulty rotor looks healthy)."""
    plain = {r['truth_model']: r['cells'] for r in rows.values()
             if r['aircraft'] == 0 and r['q_scale'] == 1.0 and r['r_scale'] == 1.0}
    ideal = plain.get('ideal') or {}
    out = []
    for model, cells in plain.items():
        if model == 'ideal':
            continue
        hidden = [f"{fault} {ideal[fault]['p_d']:.2f} -> {cell['p_d']:.2f}"
                  for fault, cell in cells.items()
                  if fault != 'none' and cell is not None and ideal.get(fault) is not None
                  and _below(ideal[fault], cell, 'p_d')]
        if hidden:
            out.append(f"{model}: {', '.join(hidden)}")
    return '; '.join(out) or 'none'


def _case8_verdicts(c8: dict) -> list[str]:
    """Which effect breaks which sensor set: its p_FA above the ideal truth's by more than two
    standard errors (of the difference), with its model error against noise and signatures;
    and which faults it masks (their p_D below the ideal's by as much)."""
    lines = ['### Which effects break which sensor set', '']
    for sensors, rows in c8['sensors'].items():
        plain = {r['truth_model']: r['cells'].get('none') for r in rows.values()
                 if r['aircraft'] == 0 and r['q_scale'] == 1.0 and r['r_scale'] == 1.0}
        ideal = plain.get('ideal')
        if ideal is None or ideal['p_fa'] is None:
            continue
        mm = c8.get('mismatch', {}).get(sensors, {})
        broken, kept = [], []
        for model, cell in plain.items():
            if model == 'ideal' or cell is None or cell['p_fa'] is None:
                continue
            se = (ideal['p_fa'] * (1 - ideal['p_fa']) / ideal['runs']
                  + cell['p_fa'] * (1 - cell['p_fa']) / cell['runs']) ** 0.5
            m = mm.get(model)
            ratios = [v for v in (m or {}).get('error_over_signature_on_its_channel', {}).values()
                      if v is not None]
            why = '' if m is None else f", model error {m['model_error_over_sigma_max']:.2g} sigma"
            if ratios:
                why += f', {min(ratios):.2g}-{max(ratios):.2g} x the fault signatures on their channels'
            text = f"{model} (p_FA {cell['p_fa']:.2f}{why})"
            (broken if cell['p_fa'] - ideal['p_fa'] > 2 * max(se, 1e-9) else kept).append(text)
        lines.append(f"- **{sensors}** (ideal p_FA {ideal['p_fa']:.2f}): broken by "
                     f"{'; '.join(broken) or 'none'}. Within two standard errors of the ideal: "
                     f"{'; '.join(kept) or 'none'}. Faults masked (p_D below the ideal's by more "
                     f"than two standard errors): {_case8_masked(rows)}.")
    return lines + ['']


def _detectability_md(detect: dict) -> list[str]:
    ladder = ', '.join(f'{a:g}' for a in detect['depth_ratios'])
    lines = ['## Case 5 beside: crack detectability map (physical crack a/h)', '',
             f"Smallest a/h of the ladder {ladder} localised (p_I >= 0.9) and detected (p_D >= 0.9, "
             f"p_FA <= 0.05) by the crack bank ({detect['runs_per_cell']} runs per cell, bisection "
             'on the ladder), and by the information bound of the same signals (ideal matched-filter '
             "classifier); '-' = none of the ladder.", '',
             '| sensors (sigma) | x/R | bank localised | bank detected | bound localised | bound detected '
             '| cells run: a/h (p_D, p_I) |', '|---' * 7 + '|']
    for group, rep in detect['sensors'].items():
        sigma = ', '.join(f'{v:g}' for v in rep['sigma'])
        for x, row in rep['smallest_depth_ratio'].items():
            cells = '; '.join(f"{a} ({_rate(c['p_d'])}, {_rate(c['p_i'])})" for a, c in row['cells'].items())
            values = [_smallest(row[src], name) for src in ('bank', 'bound')
                      for name in ('localised', 'detected')]
            lines.append(f"| {group} ({sigma}) | {x} | " + ' | '.join(values) + f" | {cells} |")
    return lines + ['', "`(a, b]`: a search the run left unresolved (the budget, or cells not run): "
                    'the smallest a/h is above a, at most b (`?`: not known up to the ladder\'s end).', '']


def _smallest(source: dict, name: str) -> str:
    if not source.get('resolved', {}).get(name, True):
        low, high = source['range'][name]
        return f"({low:g}, {'?' if high is None else f'{high:g}'}]"
    value = source[name]
    return '-' if value is None else f'{value:g}'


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
            real = cases.get(f'{key}_realistic', {'aircraft': 0, 'rows': {}})
            lines += [f'## {title}', ''] + _headline_md(cases[key], real) + ['']
    if '4_pitch_damper_sensitivity' in cases:
        from hums_mmae.study.sensitivity import table_md
        lines += ['### Case 4 beside: the rate the pitch-bearing damper resists', '',
                  'The case-3 bank, truth and filters on the rotor with `rotor.pitch_damper_rate` '
                  'total (the packaged, physical bearing: swashplate command + elastic rate) and '
                  'elastic (the pitch-link deflection rate only). The 1/rev cyclic command rate '
                  '(~2.8 rad/s) is ~10x the elastic one, so with `elastic` the friction fault '
                  '(damping x1.5) loses most of its 1/rev moment and mixes with the baseline. '
                  'q: mean fitness on the 5th revolution (E10).', '']
        lines += table_md(cases['4_pitch_damper_sensitivity'], 'pitch damper rate') + ['']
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
    if '8_realistic_truth' in cases:
        lines += _case8_md(cases['8_realistic_truth'])
    if '5_elastic_crack' in cases:
        lines += ['## Case 5: elastic blade crack location (hub loads)', '']
        lines += ['Filters: undamaged and cracks at x/R = 0.15, 0.35, 0.55, 0.75; a true crack counts '
                  'as identified (p_I) when the bank names the nearest filter location.', '']
        lines += _crack_md(cases['5_elastic_crack'], cases.get('5_elastic_crack_realistic')) + ['']
    if '5_detectability_map' in cases:
        lines += _detectability_md(cases['5_detectability_map'])
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path


def _mean_errors(stats) -> str:
    """'mean ± runs' se / ± aircraft se' of a case-10 entry (disturbance._mean_and_errors)."""
    if stats is None:
        return 'not run'
    spread = '-' if stats['se_aircraft'] is None else f"{stats['se_aircraft']:.2f}"
    if stats['se_runs'] is None:    # the bound column: no runs of its own, the aircraft's spread
        return f"{stats['mean']:.2f} / ± {spread}"
    return f"{stats['mean']:.2f} ± {stats['se_runs']:.2f} / ± {spread}"


# why a bank is behind the classical detector on a row (disturbance.classical_comparison)
_COMPARISON_CAUSE = {
    'operating point': ', not behind at an equal p_FA: the thresholds sit at other p_FA',
    'statistic': ', behind at an equal p_FA too: the weaker statistic there'}


def _case10_goals_md(summary: dict) -> list[str]:
    """The goals of case 10 met or not per column (disturbance.goal_checks), and each bank beside
    the classical detector on every row run with both (disturbance.classical_comparison)."""
    columns = summary['columns']
    goals, compared = summary.get('goals') or [], summary.get('classical_comparison') or []
    lines = []
    recommended = summary.get('recommended')
    if recommended:   # the derived column first: the bank the case recommends per sensor set
        columns = {'recommended': recommended['label'], **columns}
        lines += ['The recommended bank (study/disturbance.RECOMMENDED, chosen before these '
                  'aircraft were flown) is on each sensor set the row of one column: '
                  + ', '.join(f'{s} {summary["columns"].get(c, c)}'
                              for s, c in recommended['columns'].items()) + '.', '']
    if goals:
        shown = [c for c in columns if c != 'ideal' and any(c in g['columns'] for g in goals)]
        lines += ['### Against the goals (issue 27)', '',
                  'Each goal on the mean over the aircraft (the tables above); a goal on '
                  "'hub or accel' is met when one of them meets it. The bound is the equal-prior "
                  "point of the classical features' separability: where it falls short of a goal "
                  'those features cannot reach it, a detector on other features may.', '',
                  '| environment | revolutions | goal | ' + ' | '.join(columns[c] for c in shown)
                  + ' |', '|---' * (3 + len(shown)) + '|']
        for g in goals:
            goal = g['goal']
            sign = '<=' if goal['metric'] == 'p_fa' else '>='
            cells = []
            for c in shown:
                entry = g['columns'].get(c)
                if entry is None:
                    cells.append('not run')
                    continue
                values = ', '.join(f'{s} {v:.3f}' for s, v in entry['values'].items())
                cells.append(f"{values}: {'met' if entry['met'] else '**not met**'}")
            lines.append(f"| {goal['environment']} | {goal['revs']} | "
                         f"{' or '.join(goal['sensors'])} {goal['metric']} {sign} {goal['limit']:g} | "
                         + ' | '.join(cells) + ' |')
        lines.append('')
    if compared:
        margin = summary['classical_margin']   # disturbance.CLASSICAL_MARGIN, as compared
        lines += ['### Beside the classical detector', '',
                  'Each bank against the classical detector on the same runs: p_FA and the mean '
                  'p_I over the faults at their own learnt thresholds, and the mean p_I with '
                  'both thresholds set at an equal p_FA (the equal rows above). The goal: on no '
                  f'row behind by more than {margin:g} in p_FA or in mean p_I.', '']
        for column in dict.fromkeys(r['column'] for r in compared):
            rows = [r for r in compared if r['column'] == column]
            worse = [r for r in rows if r['worse']]
            read = [r for r in rows if r['worse_at_equal_p_fa'] is not None]
            equal_worse = [r for r in read if r['worse_at_equal_p_fa']]
            line = (f"- {columns.get(column, column)}: within {margin:g} on {len(rows) - len(worse)} "
                    f"of {len(rows)} rows at the learnt thresholds" + (': behind on ' + '; '.join(
                        f"{r['sensors']} {r['environment']} {r['revs']} rev (p_FA "
                        f"{r['p_fa']:.3f} against {r['classical_p_fa']:.3f}, mean p_I "
                        f"{r['mean_p_i']:.3f} against {r['classical_mean_p_i']:.3f})"
                        + _COMPARISON_CAUSE.get(r.get('cause'), '')
                        for r in worse) if worse else ''))
            if read:
                line += (f"; at an equal p_FA within {margin:g} on {len(read) - len(equal_worse)} of "
                         f"{len(read)}" + (': behind on ' + '; '.join(
                             f"{r['sensors']} {r['environment']} {r['revs']} rev (mean p_I "
                             f"{r['equal_mean_p_i']:.3f} against "
                             f"{r['classical_equal_mean_p_i']:.3f})" for r in equal_worse)
                             if equal_worse else ''))
            lines.append(line + '.')
        lines += ['', '| sensors | environment | revolutions | bank | p_FA: bank / classical | '
                  'mean p_I: bank / classical | at an equal p_FA: bank / classical | within '
                  f'{margin:g} (learnt; equal p_FA) |', '|---' * 8 + '|']

        def pair(a, b):
            return '-' if a is None or b is None else f'{a:.3f} / {b:.3f}'

        def within(worse):
            return '-' if worse is None else 'no' if worse else 'yes'
        for r in compared:
            if r['column'] == 'recommended':   # its rows are its chosen columns' above
                continue
            lines.append(f"| {r['sensors']} | {r['environment']} | {r['revs']} | "
                         f"{columns.get(r['column'], r['column'])} | "
                         f"{pair(r['p_fa'], r['classical_p_fa'])} | "
                         f"{pair(r['mean_p_i'], r['classical_mean_p_i'])} | "
                         f"{pair(r['equal_mean_p_i'], r['classical_equal_mean_p_i'])} | "
                         f"{within(r['worse'])}; {within(r['worse_at_equal_p_fa'])} |")
        lines.append('')
    return lines


def case10_md(summary: dict) -> list[str]:
    """Study case 10 (study/disturbance.py): per sensor set a table, a row per environment, run
    length and rate, a column per bank or detector."""
    grid, columns = summary['grid'], summary['columns']
    aircraft = ', '.join(str(a) for a in grid['aircraft'])
    lines = ['## Case 10: the banks in the acquisition environments, beside the classical detector',
             '',
             f"Case-3 bank; aircraft {aircraft} (held out: no other case, test or doc flies them); "
             f"{grid['runs']} runs per cell, every run kept; calibrated columns on "
             f"{summary['calibration_runs']} healthy runs of the same aircraft, environment and run "
             'length (`hums calibrate --simulate`); the classical detector trained on the same runs. '
             'The ideal column is the bank on the ideal truth (no environment): the same on every '
             'row of a run length. Each entry: the mean over the aircraft ± the binomial standard '
             "error of that mean from the cells' runs / ± the standard error over the aircraft "
             '(their spread / sqrt(A); `-` for one aircraft). p_I per fault; smallest p_D: the '
             "fault each aircraft detects least often. All columns of an aircraft fly the same "
             'truth runs.', '']
    spread = summary.get('e37_realized_p_fa_90')
    if spread:   # E48: what the aircraft's p_FA of E37 spread by, from their own calibrations
        low, high = spread['interval']
        lines += [f"E37's threshold is learnt on each aircraft's {summary['calibration_runs']} "
                  f"calibration runs: at its design p_FA {spread['design_p_fa']:g} (the mean "
                  f"over calibrations) one aircraft's own p_FA lies in {low:.3f}-{high:.3f} "
                  '(90 %, E48), so its p_FA row spreads over the aircraft by that much '
                  'before any run is flown.', '']
    head = [columns[c] for c in columns]
    for sensors, envs in summary['table'].items():
        lines += [f'### {sensors}', '',
                  '| environment | revolutions | rate | ' + ' | '.join(head) + ' |',
                  '|---' * (3 + len(head)) + '|']
        for env, by_revs in envs.items():
            for revs, by_column in by_revs.items():
                metrics = list(next(iter(by_column.values())))
                for column in by_column.values():   # the bound column adds the d' rows
                    metrics += [m for m in column if m not in metrics]
                for metric in metrics:
                    # '-': a rate the column does not have (a bank's d', the bound's equal-p_FA
                    # rows); 'not run': one it has, with no cell run for it
                    lines.append(f'| {env} | {revs} | {metric} | '
                                 + ' | '.join(_mean_errors(by_column[c][metric])
                                              if metric in by_column.get(c, {}) else '-'
                                              for c in columns)
                                 + ' |')
        lines.append('')
    lines += _case10_goals_md(summary)
    timing = summary.get('cell_timing_s') or {}
    if timing:
        lines += ['Seconds per cell run now (the calibrations apart, their sum after the slash): '
                  + '; '.join(f'{revs} revolutions: ' + ', '.join(
                      f"{c} {t['cell_s']:.1f} / {t['calibration_s']:.0f}" for c, t in cols.items())
                      for revs, cols in timing.items()), '']
    return lines
