"""The crack detectability map, information bound (`hums study detectability --json`).

Per true crack location, the smallest physical crack (depth ratio a/h on a grid) that an ideal
matched-filter classifier, knowing every hypothesis's noise-free trimmed hub-load signal, detects
at p_D >= 0.9 with p_FA <= 0.05 and localises at p_I >= 0.9, with the hub loads' sensor noise
(1 kN, 1 kN m by default) white over one single run (DEFAULT_RUN_REVS revolutions, the paper's). The bank cannot do
better: it also faces the process noise and estimates the states the classifier is given.

    detection  Neyman-Pearson test undamaged vs the true crack: p_D = Phi(d - z_{1-p_FA}),
               d = ||s_true / sigma|| over the run (the deflection of the matched filter)
    location   maximum-likelihood choice among the bank's hypotheses (undamaged and the filter
               locations, each at the true a/h): p_I = share of noise draws in which the filter
               location nearest the true one wins; noise drawn in the span of the signals (the
               rest of the noise does not change the ranking), `draws` draws, seeded
    pairwise   the expected log-likelihood ratio between the true crack and each hypothesis,
               E[ln L_true / L_j] = ||s_true - s_j||^2 / (2 sigma^2)

Signatures are the filters' 6-mode trimmed outputs (docs/elastic.md: 3 % of the truth's), at
`samples_per_rev`; their energy is scaled to the study's 128 samples/rev (they are band-limited
to a few per rev, so the energy per sample does not depend on the sampling).

The bank's Monte-Carlo map (`monte_carlo_map`) runs the crack bank itself (study case 5's cells:
the nonlinear 16-mode truth with process noise, the five 6-mode filters, hums_mmae.study.elastic)
with every crack, hypotheses and truth, a physical crack of one a/h of a coarse ladder:

    localised  p_I >= 0.9 (the bank names the filter location nearest the true one)
    detected   p_D >= 0.9 (any crack hypothesis named) with p_FA <= 0.05 (the undamaged truth's
               cell under the bank of the same a/h)

Per true location the smallest a/h of each is found by bisection on the ladder (the criteria
grow with the crack: a deeper crack is a larger signature), so a location costs about
log2(levels) + 1 cells, each `runs` runs, cached on disk (<HUMS_CACHE_DIR>/detectability/, keyed
by the model sources and the cell's settings). Beside each cell: the information bound of the
same signals, the trimmed outputs the filters use as their known periodic output y* (16 modes,
exact structure, 128 samples/rev: the same trims the truth flies), so bound and bank see one
signature. Sensor sets: hub loads (1 kN, 1 kN m) and the tip response (rotating frame, both
blades: flap and lag displacement 1 mm, pitch 1 mrad; docs/elastic.md gives the reasons).
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import norm

from hums_sensors import SensorSet
from hums_truth.acquisition import DEFAULT_RUN_REVS
from hums_truth.elastic.hypotheses import reference_output
from hums_truth.elastic.params import ElasticParams, check_depth_ratio, check_location

from .elastic import ElasticBankSetup, elastic_study_cell

STUDY_SAMPLES_PER_REV = 128
TARGET_PD, TARGET_PFA, TARGET_PI = 0.9, 0.05, 0.9
DEPTH_RATIOS = (0.1, 0.2, 0.3, 0.4, 0.5)


MAP_LOCATIONS = (0.1, 0.3, 0.5, 0.7, 0.9)
MAP_SENSORS = ('hub', 'tip')
MAP_RUNS = 50
MAP_VERSION = 1


def _nearest(filters, x):
    return int(np.argmin([abs(f - x) for f in filters]))


def ideal_classifier(whitened_bank: np.ndarray, whitened_true: np.ndarray, draws: int,
                     rng: np.random.Generator) -> np.ndarray:
    """Share of draws in which each bank hypothesis (rows, undamaged first) is the ML choice for
    y = s_true + white noise (all signals whitened, flattened over the run)."""
    span = np.vstack([whitened_bank, whitened_true[None]])
    q, _ = np.linalg.qr(span.T)                              # orthonormal basis of the span
    bank, true = whitened_bank @ q, whitened_true @ q
    y = true[None] + rng.standard_normal((draws, q.shape[1]))
    dist = ((y[:, None, :] - bank[None]) ** 2).sum(-1)
    return np.bincount(np.argmin(dist, axis=1), minlength=len(bank)) / draws


def detectability_bound(params_path=None, depth_ratios=DEPTH_RATIOS, locations=None,
                        samples_per_rev: int = 64, hub_noise: float | None = None,
                        draws: int = 20000, seed: int = 0) -> dict:
    """The information-bound map (module docstring); every a/h on the grid for every location."""
    t0 = time.perf_counter()
    ep = ElasticParams.load(params_path)
    depths = sorted(check_depth_ratio(a, 'depth ratio a/h') for a in depth_ratios)
    true_locations = tuple(ep.truth_locations if locations is None
                           else [check_location(x, 'crack location') for x in locations])
    filters = tuple(ep.filter_locations)
    sensors = SensorSet.from_names(['hub'], None if hub_noise is None else {'hub': hub_noise})
    sigma = np.asarray(sensors.sigma, float)
    energy_scale = DEFAULT_RUN_REVS * STUDY_SAMPLES_PER_REV / samples_per_rev   # one rev -> one run
    modes = ep.filter
    base = reference_output(ep, None, sensors, samples_per_rev, modes)
    rng = np.random.default_rng(seed)
    z = norm.ppf(1.0 - TARGET_PFA)
    cells = []
    for a in depths:
        def whitened(x):
            s = reference_output(ep, ep.physical_crack(x, a), sensors, samples_per_rev, modes) - base
            return (s / sigma).ravel() * np.sqrt(energy_scale)
        cache = {x: whitened(x) for x in sorted(set(filters) | set(true_locations))}
        bank = np.vstack([np.zeros_like(cache[filters[0]])] + [cache[f] for f in filters])
        for x in true_locations:
            s = cache[x]
            d = float(np.linalg.norm(s))
            shares = ideal_classifier(bank, s, draws, rng)
            target = 1 + _nearest(filters, x)
            cells.append({
                'location': x, 'depth_ratio': a, 'deflection': d,
                'p_detect': float(norm.cdf(d - z)), 'p_identify': float(shares[target]),
                'identified_as': filters[target - 1],
                'shares': dict(zip(['undamaged'] + [f'crack_{f:.2f}' for f in filters],
                                   map(float, shares))),
                'expected_llr': dict(zip(['undamaged'] + [f'crack_{f:.2f}' for f in filters],
                                         (float(0.5 * np.sum((s - b) ** 2)) for b in bank)))})
    smallest = {}
    for x in true_locations:
        rows = [c for c in cells if c['location'] == x]
        det = [c['depth_ratio'] for c in rows if c['p_detect'] >= TARGET_PD]
        loc = [c['depth_ratio'] for c in rows if c['p_identify'] >= TARGET_PI]
        smallest[f'{x:g}'] = {'detected': min(det) if det else None,
                              'localised': min(loc) if loc else None}
    return {
        'method': 'information bound: ideal matched-filter classifier (module docstring)',
        'sensors': 'hub', 'sensor_sigma': sigma.tolist(), 'n_revs': DEFAULT_RUN_REVS,
        'samples_per_rev_signature': samples_per_rev, 'samples_per_rev_study': STUDY_SAMPLES_PER_REV,
        'modes': modes, 'crack': 'physical, blade 1, bank hypotheses at the true a/h',
        'targets': {'p_detect': TARGET_PD, 'p_false_alarm': TARGET_PFA, 'p_identify': TARGET_PI},
        'depth_ratios': depths, 'filter_locations': filters, 'draws': draws, 'seed': seed,
        'smallest_depth_ratio': smallest, 'cells': cells,
        'monte_carlo': None,   # the bank's Monte-Carlo map is not computed yet
        'timing_s': time.perf_counter() - t0}


# ------------------------------------------------------------------------ the bank's Monte Carlo
def bound_cell(bank_signals: np.ndarray, true_signal: np.ndarray, filters, location: float,
               draws: int, rng: np.random.Generator) -> dict:
    """The information bound of one true crack: whitened, flattened signals over one run (the
    bank's rows undamaged first, zero). p_detect at p_FA = TARGET_PFA, p_identify, the ML shares."""
    d = float(np.linalg.norm(true_signal))
    shares = ideal_classifier(bank_signals, true_signal, draws, rng)
    target = 1 + _nearest(filters, location)
    names = ['undamaged'] + [f'crack_{f:.2f}' for f in filters]
    return {'deflection': d, 'p_detect': float(norm.cdf(d - norm.ppf(1.0 - TARGET_PFA))),
            'p_identify': float(shares[target]),
            'shares': dict(zip(names, map(float, shares))),
            'expected_llr': dict(zip(names, (float(0.5 * np.sum((true_signal - b) ** 2))
                                             for b in bank_signals)))}


class _Bisection:
    """The first index of a ladder of n at which a monotone criterion passes: it lies in
    [lo, hi], hi = n meaning none passes; `mid` is the next index to evaluate."""

    def __init__(self, n: int):
        self.n, self.lo, self.hi = n, 0, n

    @property
    def done(self) -> bool:
        return self.lo >= self.hi

    @property
    def mid(self) -> int:
        return (self.lo + self.hi) // 2

    def update(self, passed: bool) -> None:
        if passed:
            self.hi = self.mid
        else:
            self.lo = self.mid + 1

    def result(self, ladder):
        return ladder[self.lo] if self.done and self.lo < self.n else None

    def range(self, ladder) -> list:
        """[the largest value known to fail (0: none), the smallest known to pass (None: none)]."""
        return [ladder[self.lo - 1] if self.lo > 0 else 0.0,
                ladder[self.hi] if self.hi < self.n else None]


def smallest_passing(ladder, passes):
    """Smallest value of the increasing `ladder` for which `passes(value)` holds, by bisection
    (`passes` assumed monotone: false below a threshold, true from it on); None if none passes.
    Evaluates about log2(len(ladder)) + 1 values."""
    bisection = _Bisection(len(ladder))
    while not bisection.done:
        bisection.update(bool(passes(ladder[bisection.mid])))
    return bisection.result(ladder)


class _MapCells:
    """The map's cells of one sensor set, computed once: Monte Carlo (disk cache) and bound."""

    def __init__(self, sensor_group, noise, params_path, runs, seed, draws, log):
        self.sensor_group, self.noise, self.params_path = sensor_group, noise, params_path
        self.runs, self.seed, self.draws, self.log = runs, seed, draws, log
        self.ep = ElasticParams.load(params_path)
        self.filters = tuple(self.ep.filter_locations)
        self.mc, self.bound, self.signals = {}, {}, {}
        self.cache = None

    def setup(self, a: float) -> ElasticBankSetup:
        return ElasticBankSetup(self.params_path, STUDY_SAMPLES_PER_REV, noise=self.noise,
                                sensor_group=self.sensor_group, depth_ratio=a)

    def _settings(self, a, x) -> dict:
        return {'version': MAP_VERSION, 'params': self.ep.as_dict(), 'sensors': self.sensor_group,
                'noise': self.noise, 'depth_ratio': a, 'location': x, 'runs': self.runs,
                'seed': self.seed}

    def _path(self, a, x):
        from hums_truth.cache import cache_dir
        from hums_truth.elastic.hypotheses import _source_hash
        text = json.dumps([_source_hash(), self._settings(a, x)], sort_keys=True, default=str)
        # beside the study's cells when their cache is redirected (hums bench --study times
        # the whole study from an empty cache, these cells included)
        folder = (Path(os.environ['HUMS_CELL_CACHE_DIR']) if os.environ.get('HUMS_CELL_CACHE_DIR')
                  else cache_dir()) / 'detectability'
        folder.mkdir(parents=True, exist_ok=True)
        return folder / f'{hashlib.sha256(text.encode()).hexdigest()[:20]}.json'

    def cell(self, a: float, x: float | None) -> dict:
        """The bank's Monte-Carlo cell of a/h = a, true location x (None: undamaged)."""
        if (a, x) in self.mc:
            return self.mc[(a, x)]
        path = self._path(a, x)
        out = None
        if path.exists():
            try:
                out = json.loads(path.read_text())
                out['cached'] = True
            except json.JSONDecodeError:          # a torn write: recompute
                out = None
        if out is None:
            digest = hashlib.sha256(json.dumps(self._settings(a, x), sort_keys=True,
                                               default=str).encode()).hexdigest()
            cell_seed = int(digest[:8], 16) % (2 ** 31)
            t = time.perf_counter()
            full = elastic_study_cell(x, runs=self.runs, seed=cell_seed, min_runs=self.runs,
                                      setup=self.setup(a))
            out = {k: full[k] for k in ('n_runs', 'p_fa', 'p_d', 'p_i', 'counts', 'mean_fitness',
                                        'correct_hypothesis', 'identified_model')}
            out.update({'seed': cell_seed, 'time_s': time.perf_counter() - t})
            tmp = path.with_suffix('.tmp')
            tmp.write_text(json.dumps(out))
            tmp.replace(path)
            out['cached'] = False
        self.mc[(a, x)] = out
        where = 'undamaged' if x is None else f'x/R {x:g}'
        cost = 'cached' if out['cached'] else f"{out['time_s']:.0f} s"
        self.log(f"[detectability] {self.sensor_group} a/h {a:g} {where}: p_FA {out['p_fa']} "
                 f"p_D {out['p_d']} p_I {out['p_i']} ({cost})")
        return out

    def _signal(self, a, x):
        """Whitened trimmed-output signature over one run (the filters' y* minus undamaged)."""
        key = (a, x)
        if key not in self.signals:
            setup = self.setup(a)
            sensors = setup.sensors
            base = reference_output(self.ep, None, sensors, STUDY_SAMPLES_PER_REV)
            s = reference_output(self.ep, setup.crack(self.ep, x), sensors, STUDY_SAMPLES_PER_REV) - base
            self.signals[key] = (s / np.asarray(sensors.sigma, float)).ravel() * np.sqrt(DEFAULT_RUN_REVS)
        return self.signals[key]

    def bound_at(self, a: float, x: float) -> dict:
        if (a, x) not in self.bound:
            true = self._signal(a, x)
            bank = np.vstack([np.zeros_like(true)] + [self._signal(a, f) for f in self.filters])
            rng = np.random.default_rng([self.seed, int(round(a * 1000)), int(round(x * 1000))])
            self.bound[(a, x)] = bound_cell(bank, true, self.filters, x, self.draws, rng)
        return self.bound[(a, x)]


def monte_carlo_map(sensor_groups=MAP_SENSORS, noise: dict | None = None, params_path=None,
                    depth_ratios=DEPTH_RATIOS, locations=MAP_LOCATIONS, runs: int = MAP_RUNS,
                    seed: int = 0, draws: int = 20000, budget_s: float | None = None,
                    cached_only: bool = False, log=None) -> dict:
    """The bank's crack detectability map beside the information bound of the same signals
    (module docstring). noise: sensor group -> sigma (default each group's nominal).

    The bisections of every (sensor set, location, criterion) advance together, level by level
    (the level most of them ask for next first), so every location gets its first answer from
    one bank: a level's five filters cost most (trims, linearizations), its cells little.
    budget_s: start no new level after this many seconds; cached_only: use only cells already on
    disk. Either may leave a search unresolved: its `range` [above, up to] says where the smallest
    a/h lies (up to None: above the evaluated levels, perhaps beyond the ladder)."""
    t0 = time.perf_counter()
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    noise = dict(noise or {})
    ladder = sorted(check_depth_ratio(a, 'depth ratio a/h') for a in depth_ratios)
    xs = tuple(check_location(x, 'crack location') for x in locations)
    maps = {g: _MapCells(g, noise.get(g), params_path, runs, seed, draws, log) for g in sensor_groups}

    def criterion(group, x, source, name):
        c = maps[group]
        if source == 'bank' and name == 'localised':
            return lambda a: c.cell(a, x)['p_i'] >= TARGET_PI
        if source == 'bank':
            return lambda a: c.cell(a, x)['p_d'] >= TARGET_PD and c.cell(a, None)['p_fa'] <= TARGET_PFA
        if name == 'localised':
            return lambda a: c.bound_at(a, x)['p_identify'] >= TARGET_PI
        return lambda a: c.bound_at(a, x)['p_detect'] >= TARGET_PD

    def available(group, x, source, a):
        """cached_only: a bank cell on disk; the bound where some bank cell of (x, a) is (its trims)."""
        if not cached_only:
            return True
        if source == 'bank':
            return all(maps[group]._path(a, loc).exists() for loc in (x, None))
        return any(m._path(a, x).exists() for m in maps.values())

    searches = {(g, x, src, name): (_Bisection(len(ladder)), criterion(g, x, src, name))
                for g in sensor_groups for x in xs for src in ('bank', 'bound')
                for name in ('localised', 'detected')}
    stopped = set()
    while True:
        active = [k for k, (b, _) in searches.items() if not b.done and k not in stopped]
        if not active:
            break
        wanted = {}
        for k in active:
            wanted.setdefault(searches[k][0].mid, []).append(k)
        mid = max(wanted, key=lambda m: (sum(k[2] == 'bank' for k in wanted[m]), len(wanted[m]), -m))
        if budget_s is not None and time.perf_counter() - t0 > budget_s:
            log(f'[detectability] budget of {budget_s:g} s spent: {len(active)} searches unresolved')
            break
        for k in sorted(wanted[mid], key=lambda k: (k[0], k[2] != 'bank', k[1])):
            bisection, passes = searches[k]
            if not available(k[0], k[1], k[2], ladder[mid]):
                stopped.add(k)
                continue
            bisection.update(bool(passes(ladder[mid])))
    out = {'method': "the crack bank's Monte-Carlo cells (hums_mmae.study.elastic) with physical "
                     'cracks, bisection on the a/h ladder; the information bound of the same '
                     'signals beside it', 'depth_ratios': ladder, 'locations': list(xs),
           'runs_per_cell': runs, 'seed': seed, 'draws': draws,
           'targets': {'p_detect': TARGET_PD, 'p_false_alarm': TARGET_PFA, 'p_identify': TARGET_PI},
           'sensors': {}}
    for group, cells in maps.items():
        sensors = cells.setup(None).sensors
        rows = {}
        for x in xs:
            row = {}
            for src in ('bank', 'bound'):
                row[src] = {'resolved': {}, 'range': {}}
                for name in ('localised', 'detected'):
                    b = searches[(group, x, src, name)][0]
                    row[src][name] = b.result(ladder)
                    row[src]['resolved'][name] = b.done
                    row[src]['range'][name] = b.range(ladder)
            evaluated = sorted(a for (a, loc) in cells.mc if loc == x)
            row['cells'] = {f'{a:g}': {**cells.mc[(a, x)],
                                       'p_fa_undamaged': cells.mc[(a, None)]['p_fa']
                                       if (a, None) in cells.mc else None,
                                       'bound': cells.bound_at(a, x)} for a in evaluated}
            rows[f'{x:g}'] = row
        out['sensors'][group] = {
            'channels': list(sensors.channels), 'sigma': sorted(set(sensors.sigma.tolist())),
            'undamaged': {f'{a:g}': cells.mc[(a, None)] for a in ladder if (a, None) in cells.mc},
            'smallest_depth_ratio': rows}
    out['complete'] = all(b.done for b, _ in searches.values())
    out['timing_s'] = time.perf_counter() - t0
    return out
