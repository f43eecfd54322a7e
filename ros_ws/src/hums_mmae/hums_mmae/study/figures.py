"""Figures of the study (matplotlib, Agg); each returns its path and a caption for the report."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hums_truth.rigid.faults import FAULT_NAMES, FAULTS, Fault  # noqa: E402


def _level_labels(fault, levels):
    n = len(FAULTS[fault][2])
    return [Fault(fault, level=lv).label().split(' ', 1)[1] + ('*' if lv > n else '') for lv in levels]


def _contour(ax, levels, noise, values, title, vmin=0.0, vmax=1.0, fmt='%.2f'):
    x = np.asarray(levels, float)
    y = np.log10(noise)
    z = np.asarray(values, float).T
    # one cell per Monte-Carlo cell, the 0.5 / 0.9 / 0.95 contours on top where the grid allows
    filled = ax.pcolormesh(x, y, z, vmin=vmin, vmax=vmax, cmap='viridis', shading='nearest')
    if min(z.shape) >= 2 and np.ptp(z) > 0:
        lines = ax.contour(x, y, z, levels=[0.5, 0.9, 0.95], colors='w', linewidths=0.8)
        ax.clabel(lines, fmt=fmt, fontsize=7)
    for i, xv in enumerate(x):
        for j, yv in enumerate(y):
            ax.text(xv, yv, f'{z[j, i]:.2f}', ha='center', va='center', fontsize=7, color='w',
                    bbox={'boxstyle': 'round,pad=0.15', 'fc': 'k', 'alpha': 0.35, 'lw': 0})
    dx = 0.5 * (x[1] - x[0]) if len(x) > 1 else 0.5
    dy = 0.5 * (y[1] - y[0]) if len(y) > 1 else 0.5
    ax.set_xlim(x[0] - dx, x[-1] + dx)       # room for the values of the edge cells
    ax.set_ylim(y[0] - dy, y[-1] + dy)
    ax.set_title(title, fontsize=9)
    ax.set_ylabel('tip noise $\\log_{10}\\sigma$ [m, rad]')
    ax.set_xticks(x)
    return filled


def case1_figures(summary, out: Path):
    figs = []
    levels, noise = summary['levels'], summary['noise_levels']
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5), sharey=True, constrained_layout=True)
    for col, fault in enumerate(FAULT_NAMES):
        for row, metric in enumerate(('p_D', 'p_I')):
            ax = axes[row, col]
            filled = _contour(ax, levels, noise, summary['faults'][fault][metric],
                              f'{fault}: {metric}')
            ax.set_xticklabels(_level_labels(fault, levels), fontsize=7)
            ax.set_xlabel(f'{fault} damage level')
    fig.colorbar(filled, ax=axes, shrink=0.8, label='single-run probability (top p_D, bottom p_I)')
    fig.suptitle('Case 1: tip response, single-run detection (top) and identification (bottom) '
                 'probability over damage level and noise (Monte Carlo)', fontsize=11)
    path = out / 'case1_detection_identification.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs.append((path, 'Single-run detection (p_D: any damaged model identified) and identification '
                 '(p_I: the true fault identified) for each fault, over damage level (x; * = the lag '
                 "damper's last spec level repeated) and tip noise (y, log). Read where the white "
                 '0.9/0.95 lines sit: below them a single run is enough; above, repeat runs (case 2).'))
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    filled = _contour(ax, levels, noise, summary['p_FA'],
                      'Case 1: false-alarm probability p_FA (undamaged truth)', 0.0, 0.5)
    ax.set_xlabel('bank damage level k (all four damaged hypotheses at level k)')
    fig.colorbar(filled, ax=ax, label='p_FA')
    fig.tight_layout()
    path = out / 'case1_false_alarm.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs.append((path, 'Single-run false alarms on the undamaged rotor for each bank and noise level: '
                 'the closer the damaged hypotheses are to the baseline (low level) and the noisier '
                 'the data, the more often noise is mistaken for the nearest fault (mostly the lag '
                 'damper, whose signature is weakest).'))
    return figs


def case2_figures(summary, levels, noise_levels, out: Path):
    figs = []
    n_panels = len(summary['lag_damper'])
    fig, axes = plt.subplots(1, n_panels, figsize=(5.5 * n_panels, 4.5), squeeze=False)
    for ax, (noise, entry) in zip(axes[0], summary['lag_damper'].items()):
        for n, curve in entry['doc'].items():
            ax.plot(curve['P_FA'], curve['P_D'], marker='.', label=f'N = {n}')
        ax.plot([0.05, 0.05], [0, 1], 'k:', lw=0.8)
        ax.plot([0, 1], [0.95, 0.95], 'k:', lw=0.8)
        ax.set_xscale('symlog', linthresh=1e-3)
        ax.set_xlabel('experiment false-alarm probability P_FA')
        ax.set_ylabel('experiment detection probability P_D')
        need = f"N = {entry['N']}, n_D = {entry['n_D']}" if entry['N'] else 'not reachable'
        ax.set_title(f"lag damper -50 %, sigma {noise} m: p_FA {entry['p_fa']:.2f}, "
                     f"p_D {entry['p_d']:.2f}\n0.05 / 0.95 needs {need}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle('Case 2: detector operating characteristic of the N-of-n_D experiment '
                 '(points: thresholds n_D)', fontsize=11)
    fig.tight_layout()
    path = out / 'case2_doc.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs.append((path, 'DOC curves: each point is a threshold n_D for N repeated single runs. The '
                 'design point (P_FA <= 0.05, P_D >= 0.95) is the upper-left corner of the dotted '
                 'lines; the smallest N whose curve enters it is the number of runs to fly.'))
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    needed = np.asarray(summary['moisture_N'], float)
    x, y = np.asarray(levels, float), np.log10(noise_levels)
    mesh = ax.pcolormesh(x, y, needed.T, cmap='magma_r', shading='nearest')
    for i in range(len(x)):
        for j in range(len(y)):
            v = needed[i, j]
            ax.text(x[i], y[j], '-' if np.isnan(v) else f'{int(v)}', ha='center', va='center',
                    color='c', fontsize=9)
    ax.set_xticks(x)
    ax.set_xticklabels(_level_labels('moisture', levels))
    ax.set_xlabel('moisture damage level')
    ax.set_ylabel('tip noise $\\log_{10}\\sigma$ [m, rad]')
    ax.set_title('Case 2: runs N needed for P_FA <= 0.05, P_D >= 0.95 (moisture)', fontsize=10)
    fig.colorbar(mesh, ax=ax, label='N')
    fig.tight_layout()
    path = out / 'case2_moisture_N.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs.append((path, 'Number of single runs the statistical experiment needs to meet 0.05 / 0.95 for '
                 'the moisture fault ("-" = not reachable: p_D <= p_FA, or beyond 500 runs).'))
    return figs


def time_history_figure(histories: dict, title: str, path: Path, samples_per_rev: int, caption: str):
    fig, axes = plt.subplots(len(histories), 1, figsize=(10, 2.1 * len(histories)), sharex=True)
    for ax, h in zip(np.atleast_1d(axes), histories.values()):
        prob = np.asarray(h['prob'])
        revs = np.arange(prob.shape[0]) / samples_per_rev
        for j, name in enumerate(h['names']):
            ax.plot(revs, prob[:, j], lw=1.1, label=name)
        ax.axvspan(4, 5, color='0.9', zorder=0)
        ax.set_ylabel('$p_j$')
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"truth {h['true_label']}: identified {h['identified']}", fontsize=9)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7, ncol=5, loc='upper center')
    np.atleast_1d(axes)[-1].set_xlabel('rotor revolutions (grey: inspection interval t_d)')
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path, caption


def case8_figure(summary: dict, path: Path):
    """Case 8: per sensor set, p_FA of the undamaged truth for each truth model (top) against
    that truth's model error over the noise sigma with each fault's signature (bottom)."""
    sensor_sets = list(summary['sensors'])
    fig, axes = plt.subplots(2, len(sensor_sets), figsize=(6.2 * len(sensor_sets), 7.4),
                             squeeze=False, sharex='col')
    for col, sensors in enumerate(sensor_sets):
        rows = summary['sensors'][sensors]
        plain = [(v, r) for v, r in rows.items() if r['q_scale'] == 1.0 and r['r_scale'] == 1.0
                 and 'none' in r['cells']]
        labels = [r['truth_model'] if r['truth_model'] != 'realistic'
                  else f"realistic (ac {r['aircraft']})" for _, r in plain]
        x = np.arange(len(plain))
        ax = axes[0, col]
        p_fa = [r['cells']['none']['p_fa'] for _, r in plain]
        ax.bar(x, p_fa, color='0.35', label='Q x1, R x1')
        for i, v in enumerate(p_fa):   # a p_FA of 0 is a bar of no height: say it
            ax.text(i, v + 0.02, f'{v:.2f}', ha='center', fontsize=7)
        for (q, rs), marker in (((3.0, 1.0), 'v'), ((1.0, 3.0), '^')):
            label = f'Q x{q:g}, R x{rs:g}'
            for i, (_, r) in enumerate(plain):
                twin = next((w for w in rows.values() if w['truth_model'] == r['truth_model']
                             and w['aircraft'] == r['aircraft'] and w['q_scale'] == q
                             and w['r_scale'] == rs and 'none' in w['cells']), None)
                if twin is not None:
                    ax.plot(i, twin['cells']['none']['p_fa'], marker, color='C3' if q > 1 else 'C0',
                            ms=8, label=label)
                    label = None  # one legend entry per compensation
        ax.set_ylim(0, 1.1)
        ax.set_ylabel('p_FA (undamaged truth)')
        ax.set_title(f'{sensors}: false alarms of the case-3 bank per truth', fontsize=10)
        ax.legend(fontsize=7, loc='upper left')
        ax.grid(alpha=0.3, axis='y')
        ax = axes[1, col]
        mm = summary.get('mismatch', {}).get(sensors, {})
        err = [mm.get(r['truth_model'], {}).get('model_error_over_sigma_max', np.nan)
               if r['aircraft'] == 0 else np.nan for _, r in plain]
        floor = 1e-3   # the ideal truth's ~1e-12 (round-off) is drawn at the floor
        ax.bar(x, np.maximum(np.asarray(err, float), floor), color='k',
               label=f'model error (max channel; floor {floor:g})')
        any_rep = next(iter(mm.values()), None)
        if any_rep is not None:
            for j, fault in enumerate(FAULT_NAMES):
                ax.axhline(any_rep['signature_over_sigma_max'][fault], color=f'C{j}', ls='--', lw=1.2,
                           label=f'signature {fault} (max channel)')
        ax.axhline(1.0, color='r', lw=0.8, ls=':', label='noise sigma')
        ax.set_yscale('log')
        ax.set_ylim(floor, 1e2)
        ax.set_ylabel('rms over the noise sigma (aircraft 0)')
        ax.set_xticks(x, labels, rotation=40, ha='right', fontsize=8)
        ax.legend(fontsize=6.5, loc='upper left', ncol=2, framealpha=0.9)
        ax.grid(alpha=0.3, axis='y', which='major')
    fig.suptitle(f"Case 8: realistic truth, case-3 bank, {summary['runs_per_cell']} runs per cell",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, ('Case 8: p_FA of the case-3 bank on the undamaged truth for the ideal truth, each '
                  'truth-fidelity effect alone and all of them (realistic, three aircraft), with '
                  'filter compensation (Q or R sigma x3) as markers (top); the model error of that '
                  'truth (rms of noise-free truth - baseline filter prediction, largest channel) '
                  'against the largest signature of each case-3 fault, over the noise sigma '
                  '(bottom). An effect whose model error stands above a signature hides that fault '
                  'and raises false alarms.')


def case8_compensation_figure(summary: dict, path: Path):
    """Case 8: what the filters' Q or R compensation (sigma x k) recovers on the realistic truth
    (aircraft 0) and what it costs on the ideal truth, per sensor set: p_FA of the undamaged
    truth and the mean over the case-3 faults of p_D and p_I, against k."""
    sensor_sets = list(summary['sensors'])
    fig, axes = plt.subplots(1, len(sensor_sets), figsize=(5.4 * len(sensor_sets), 4.6),
                             squeeze=False, sharey=True)
    for col, sensors in enumerate(sensor_sets):
        ax = axes[0, col]
        rows = list(summary['sensors'][sensors].values())
        drawn = 0
        for model, ls in (('realistic', '-'), ('ideal', '--')):
            for which, marker in (('q', 'o'), ('r', 's')):
                other = 'r_scale' if which == 'q' else 'q_scale'
                line = sorted((r[f'{which}_scale'], r) for r in rows if r['truth_model'] == model
                              and r['aircraft'] == 0 and r[other] == 1.0)
                line = [(k, r) for k, r in line if 'none' in r['cells']]
                if len(line) < 2:
                    continue
                k = [v for v, _ in line]
                p_fa = [r['cells']['none']['p_fa'] for _, r in line]
                p_d = [np.nanmean([r['cells'][f]['p_d'] if f in r['cells'] else np.nan
                                   for f in FAULT_NAMES]) for _, r in line]
                p_i = [np.nanmean([r['cells'][f]['p_i'] if f in r['cells'] else np.nan
                                   for f in FAULT_NAMES]) for _, r in line]
                name = f"{model}, {which.upper()} x k"
                ax.plot(k, p_fa, ls, marker=marker, color='C3', label=f'{name}: p_FA')
                ax.plot(k, p_d, ls, marker=marker, color='C0', label=f'{name}: mean p_D', mfc='none')
                ax.plot(k, p_i, ls, marker=marker, color='C2', label=f'{name}: mean p_I', mfc='none')
                drawn += 1
        if not drawn:   # say it rather than leave an empty frame
            ax.text(0.5, 0.5, 'compensation cells not run', transform=ax.transAxes, ha='center')
        ax.set_xscale('log')
        ax.set_xticks(list(summary.get('sweep', (1, 2, 3, 5))), [f'{v:g}' for v in
                      summary.get('sweep', (1, 2, 3, 5))])
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlabel("compensation k: the filters' noise sigma x k")
        ax.set_title(f'{sensors}: realistic (solid) and ideal (dashed) truth', fontsize=9)
        ax.grid(alpha=0.3)
        if col == 0:
            ax.set_ylabel('probability (case-3 bank)')
        ax.minorticks_off()
        if drawn and col == 0:    # one legend: the same lines in every panel
            ax.legend(fontsize=5.5, loc='lower left', ncol=2, framealpha=0.85)
    fig.suptitle(f"Case 8: process-noise (Q) and sensor-noise (R) compensation,\n"
                 f"{summary['runs_per_cell']} runs per cell", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, ("Case 8: the filters' process-noise (Q, circles) or sensor-noise (R, squares) "
                  'sigma scaled by k. Red: p_FA of the undamaged truth; blue: p_D and green: p_I, '
                  'mean over the four case-3 faults. Solid: the realistic truth of aircraft 0 (what '
                  'compensation recovers), dashed: the ideal truth (what it costs).')


def detectability_map_figure(detect: dict, path: Path):
    """The crack detectability map: per true location, the smallest a/h the bank localises
    (p_I >= 0.9) and detects (p_D >= 0.9, p_FA <= 0.05), per sensor set, with the information
    bound of the same signals; a location where no a/h of the ladder passes is drawn above it."""
    ladder = detect['depth_ratios']
    step = ladder[-1] - ladder[-2] if len(ladder) > 1 else 0.1
    none_at = ladder[-1] + step
    groups = list(detect['sensors'])
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6), sharey=True)
    for ax, criterion, title in ((axes[0], 'localised', 'localised: $p_I \\geq 0.9$'),
                                 (axes[1], 'detected', 'detected: $p_D \\geq 0.9$, $p_{FA} \\leq 0.05$')):
        for k, group in enumerate(groups):
            rows = detect['sensors'][group]['smallest_depth_ratio']
            x = np.array([float(v) for v in rows])
            for source, style, shift in (('bank', '-o', -0.006), ('bound', '--s', 0.006)):
                resolved = np.array([r[source].get('resolved', {}).get(criterion, True)
                                     for r in rows.values()])
                y = np.array([none_at if r[source][criterion] is None else r[source][criterion]
                              for r in rows.values()], float)
                y[~resolved] = np.nan
                sigma = ', '.join(f'{v:g}' for v in detect['sensors'][group]['sigma'])
                label = (f'{group} (sigma {sigma}): bank, Monte Carlo' if source == 'bank'
                         else f'{group}: information bound')
                xs = x + shift * (2 * k - 1) * (1 + 2 * (source == 'bound'))
                ax.plot(xs, y, style, color=f'C{k}', ms=6,
                        mfc='none' if source == 'bound' else f'C{k}', label=label)
                for xi, r in zip(xs[~resolved], np.array(list(rows.values()))[~resolved]):
                    low, high = r[source]['range'][criterion]     # not resolved: where it lies
                    ax.plot([xi, xi], [low, none_at if high is None else high], ':', color=f'C{k}',
                            lw=2.5, alpha=0.8)
                    ax.plot(xi, low, '^', color=f'C{k}', ms=6, mfc='none' if source == 'bound' else f'C{k}')
        ax.axhspan(ladder[-1] + step / 2, none_at + step / 2, color='0.92', zorder=0)
        ax.text(0.5, none_at + step * 0.3, f'none of the ladder (> {ladder[-1]:g})', ha='center',
                fontsize=8, color='0.3')
        ax.set_xlabel('true crack location x/R')
        ax.set_title(title, fontsize=10)
        ax.set_xlim(0.0, 1.0)
        ax.set_yticks(ladder)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(0, none_at + step / 2)
    axes[0].set_ylabel('smallest crack depth ratio a/h')
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7.5, loc='lower center', ncol=max(2, len(labels)))
    fig.suptitle(f"Crack detectability map: physical crack, bank of 5 filters at the true a/h, "
                 f"{detect['runs_per_cell']} runs per Monte-Carlo cell", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, ('Crack detectability map (issue 15): per true location, the smallest physical '
                  'crack (depth ratio a/h on the ladder ' + ', '.join(f'{a:g}' for a in ladder)
                  + ') that the crack bank localises (left) and detects (right), filled markers the '
                  "bank's Monte Carlo, open markers the information bound of the same noise-free "
                  'signatures (ideal matched-filter classifier, sensor noise only); the grey band '
                  'means no crack of the ladder passes; a dotted bar with a triangle, a search the '
                  'run left unresolved: the smallest a/h lies above the triangle, up to the bar\'s top. '
                  'Hub loads against the tip response.')
