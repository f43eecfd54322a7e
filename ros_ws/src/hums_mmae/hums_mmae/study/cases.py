"""The study cases of docs/method.md section 8: which cells each needs, and the figures and tables from them."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hums_mmae.core.experiment import design, doc_curve
from hums_mmae.study.cells import CellSpec
from hums_truth.rigid.faults import CASE3_SEVERITY, FAULT_NAMES, N_LEVELS

TRUTHS = ('none',) + FAULT_NAMES
NOISE_LEVELS = tuple(float(v) for v in np.logspace(-4, -2, 5))   # tip sigma [m, rad]
CASE2_NOISE = (1e-4, 1e-3, 1e-2)   # the spec's two, and the noisiest level for contrast
DOC_N = (5, 10, 20, 40)
ROBUST_SCATTER = 0.2
ROBUST_Q_SCALES = (1.0, 3.0)
# case 8 (issue 13): the realistic truth. Sensor sets (tip at its nominal sigma 1e-3 m, rad; hub
# and accel nominal); effects as hums_truth.fidelity.EFFECTS; aircraft seeds of the all-on truth;
# filter compensation (process-noise sigma scale, sensor-noise sigma scale): each swept alone.
CASE8_SENSORS = ('tip', 'hub', 'accel')
CASE8_AIRCRAFT = (0, 1, 2)
CASE8_SWEEP = (2.0, 3.0, 5.0)
CASE8_COMPENSATION = ((1.0, 1.0),) + tuple((q, 1.0) for q in CASE8_SWEEP) + \
    tuple((1.0, r) for r in CASE8_SWEEP)
# the realistic column of the headline tables (cases 3, 4, 5): this aircraft's case-8 cells
HEADLINE_AIRCRAFT = 0
# the elastic truth has only the installed-sensor effect (hums_truth.elastic.truth.ELASTIC_EFFECTS)
CASE5_REALISTIC = 'sensors'


@dataclass
class StudySettings:
    runs: int = 150
    seed: int = 0
    samples_per_rev: int = 128
    p_min: float = 5e-4
    tol: float = 0.03
    min_runs: int = 50
    noise_levels: tuple = NOISE_LEVELS
    levels: tuple = tuple(range(1, N_LEVELS + 1))
    target_pfa: float = 0.05
    target_pd: float = 0.95
    case8_runs: int | None = None     # runs of every realistic-truth cell (None: `runs`)
    case8_tiers: tuple | None = None  # the case-8 tiers to run (None: all; case8_specs)
    extra: dict = field(default_factory=dict)

    @property
    def realistic_runs(self) -> int:
        return self.runs if self.case8_runs is None else self.case8_runs

    def spec(self, **kw) -> CellSpec:
        return CellSpec(runs=self.runs, seed=self.seed, samples_per_rev=self.samples_per_rev,
                        p_min=self.p_min, tol=self.tol, min_runs=min(self.min_runs, self.runs), **kw)


def case1_specs(s: StudySettings):
    return {('case1', truth, level, noise): s.spec(sensors='tip', noise=noise, level=level, truth=truth)
            for truth in TRUTHS for level in s.levels for noise in s.noise_levels}


def case34_specs(s: StudySettings, sensors: str, case: str, scatter=0.0, q_scale=1.0):
    return {(case, sensors, truth, scatter, q_scale):
            s.spec(sensors=sensors, severities='case3', truth=truth, scatter=scatter,
                   process_noise_scale=q_scale) for truth in TRUTHS}


def case5_specs(s: StudySettings, realistic: bool = False):
    """Elastic blade crack localisation: the undamaged truth and every true location; with
    `realistic` the elastic truth with its only fidelity effect (CASE5_REALISTIC) of aircraft
    HEADLINE_AIRCRAFT, at the realistic runs per cell. Key ('case5', truth) for the ideal truth,
    ('case5', truth, truth model, aircraft) for the other."""
    from hums_truth.elastic.params import ElasticParams
    truths = ['none'] + [f'{loc:g}' for loc in ElasticParams.load().truth_locations]
    if not realistic:
        return {('case5', truth): s.spec(blade='elastic', sensors='hub', level=None, truth=truth)
                for truth in truths}
    runs = s.realistic_runs
    return {('case5', truth, CASE5_REALISTIC, HEADLINE_AIRCRAFT):
            dataclasses.replace(s.spec(blade='elastic', sensors='hub', level=None, truth=truth,
                                       truth_model=CASE5_REALISTIC, aircraft=HEADLINE_AIRCRAFT),
                                runs=runs, min_runs=runs)
            for truth in truths}


def crack_table(results: dict, realistic: bool = False) -> dict:
    rows = {}
    for key, r in results.items():
        if key[0] != 'case5' or (len(key) > 2) != realistic:
            continue
        rows[key[1]] = {'runs': r['n_runs'], 'identified': r['identified_model'],
                        'identified_probability': r['identified_probability'],
                        'correct_hypothesis': r['correct_hypothesis'], 'p_fa': r['p_fa'],
                        'p_d': r['p_d'], 'p_i': r['p_i'], 'counts': r['counts']}
    return rows


def case7_specs(s: StudySettings):
    out = {}
    for sensors in ('hub', 'accel'):
        for q in ROBUST_Q_SCALES:
            out.update(case34_specs(s, sensors, 'case7', ROBUST_SCATTER, q))
    return out


def case8_specs(s: StudySettings, tiers=None):
    """Case 8 cells, in tiers of priority (a partial run fills the most telling first):
    1 ideal and realistic (aircraft 0), every true case; 2 each effect alone, undamaged (p_FA);
    3 realistic with Q x3 or R x3, every true case; 4 realistic of the other aircraft,
    undamaged; 5 ideal with Q x3 or R x3 (their cost in p_D); 6 each effect alone, the faults;
    7 realistic of the other aircraft, the faults; 8 the rest of the compensation sweep
    (CASE8_SWEEP), realistic and ideal, every true case. Every cell has the realistic runs
    (StudySettings.case8_runs, default the study's runs), no early stop.
    Key: ('case8', sensors, truth model, aircraft, true case, Q scale, R scale)."""
    from hums_truth.fidelity import EFFECTS
    faults, none = FAULT_NAMES, ('none',)
    x3 = [c for c in CASE8_COMPENSATION if 3.0 in c]
    rest = [c for c in CASE8_COMPENSATION[1:] if c not in x3]
    plan = {1: [(m, 0, TRUTHS, (1.0, 1.0)) for m in ('ideal', 'realistic')],
            2: [(e, 0, none, (1.0, 1.0)) for e in EFFECTS],
            3: [('realistic', 0, TRUTHS, c) for c in x3],
            4: [('realistic', a, none, (1.0, 1.0)) for a in CASE8_AIRCRAFT[1:]],
            5: [('ideal', 0, TRUTHS, c) for c in x3],
            6: [(e, 0, faults, (1.0, 1.0)) for e in EFFECTS],
            7: [('realistic', a, faults, (1.0, 1.0)) for a in CASE8_AIRCRAFT[1:]],
            8: [(m, 0, TRUTHS, c) for m in ('realistic', 'ideal') for c in rest]}
    unknown = sorted(set(tiers or ()) - set(plan))
    if unknown:
        raise ValueError(f'case 8 tier(s) {unknown}: the tiers are {min(plan)}..{max(plan)}')
    out = {}
    for tier in sorted(plan if tiers is None else tiers):
        for model, aircraft, truths, (q, r) in plan[tier]:
            for sensors in CASE8_SENSORS:
                for truth in truths:
                    out[case8_key(sensors, model, aircraft, truth, q, r)] = \
                        case8_spec(s, sensors, model, aircraft, truth, q, r)
    return out


def case8_key(sensors, model, aircraft, truth, q=1.0, r=1.0) -> tuple:
    return ('case8', sensors, model, aircraft, truth, q, r)


def case8_spec(s: StudySettings, sensors, model, aircraft, truth, q=1.0, r=1.0) -> CellSpec:
    runs = s.realistic_runs
    spec = s.spec(sensors=sensors, severities='case3', truth=truth, truth_model=model,
                  aircraft=aircraft, process_noise_scale=q, measurement_noise_scale=r)
    return dataclasses.replace(spec, runs=runs, min_runs=runs)


def headline_realistic_specs(s: StudySettings, sensors: str) -> dict:
    """The realistic column of the case-3 (hub) or case-4 (accel) table: the case-8 cells of
    the realistic truth of aircraft HEADLINE_AIRCRAFT, uncompensated, every true case."""
    return {case8_key(sensors, 'realistic', HEADLINE_AIRCRAFT, t):
            case8_spec(s, sensors, 'realistic', HEADLINE_AIRCRAFT, t) for t in TRUTHS}


# ----------------------------------------------------------------------------------- results
def grid(results: dict, s: StudySettings, truth: str, metric: str) -> np.ndarray:
    """(levels, noise) array of a cell metric of case 1."""
    return np.array([[results[('case1', truth, lv, nz)][metric] for nz in s.noise_levels]
                     for lv in s.levels], float)


def case1_summary(results, s):
    out = {'noise_levels': list(s.noise_levels), 'levels': list(s.levels),
           'p_FA': grid(results, s, 'none', 'p_fa').tolist(), 'faults': {}}
    for fault in FAULT_NAMES:
        out['faults'][fault] = {'p_D': grid(results, s, fault, 'p_d').tolist(),
                                'p_I': grid(results, s, fault, 'p_i').tolist(),
                                'runs': grid(results, s, fault, 'n_runs').tolist()}
    return out


def case2_summary(results, s):
    """DOC curves of the lag damper at 50 % (level 1) and the N needed; N contour for moisture."""
    out = {'lag_damper': {}, 'moisture_N': None}
    level = 1
    for nz in sorted({min(s.noise_levels, key=lambda v: abs(np.log(v / n))) for n in CASE2_NOISE}):
        p_fa = results[('case1', 'none', level, nz)]['p_fa']
        p_d = results[('case1', 'lag_damper', level, nz)]['p_d']
        curves = {n: doc_curve(n, p_fa, p_d) for n in DOC_N}
        d = design(p_fa, p_d, s.target_pfa, s.target_pd)
        out['lag_damper'][f'{nz:g}'] = {
            'p_fa': p_fa, 'p_d': p_d, 'N': d.n_total, 'n_D': d.n_threshold, 'P_FA': d.P_FA,
            'P_D': d.P_D, 'message': d.message,
            'doc': {n: {'P_FA': c.p_fa.tolist(), 'P_D': c.p_d.tolist()} for n, c in curves.items()}}
    needed = np.full((len(s.levels), len(s.noise_levels)), np.nan)
    for i, lv in enumerate(s.levels):
        for j, nz in enumerate(s.noise_levels):
            p_fa = results[('case1', 'none', lv, nz)]['p_fa']
            p_d = results[('case1', 'moisture', lv, nz)]['p_d']
            if p_d > p_fa:
                d = design(p_fa, p_d, s.target_pfa, s.target_pd)
                needed[i, j] = d.n_total if d.achievable else np.nan
    out['moisture_N'] = needed.tolist()
    return out


def table(results, case, sensors, scatter=0.0, q_scale=1.0):
    """Monte-Carlo identification table: truth -> counts per identified hypothesis, rates."""
    return {truth: _table_row(results[(case, sensors, truth, scatter, q_scale)]) for truth in TRUTHS}


def headline_table(results, case, sensors) -> dict:
    """The case-3/4 table with its two columns: 'ideal' (the case's cells, the filters' own
    model as truth) and 'realistic' (headline_realistic_specs; None where not run), and the
    aircraft of the realistic column."""
    real = {}
    for truth in TRUTHS:
        r = results.get(case8_key(sensors, 'realistic', HEADLINE_AIRCRAFT, truth))
        real[truth] = None if r is None else _table_row(r)
    return {'ideal': table(results, case, sensors), 'realistic': real,
            'aircraft': HEADLINE_AIRCRAFT}


def _table_row(r: dict) -> dict:
    return {'identified_counts': dict(zip(r['names'], r['identified_counts'])),
            'runs': r['n_runs'], 'p_fa': r['p_fa'], 'p_d': r['p_d'], 'p_i': r['p_i'],
            'mean_q': dict(zip(r['names'], r['mean_q']))}


def case3_severity_labels():
    return {name: CASE3_SEVERITY[name] for name in FAULT_NAMES}


def case8_summary(results: dict, s: StudySettings, mismatch: dict | None = None) -> dict:
    """Case 8 tables from whatever cells of case8_specs are in ``results`` (a cell not run is
    listed under 'missing'): per sensor set, one row per truth variant (truth model, aircraft,
    Q scale, R scale) with p_FA (undamaged truth) and p_D, p_I per case-3 fault; and the model
    error of each truth model against the fault signatures (``mismatch``: sensors -> truth model
    -> hums_mmae.study.mismatch.model_mismatch report)."""
    out = {'runs_per_cell': s.realistic_runs, 'sweep': (1.0,) + CASE8_SWEEP, 'sensors': {},
           'missing': []}
    for key in case8_specs(s):
        _, sensors, model, aircraft, truth, q, r = key
        variant = f'{model} | aircraft {aircraft} | Q x{q:g} | R x{r:g}'
        rows = out['sensors'].setdefault(sensors, {})
        row = rows.setdefault(variant, {'truth_model': model, 'aircraft': aircraft,
                                        'q_scale': q, 'r_scale': r, 'cells': {}})
        res = results.get(key)
        if res is None:
            out['missing'].append(list(key))
            continue
        row['cells'][truth] = {'runs': res['n_runs'], 'p_fa': res['p_fa'], 'p_d': res['p_d'],
                               'p_i': res['p_i'], 'identified': res['identified_model'],
                               'truth_s': res['timing_s']['truth']}
    for rows in out['sensors'].values():
        for variant in [v for v, row in rows.items() if not row['cells']]:
            del rows[variant]
    out['sensors'] = {k: rows for k, rows in out['sensors'].items() if rows}
    if mismatch:
        out['mismatch'] = {sensors: {model: _mismatch_row(rep) for model, rep in reps.items()}
                           for sensors, reps in mismatch.items()}
    return out


def _mismatch_row(rep: dict) -> dict:
    """Max over channels of the model error / sigma, each fault's largest signature / sigma, and
    the model error / signature on that fault's strongest channel (>= 1: the model error alone is
    as large as what the bank must see there)."""
    channels = rep['channels']
    row = {'model_error_over_sigma_max': rep['summary']['model_error_over_sigma_max'],
           'signature_over_sigma_max': {}, 'error_over_signature_on_its_channel': {}}
    for fault in FAULT_NAMES:
        best = max(channels, key=lambda c: channels[c]['signature_over_sigma'][fault])
        row['signature_over_sigma_max'][fault] = channels[best]['signature_over_sigma'][fault]
        row['error_over_signature_on_its_channel'][fault] = \
            channels[best]['model_error_over_signature'][fault]
    return row
