"""The resampled campaign (issue 31; docs/method.md 4.3, E35): many campaigns per aircraft from
one Monte Carlo of its single runs.

A full campaign (study/campaign.py `Campaigns.fly`) flies every run of its 60 flights through
the realistic truth (about 0.4-0.9 s a run on the loaded machine, the sub-bank's filtering about
0.01 s), so a campaign costs minutes and 200 per fault would cost days. Here an aircraft's runs
are flown once, as a **pool**:

- healthy runs (the truth undamaged), each with the log-likelihood profile (E21) of every
  fault's severity sub-bank on it;
- per fault, runs whose change is spread evenly over the campaign's range (the designed change
  times the truth's own severity spread, `run_fault_changes`), each with the actual change its
  blade had and its fault's profile, and runs at change 0 about the same reference trim.

A resampled campaign then builds each flight from pool runs: a run at the law's change c(t) > 0
draws its change as the truth does, c* = c(t) (1 + s U(-1, 1)) (s the truth's severity spread,
read from its fidelity), and takes the pool run of the fault whose actual change is nearest c*
among the pool runs of the run's own flight condition (the truth assigns an aircraft's
conditions to runs in turn, in a full campaign as in the pool: run r flies condition r mod 3;
the healthy estimates' means differ by condition, the lag damper's by 0.2 of its limit); a run
at c = 0 is a run of its condition drawn at random: before a damaged campaign's onset from the
fault's runs at change 0 about its reference trim (as a full campaign flies them), in a healthy
campaign from the healthy runs.
The flight's estimate sums its runs' profiles and takes E22-E23, and the trend and advisory are
the full campaign's own code (`Campaigns.track_fault`), so only the runs are resampled. The
approximation (E35, stated in docs/method.md 4.3): the runs of a campaign are independent given
their changes and flight conditions (the realistic truth draws each run's noise, gust, damper
temperature and severity spread from the run's own stream), the change is the nearest pool
run's of its condition (aircraft 1's pool: the largest gap between them 0.07-0.12 of the
limit, so at most half that off, against the runs' +-25 % spread), and campaigns of one
aircraft reuse its pool's runs (they are not independent draws of the aircraft's runs: the
pool's own sampling error is shared by all of them; the check against the full path and the
spread over aircraft, each with its own pool, show how much that matters, docs/method.md 4.3).
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.core.errors import ParameterError
from hums_mmae.study.campaign import Campaigns, CampaignSpec

POOL_FORMAT = 'hums-campaign-pool'
POOL_VERSION = 1
CHANGE_SPAN = 1.25          # pool runs' designed changes up to 1.25 x the limit (a flight at the
#                             limit draws up to 1.25 x it with the +-25 % spread)
CALIBRATION_RUNS = 30       # an aircraft's own healthy runs for its calibration (the demo's 30)
CALIBRATION_SEED = 0        # `hums calibrate --simulate`'s default seed


class PoolError(ValueError):
    """A pool file that is not one, or does not fit the campaign asked of it."""


def aircraft_setup(calibration_path):
    """The demo's bank (tools/options.py DEMO) with another aircraft's calibration."""
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.disturbance import disturbance_aware_setup
    from hums_mmae.study.rigid import sensor_set
    from hums_mmae.tools.options import DEMO
    setup = BankSetup(sensor_set(DEMO['sensors'], None), level=3,
                      calibration_path=str(calibration_path))
    return disturbance_aware_setup(setup, known_inputs=DEMO['known_inputs'],
                                   gust_model=DEMO['gust_model'])


def calibrate_aircraft(aircraft: int, out, runs: int = CALIBRATION_RUNS,
                       seed: int = CALIBRATION_SEED) -> Path:
    """The aircraft's own calibration for the demo's bank from `runs` simulated healthy runs
    (what `hums calibrate --simulate --truth realistic --aircraft A --runs 30 --sensors hub
    --hypotheses level --known-inputs rotor_speed --gust-model dryden` writes): a fielded
    aircraft is calibrated on its own healthy flights, not flown with another's."""
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.disturbance import disturbance_aware_setup
    from hums_mmae.study.rigid import sensor_set
    from hums_mmae.tools.calibrate import calibrate_command, write_calibration
    from hums_mmae.tools.options import DEMO
    setup = disturbance_aware_setup(BankSetup(sensor_set(DEMO['sensors'], None), level=3),
                                    known_inputs=DEMO['known_inputs'],
                                    gust_model=DEMO['gust_model'])
    cal = calibrate_command(setup, [], simulate=True, truth='realistic', aircraft=aircraft,
                            runs=runs, seed=seed, harmonics=8, min_runs=3)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return write_calibration(cal, out)


def build_pool(campaigns: Campaigns, aircraft: int, healthy_runs: int, runs_per_fault: int,
               seed: int, truth: str = 'realistic', log=print, zero_runs: int = 60) -> dict:
    """The aircraft's pool (module docstring): healthy runs with every fault's profile, and per
    fault `runs_per_fault` runs at designed changes evenly over [0, CHANGE_SPAN x limit] with
    their actual changes and profiles, and `zero_runs` at change 0 about its reference trim
    (add_zero_runs). Seeds: healthy `seed`, fault k `seed + 1 + k`, its zero runs
    `seed + 11 + k`."""
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.realistic import run_fault_changes
    from hums_truth.rigid.truth import simulate_truth
    if healthy_runs < 2 or runs_per_fault < 2:
        raise ParameterError(f'pool of {healthy_runs} healthy and {runs_per_fault} runs per '
                             'fault: at least 2 each')
    setup, params = campaigns.setup, campaigns.setup.params()
    fidelity = truth_spec(truth, setup.params_path)
    t0 = time.perf_counter()

    def fly(fault, n, s, changes=None):
        rec = simulate_truth(params, fault, setup.sensors, n_runs=n, n_revs=5,
                             samples_per_rev=setup.samples_per_rev, seed=s, fidelity=fidelity,
                             aircraft=aircraft, run_changes=changes)
        return rec, setup.inputs_from_record(rec, params)

    rec, u = fly(None, healthy_runs, seed)
    pool = {'aircraft': int(aircraft), 'truth': truth, 'seed': int(seed),
            'limits': dict(campaigns.limits),
            'grids': {f: list(g) for f, g in campaigns.estimator.grids.items()},
            'spread': severity_spread(fidelity),
            'healthy': {f: campaigns.estimator.profile(f, rec.z, u) for f in campaigns.limits},
            'faults': {}}
    log(f'aircraft {aircraft}: {healthy_runs} healthy runs, {time.perf_counter() - t0:.0f} s')
    for k, name in enumerate(campaigns.limits):
        fault = campaigns.reference_fault(name)
        designed = np.linspace(0.0, CHANGE_SPAN * campaigns.limits[name], runs_per_fault + 1)[1:]
        rec, u = fly(fault, runs_per_fault, seed + 1 + k, designed)
        actual = run_fault_changes(fault, fidelity, aircraft, seed + 1 + k, 0, runs_per_fault,
                                   designed)
        pool['faults'][name] = {'change': np.asarray(actual, float),
                                'profile': campaigns.estimator.profile(name, rec.z, u)}
        log(f'aircraft {aircraft}: {name} {runs_per_fault} runs, {time.perf_counter() - t0:.0f} s')
    add_zero_runs(pool, campaigns, zero_runs, seed, log)
    pool['build_s'] = time.perf_counter() - t0
    return pool


def add_zero_runs(pool: dict, campaigns: Campaigns, runs: int, seed: int, log=print) -> dict:
    """Per fault, `runs` runs at change 0 flown as a full campaign flies its flights before the
    onset: about the fault's reference trim with the blade's change 0 (simulate_truth's
    run_changes), seeds seed + 11 + k. A damaged campaign's run at c = 0 is drawn from these,
    not from the healthy runs (flown about the healthy trim): the two differ (aircraft 1, 90
    runs: the pitch link's 2-run flight estimate 0.114 +- 0.068 of its limit against
    0.099 +- 0.058), and mixing them put a step into the estimates at the onset that the full
    path does not have."""
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    setup, params = campaigns.setup, campaigns.setup.params()
    fidelity = truth_spec(pool['truth'], setup.params_path)
    t0 = time.perf_counter()
    for k, name in enumerate(campaigns.limits):
        rec = simulate_truth(params, campaigns.reference_fault(name), setup.sensors,
                             n_runs=runs, n_revs=5, samples_per_rev=setup.samples_per_rev,
                             seed=seed + 11 + k, fidelity=fidelity, aircraft=pool['aircraft'],
                             run_changes=np.zeros(runs))
        u = setup.inputs_from_record(rec, params)
        pool['faults'][name]['zero'] = campaigns.estimator.profile(name, rec.z, u)
        log(f"aircraft {pool['aircraft']}: {name} {runs} runs at change 0, "
            f'{time.perf_counter() - t0:.0f} s')
    pool['zero_runs'] = int(runs)
    return pool


def severity_spread(fidelity) -> float:
    """s of the truth's per-run severity spread c (1 + s U(-1, 1)) (0 when the effect is off)."""
    return float(fidelity['severity_spread']['spread']) if fidelity.on('severity_spread') else 0.0


def save_pool(pool: dict, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f'healthy__{f}': v for f, v in pool['healthy'].items()}
    for f, e in pool['faults'].items():
        arrays[f'change__{f}'] = e['change']
        arrays[f'profile__{f}'] = e['profile']
        if 'zero' in e:
            arrays[f'zero__{f}'] = e['zero']
    meta = {k: v for k, v in pool.items() if k not in ('healthy', 'faults')}
    meta.update(format=POOL_FORMAT, version=POOL_VERSION)
    tmp = path.with_name(path.name + '.tmp.npz')
    np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
    tmp.replace(path)
    return path


def load_pool(path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data['meta']))
            if meta.get('format') != POOL_FORMAT or meta.get('version') != POOL_VERSION:
                raise PoolError(f'{path}: not a {POOL_FORMAT} v{POOL_VERSION} file')
            pool = dict(meta, healthy={}, faults={})
            for key in data.files:
                kind, _, name = key.partition('__')
                if kind == 'healthy':
                    pool['healthy'][name] = data[key]
                elif kind in ('change', 'profile', 'zero'):
                    pool['faults'].setdefault(name, {})[kind] = data[key]
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, PoolError):
            raise
        raise PoolError(f'{path}: not a readable campaign pool ({exc})') from None
    return pool


class ResampledCampaigns:
    """Campaigns of one aircraft resampled from its pool (module docstring); fly(spec, seed)
    returns what Campaigns.fly does (per flight its estimate, the trend, the advisory)."""

    def __init__(self, pool: dict, campaigns: Campaigns):
        from hums_truth.fidelity import truth_spec
        from hums_truth.rigid.realistic import _flight_of_runs
        if {f: list(g) for f, g in campaigns.estimator.grids.items()} != pool['grids']:
            raise PoolError('the pool was built on other severity grids than these campaigns')
        self.pool, self.campaigns = pool, campaigns
        fidelity = truth_spec(pool['truth'], campaigns.setup.params_path)
        # the flight condition of every run as the truth assigns them (in turn, from run 0):
        # a campaign's run r is drawn among the pool runs of its own condition (E35)
        self.conditions = lambda n: _flight_of_runs(fidelity, 0, n)
        some = next(iter(pool['healthy'].values()))
        self._healthy = self._by_condition(self.conditions(some.shape[0]))
        self._faults, self._zero = {}, {}
        for f, e in pool['faults'].items():
            cond = self.conditions(e['change'].size)
            self._faults[f] = {k: idx[np.argsort(e['change'][idx])]
                               for k, idx in self._by_condition(cond).items()}
            if 'zero' not in e:
                raise PoolError(f'the pool has no runs of {f} at change 0 (add_zero_runs)')
            self._zero[f] = self._by_condition(self.conditions(e['zero'].shape[0]))

    @staticmethod
    def _by_condition(cond) -> dict:
        return {int(k): np.flatnonzero(cond == k) for k in np.unique(cond)}

    def _healthy_runs(self, conditions, rng, sets=None) -> np.ndarray:
        """A random run of each run's flight condition (indices) among `sets` (by condition;
        default the healthy runs)."""
        sets = self._healthy if sets is None else sets
        draw = rng.random(conditions.size)
        idx = np.empty(conditions.size, dtype=int)
        for k, runs in self._by_condition(conditions).items():
            if k not in sets:
                raise PoolError(f'flight condition {k} has no runs at change 0 in the pool')
            hk = sets[k]
            idx[runs] = hk[np.minimum((draw[runs] * hk.size).astype(int), hk.size - 1)]
        return idx

    def draw_runs(self, name: str, changes, rng, conditions=None) -> np.ndarray:
        """(runs, G) profiles of fault `name`'s sub-bank for runs at the law's changes and
        flight conditions (default: the truth's, in turn from run 0): E35's pool run of the
        same condition nearest to c (1 + s U), or at c = 0 a random run of it at change 0
        about the fault's reference trim (add_zero_runs: as the full path flies them)."""
        e = self.pool['faults'][name]
        changes = np.asarray(changes, dtype=float)
        conditions = self.conditions(changes.size) if conditions is None else \
            np.asarray(conditions)
        target = changes * (1.0 + self.pool['spread'] * rng.uniform(-1.0, 1.0, changes.size))
        out = e['zero'][self._healthy_runs(conditions, rng, self._zero[name])]
        for k, runs in self._by_condition(conditions).items():
            runs = runs[changes[runs] > 0]
            if not runs.size:
                continue
            order = self._faults[name].get(k)
            if order is None or not order.size:
                raise PoolError(f'flight condition {k} has no {name} runs in the pool')
            pool_c = e['change'][order]
            t = target[runs]
            right = np.minimum(np.searchsorted(pool_c, t), pool_c.size - 1)
            left = np.maximum(right - 1, 0)
            nearest = np.where(np.abs(t - pool_c[left]) <= np.abs(pool_c[right] - t), left, right)
            out[runs] = e['profile'][order[nearest]]
        return out

    def fly(self, spec: CampaignSpec, seed: int = 0) -> dict:
        if spec.aircraft != self.pool['aircraft'] or spec.truth != self.pool['truth']:
            raise PoolError(f"campaign of aircraft {spec.aircraft} ({spec.truth}) from the pool "
                            f"of aircraft {self.pool['aircraft']} ({self.pool['truth']})")
        t0 = time.perf_counter()
        c = self.campaigns
        rng = np.random.default_rng([seed, spec.aircraft])
        hours = spec.flight_times()
        n_f, k = hours.size, spec.runs_per_flight
        healthy = spec.fault in (None, 'none')
        out = {'spec': dataclasses.asdict(spec), 'seed': seed, 'hours': hours.tolist(),
               'faults': {}, 'path': 'resampled'}
        if healthy:
            # each run a healthy pool run of its flight condition, the same for every sub-bank
            idx = self._healthy_runs(self.conditions(n_f * k), rng)
            for name in c.limits:
                ll = self.pool['healthy'][name][idx].reshape(n_f, k, -1).sum(axis=1)
                out['faults'][name] = c.track_fault(name, ll, hours, spec, None)
        else:
            growth = spec.growth(c.limits[spec.fault])
            changes = growth.change(np.repeat(hours, k))
            ll = self.draw_runs(spec.fault, changes, rng).reshape(n_f, k, -1).sum(axis=1)
            out['faults'][spec.fault] = c.track_fault(spec.fault, ll, hours, spec, growth)
        out['advisory'] = any(e['advisory'] for e in out['faults'].values())
        out['timing_s'] = {'total': time.perf_counter() - t0}
        return out


def change_coverage(pool: dict, name: str, limit_fraction: float = CHANGE_SPAN) -> dict:
    """How densely the pool's actual changes cover [0, limit_fraction x limit]: the largest gap
    between neighbouring runs, as a fraction of the limit (E35's nearest-run error is at most
    half of it)."""
    lim = pool['limits'][name]
    c = np.sort(np.concatenate([[0.0], pool['faults'][name]['change']]))
    c = c[c <= limit_fraction * lim + 1e-12]
    return {'runs': int(pool['faults'][name]['change'].size),
            'largest_gap_over_limit': float(np.max(np.diff(c)) / lim) if c.size > 1 else None,
            'max_change_over_limit': float(pool['faults'][name]['change'].max() / lim)}



def pool_path(pool_dir, aircraft: int, healthy_runs: int, runs_per_fault: int, seed: int) -> Path:
    return Path(pool_dir) / f'pool_aircraft{aircraft}_s{seed}_h{healthy_runs}_m{runs_per_fault}.npz'


def aircraft_campaigns(aircraft: int, pool_dir, settings=None, log=print) -> Campaigns:
    """The campaigns' bank for an aircraft: the demo's, with the shipped calibration for aircraft
    1 (the demo aircraft) and the aircraft's own for any other (calibrate_aircraft, kept in
    pool_dir)."""
    if aircraft == 1:
        return Campaigns(settings=settings)
    cal = Path(pool_dir) / f'cal_aircraft{aircraft}.json'
    if not cal.is_file():
        log(f'aircraft {aircraft}: calibrating on {CALIBRATION_RUNS} simulated healthy runs '
            f'(seed {CALIBRATION_SEED}) -> {cal}')
        calibrate_aircraft(aircraft, cal)
    return Campaigns(setup=aircraft_setup(cal), settings=settings)


def aircraft_pool(aircraft: int, pool_dir, healthy_runs: int, runs_per_fault: int, seed: int,
                  settings=None, log=print) -> ResampledCampaigns:
    """The aircraft's resampled campaigns: its pool from pool_dir, built (and kept) when absent."""
    c = aircraft_campaigns(aircraft, pool_dir, settings, log)
    path = pool_path(pool_dir, aircraft, healthy_runs, runs_per_fault, seed)
    if path.is_file():
        pool = load_pool(path)
    else:
        log(f'aircraft {aircraft}: flying its pool ({healthy_runs} healthy runs, '
            f'{runs_per_fault} per fault, seed {seed}) -> {path}')
        pool = build_pool(c, aircraft, healthy_runs, runs_per_fault, seed, log=log)
        save_pool(pool, path)
    return ResampledCampaigns(pool, c)


def binomial(k: int, n: int, level: float = 0.95) -> dict:
    """A rate k / n with its binomial standard error and the Clopper-Pearson interval."""
    from scipy.stats import beta
    p = k / n if n else float('nan')
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return {'k': int(k), 'n': int(n), 'rate': p,
            'se': float(np.sqrt(p * (1 - p) / n)) if n else None, 'ci95': [lo, hi]}


def resampled_stats(by_aircraft: dict, fault: str) -> dict:
    """The goal's figures over every aircraft's campaigns: in time (lead >= 0.2 of the life
    from onset to limit) or, healthy, any advisory; the rate with its binomial s.e. and 95 %
    interval, per aircraft, and the lead's and advisory hours' spread."""
    from hums_mmae.study.campaign import campaign_stats
    per = {a: campaign_stats(rs, fault) for a, rs in by_aircraft.items() if rs}
    every = [r for rs in by_aircraft.values() for r in rs]
    out = {'fault': fault, 'aircraft': sorted(per), 'per_aircraft': per}
    if fault in (None, 'none'):
        out['advisory'] = binomial(sum(r['advisory'] for r in every), len(every))
        out['by_fault'] = {f: binomial(sum(r['faults'][f]['advisory'] for r in every), len(every))
                           for f in every[0]['faults']} if every else {}
        out['advisory_rate_per_aircraft'] = {a: s['advisory_rate'] for a, s in per.items()}
        return out
    entries = [r['faults'][fault] for r in every]
    out['in_time'] = binomial(sum(e['in_time'] for e in entries), len(entries))
    out['in_time_rate_per_aircraft'] = {a: s['in_time_rate'] for a, s in per.items()}
    leads = np.array([e['lead_fraction'] for e in entries if e['lead_fraction'] is not None])
    out['never_advised'] = int(sum(e['lead_fraction'] is None for e in entries))
    if leads.size:
        out['lead_fraction'] = {'mean': float(leads.mean()), 'sd': float(leads.std(ddof=1))
                                if leads.size > 1 else 0.0,
                                'min': float(leads.min()), 'p05': float(np.quantile(leads, 0.05)),
                                'p10': float(np.quantile(leads, 0.1)),
                                'median': float(np.median(leads)), 'max': float(leads.max())}
    hours = np.array([e['advisory_hours'] for e in entries if e['advisory_hours'] is not None])
    if hours.size:
        out['advisory_hours'] = {'mean': float(hours.mean()), 'sd': float(hours.std(ddof=1))
                                 if hours.size > 1 else 0.0,
                                 'quantiles_10_50_90': np.quantile(hours, [0.1, 0.5, 0.9]).tolist()}
    return out


def run_resampled(spec: CampaignSpec, aircraft, campaigns: int, seed: int = 0, out=None,
                  log=print, settings=None, healthy_runs: int = 240, runs_per_fault: int = 160,
                  pool_seed: int = 9100, pool_dir=None, prediction: bool = True) -> dict:
    """`hums campaign --path resampled`: `campaigns` resampled campaigns per aircraft (seeds
    seed, seed + 1, ...), each aircraft's pool built once (kept in pool_dir, default
    OUT/pools); campaign.json as the full path's with the goal's figures over the aircraft
    (resampled_stats)."""
    from hums_mmae.study.campaign import summarize
    t0 = time.perf_counter()
    pool_dir = Path(pool_dir if pool_dir is not None
                    else (Path(out) / 'pools' if out is not None else 'pools'))
    by_aircraft, first_c = {}, None
    for a in aircraft:
        flyer = aircraft_pool(int(a), pool_dir, healthy_runs, runs_per_fault, pool_seed,
                              settings, log)
        first_c = first_c or flyer.campaigns
        s = dataclasses.replace(spec, aircraft=int(a))
        by_aircraft[int(a)] = [flyer.fly(s, seed + i) for i in range(campaigns)]
        log(f'aircraft {a}: {campaigns} campaigns, {time.perf_counter() - t0:.0f} s')
    results = [r for rs in by_aircraft.values() for r in rs]
    stats = resampled_stats(by_aircraft, spec.fault)
    timing = {'total': time.perf_counter() - t0,
              'per_campaign': (time.perf_counter() - t0) / max(len(results), 1)}
    summary = summarize(spec, results, first_c, stats, timing, out, prediction)
    summary['path'] = {'name': 'resampled', 'equation': 'E35', 'healthy_runs': healthy_runs,
                       'runs_per_fault': runs_per_fault, 'pool_seed': pool_seed,
                       'pool_dir': str(pool_dir)}
    if out is not None:
        (Path(out) / 'campaign.json').write_text(json.dumps(summary, indent=1))
    return summary
