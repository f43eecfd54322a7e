"""The verdict study (`hums study sequential`, docs/method.md 6.3): the operating characteristic
and the average number of runs of the three ground-station verdict modes (core/sequential.py)
on the same Monte-Carlo single runs.

Per truth class (healthy and each fault of the bank) one cell of single runs, each run's
evidence l (E19) and identified model (E11) kept. The runs are split in two halves by a seeded
permutation: the design (the Gaussian classes of E20, the confusion matrix, the cross-fitted
log ratios that set the sequential test's thresholds, E34) is learnt on the first, and >= 1000
run sequences per class are resampled from the second (held out), so the measured error rates
are not those of the runs the test was fitted to.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from hums_mmae.core.sequential import MODES, VerdictDesign, operating_characteristic, run_evidence

THRESHOLD_FOLDS = 5   # E34: the design half's runs cross-fitted in 5 folds (80 % fits each)


def evidence_cell(setup, fault_name: str, *, runs: int, seed: int, truth='ideal', aircraft=0,
                  revs: int = 5, batch: int = 50, bank=None) -> dict:
    """Single runs of one true case through the bank of ``setup``: each run's evidence
    (L, l: E19), its samples used and its identified model (E11, the last revolution)."""
    from hums_mmae.core.decisions import single_run_decision
    from hums_mmae.core.montecarlo import batch_seed
    from hums_mmae.study.rigid import simulate_truth, true_fault
    from hums_truth.fidelity import Fidelity, truth_spec

    params = setup.params()
    fidelity = truth if isinstance(truth, Fidelity) else truth_spec(truth, setup.params_path)
    severity = None if fault_name == 'none' or setup.severities is None \
        else setup.severities[fault_name]
    fault = true_fault(fault_name, setup.level if severity is None else None, severity)
    bank = setup.bank() if bank is None else bank
    L, lr, used, ident = [], [], [], []
    t0 = time.perf_counter()
    done, b = 0, 0
    while done < runs:
        size = min(batch, runs - done)
        rec = simulate_truth(params, fault, setup.sensors, n_runs=size, n_revs=revs,
                             samples_per_rev=setup.samples_per_rev, seed=batch_seed(seed, b),
                             fidelity=fidelity, aircraft=aircraft)
        u = None if setup.known_inputs == 'none' else setup.inputs_from_record(rec, params)
        hist = bank.run(rec.z, phase0=0, store_residuals=False, u=u)
        ok = (hist.rejected == 0) & ~hist.missing.all(axis=-1)
        tot, ratio, n_used = run_evidence(hist.log_lik, ok)
        verdict = single_run_decision(hist.prob, setup.samples_per_rev, 0, revs)
        L.append(tot)
        lr.append(ratio)
        used.append(n_used)
        ident.append(np.asarray(verdict.identified, int))
        done += size
        b += 1
    return {'true': 'baseline' if fault is None else fault.name, 'names': list(bank.names),
            'L': np.concatenate(L), 'l': np.concatenate(lr), 'samples_used': np.concatenate(used),
            'identified': np.concatenate(ident), 'seconds': time.perf_counter() - t0}


def usable_folds(runs: int, folds: int) -> int:
    """E34's folds for classes of ``runs`` runs: at most ``folds``, each fold >= 2 runs (a
    class's Gaussian needs 2 runs), 0 (Wald's thresholds) when fewer than 2 folds fit."""
    if int(folds) == 1:
        raise ValueError("threshold folds 1: 0 (Wald's thresholds, E20) or >= 2 (E34)")
    k = min(int(folds), int(runs) // 2)
    return k if k >= 2 else 0


def split(n: int, seed: int):
    perm = np.random.default_rng([seed, 17]).permutation(n)
    return perm[: n // 2], perm[n // 2:]


def verdict_study(cells: dict, *, alpha: float, beta: float, sequences: int, seed: int,
                  revs: int, source: str, max_runs: int = 100,
                  threshold_folds: int = THRESHOLD_FOLDS, modes=MODES) -> dict:
    """cells: truth -> evidence_cell(...). The design learnt on one half of each cell's runs,
    the OC and ASN of every mode measured on sequences resampled from the other half."""
    names = next(iter(cells.values()))['names']
    fit_l, fit_i, test_l, test_i = {}, {}, {}, {}
    for truth, c in cells.items():
        a, b = split(len(c['l']), seed)
        fit_l[truth], fit_i[truth] = c['l'][a], c['identified'][a]
        test_l[truth], test_i[truth] = c['l'][b], c['identified'][b]
    folds = usable_folds(min(len(v) for v in fit_l.values()), threshold_folds)
    design = VerdictDesign.learn(names, fit_l, fit_i, revs, source, folds, seed)
    upper, lower, how = design.thresholds(alpha, beta, max_runs)
    oc = {}
    for mode in modes:
        oc[mode] = operating_characteristic(design, test_l, test_i, mode, alpha, beta,
                                            sequences, seed, max_runs)
    single = {t: {'p_detect': float(np.mean(c['identified'] != 0)),
                  'p_identify_true': float(np.mean(np.asarray(c['names'])[c['identified']]
                                                   == c['true'])),
                  'runs': int(len(c['l'])),
                  'l_mean': c['l'].mean(axis=0).tolist(), 'l_sd': c['l'].std(axis=0, ddof=1).tolist()}
              for t, c in cells.items()}
    # each fault's separability on its own statistic l_j: d'_j = |mu_1 - mu_0| / pooled sd
    sep = {}
    for t, c in cells.items():
        if t == 'baseline':
            continue
        j = names.index(t)
        h, f = cells['baseline']['l'][:, j], c['l'][:, j]
        sep[t] = float(abs(f.mean() - h.mean()) / np.sqrt(0.5 * (f.var(ddof=1) + h.var(ddof=1))))
    return {'alpha': alpha, 'beta': beta, 'sequences_per_class': sequences, 'seed': seed,
            'max_runs': max_runs, 'design': design.to_dict(), 'single_run': single,
            'sequential_thresholds': {'accept_fault_above': upper, 'accept_healthy_below': lower,
                                      'method': how},
            'd_prime_own_statistic': sep, 'modes': oc}


def split_spread(cells: dict, *, splits: int, seed: int, **kw) -> dict:
    """The sequential mode over ``splits`` design / held-out splits of the same runs (seeds
    seed, seed + 1, ...: other halves, other resampled sequences): per truth the wrong
    verdicts' mean and largest value and the ASN's range, so that one split's figure can be
    read against the spread of the design learnt from a half."""
    rows = [verdict_study(cells, seed=seed + k, modes=('sequential',), **kw)
            for k in range(int(splits))]
    out = {}
    for truth in rows[0]['modes']['sequential']:
        x = [r['modes']['sequential'][truth] for r in rows]
        wrong = np.array([v['wrong'] for v in x])
        asn = np.array([v['asn'] for v in x])
        out[truth] = {'splits': len(x), 'wrong_mean': float(wrong.mean()),
                      'wrong_max': float(wrong.max()),
                      'splits_over_alpha_2se': int(sum(
                          v['wrong'] > (kw['alpha'] if truth == 'baseline' else kw['beta'])
                          + 2 * v['wrong_se'] for v in x)),
                      'asn_mean': float(asn.mean()), 'asn_min': float(asn.min()),
                      'asn_max': float(asn.max())}
    th = np.array([[r['sequential_thresholds']['accept_fault_above'],
                    r['sequential_thresholds']['accept_healthy_below']] for r in rows])
    return {'classes': out, 'accept_fault_above': [float(th[:, 0].min()), float(th[:, 0].max())],
            'accept_healthy_below': [float(th[:, 1].min()), float(th[:, 1].max())]}


def study_setups(which: str, blind_calibration: str | None = None):
    """(setup, truth, aircraft, label) of the study's banks: 'ideal', 'demo', and 'blind' (the
    paper's filters, blind to the rotor speed and the gust, calibrated on healthy runs of the
    demo's aircraft: ``blind_calibration``, a `hums calibrate --simulate --truth realistic
    --aircraft 1 --runs 30 --sensors hub --hypotheses level` file)."""
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.rigid import sensor_set
    from hums_runtime import environment

    if which == 'ideal':
        return BankSetup(sensor_set(['hub'], None), level=3), 'ideal', 0, \
            'ideal truth, hub loads, level-3 bank (the paper\'s filters)'
    if which == 'demo':
        cal = environment.package_share('hums_mmae') / 'calibrations' / 'demo_aircraft1_hub.json'
        return (BankSetup(sensor_set(['hub'], None), level=3, calibration_path=str(cal),
                          known_inputs='rotor_speed', gust_model='dryden'), 'realistic', 1,
                'realistic aircraft 1, hub loads, the demo\'s disturbance-aware bank calibrated '
                'by the shipped demo_aircraft1_hub.json')
    if which == 'blind':
        if not blind_calibration:
            raise ValueError("bank 'blind' needs its calibration (--blind-calibration FILE)")
        return (BankSetup(sensor_set(['hub'], None), level=3, calibration_path=blind_calibration),
                'realistic', 1, 'realistic aircraft 1, hub loads, the blind bank (no known '
                f'inputs, no gust states) calibrated by {blind_calibration}')
    raise ValueError(which)


def run_study(which=('ideal', 'demo'), *, runs: int = 200, sequences: int = 1000,
              alpha: float = 0.01, beta: float = 0.01, seed: int = 3000, revs: int = 5,
              design_out: dict | None = None, log=print,
              blind_calibration: str | None = None,
              threshold_folds: int = THRESHOLD_FOLDS, splits: int = 1) -> dict:
    out = {}
    for w in which:
        setup, truth, aircraft, label = study_setups(w, blind_calibration)
        bank = setup.bank()
        cells = {}
        for name in setup.names:
            fault = 'none' if name == 'baseline' else name
            c = evidence_cell(setup, fault, runs=runs, seed=seed + 11 * len(cells), truth=truth,
                              aircraft=aircraft, revs=revs, bank=bank)
            cells[name] = c
            log(f"[sequential] {w} {name}: {runs} runs in {c['seconds']:.1f} s, detect "
                f"{np.mean(c['identified'] != 0):.2f}")
        if design_out and w in design_out:   # every run's evidence kept beside the design
            np.savez_compressed(Path(design_out[w]).with_name(f'cells_{w}.npz'), **{
                f'{k}__{f}': np.asarray(c[f]) for k, c in cells.items()
                for f in ('l', 'L', 'identified', 'samples_used')})
        res = verdict_study(cells, alpha=alpha, beta=beta, sequences=sequences, seed=seed,
                            revs=revs, source=label, threshold_folds=threshold_folds)
        res['label'] = label
        res['runs_per_cell'] = runs
        if splits > 1:
            res['split_spread'] = split_spread(
                cells, splits=splits, seed=seed, alpha=alpha, beta=beta, sequences=sequences,
                revs=revs, source=label, threshold_folds=threshold_folds)
        out[w] = res
        if design_out and w in design_out:   # the design learnt on ALL runs, for the station
            design = VerdictDesign.learn(setup.names, {k: c['l'] for k, c in cells.items()},
                                         {k: c['identified'] for k, c in cells.items()}, revs,
                                         f"{label}; {runs} runs per truth, seed {seed}",
                                         usable_folds(runs, threshold_folds), seed,
                                         samples_per_rev=setup.samples_per_rev)
            design.save(design_out[w])
            res['design_file'] = str(design_out[w])
    return out


def summary_lines(result: dict) -> list:
    lines = []
    for r in result.values():
        lines.append(f"## {r['label']} (alpha = {r['alpha']}, beta = {r['beta']}, "
                     f"{r['sequences_per_class']} sequences per class, held-out half of "
                     f"{r['runs_per_cell']} runs per cell)")
        th = r.get('sequential_thresholds')
        if th:
            lines.append(f"sequential thresholds: name a fault at {th['accept_fault_above']:.2f}, "
                         f"healthy at {th['accept_healthy_below']:.2f} ({th['method']})")
        lines.append("| truth | mode | correct | wrong (se) | undecided | ASN (sd) | p95 runs |")
        lines.append("|---|---|---|---|---|---|---|")
        for mode, m in r['modes'].items():
            for truth, x in m.items():
                lines.append(f"| {truth} | {mode} | {x['correct']:.3f} | {x['wrong']:.3f} "
                             f"({x['wrong_se']:.3f}) | {x['undecided']:.3f} | {x['asn']:.2f} "
                             f"({x['asn_sd']:.2f}) | {x['runs_p95']:.0f} |")
        spread = r.get('split_spread')
        if spread:
            a, b = spread['accept_fault_above'], spread['accept_healthy_below']
            lines.append(f"sequential mode over {next(iter(spread['classes'].values()))['splits']}"
                         f" splits (seeds {r['seed']}-): thresholds A {a[0]:.2f}-{a[1]:.2f}, "
                         f"B {b[0]:.2f}-{b[1]:.2f}")
            lines.append("| truth | wrong mean | wrong max | splits over rate + 2 s.e. | ASN "
                         "mean [min, max] |")
            lines.append("|---|---|---|---|---|")
            for truth, x in spread['classes'].items():
                lines.append(f"| {truth} | {x['wrong_mean']:.4f} | {x['wrong_max']:.3f} | "
                             f"{x['splits_over_alpha_2se']} | {x['asn_mean']:.2f} "
                             f"[{x['asn_min']:.2f}, {x['asn_max']:.2f}] |")
    return lines


__all__ = ['evidence_cell', 'verdict_study', 'run_study', 'summary_lines', 'dataclasses']
