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
The flight's estimate combines its runs' profiles (E21's sum, or E49: tr.combine_flight_runs)
and takes E22-E23, and the trend and advisory are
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

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_mmae.core.errors import ParameterError
from hums_mmae.study.campaign import RUN_REVS, Campaigns, CampaignSpec

POOL_FORMAT = 'hums-campaign-pool'
POOL_VERSION = 1
CHANGE_SPAN = 1.25          # pool runs' designed changes up to 1.25 x the limit (a flight at the
#                             limit draws up to 1.25 x it with the +-25 % spread)
CALIBRATION_RUNS = 30       # an aircraft's own healthy runs for its calibration (the demo's 30)
CALIBRATION_SEED = 0        # `hums calibrate --simulate`'s default seed


class PoolError(ValueError):
    """A pool file that is not one, or does not fit the campaign asked of it."""


def demo_sensors() -> str:
    """The demo's sensor set (tools/options.py DEMO), the campaigns' default: 'hub'."""
    from hums_mmae.tools.options import DEMO
    return ','.join(DEMO['sensors'])


def check_sensors(sensors: str) -> str:
    """A campaign's sensor set, comma separated from tip, hub, accel (SensorSet.from_names
    names a bad one), in the sensors' own order (SENSOR_NAMES): one set, one file name."""
    from hums_sensors import SensorSet
    from hums_sensors.sensors import SENSOR_NAMES
    names = [n.strip() for n in str(sensors).split(',') if n.strip()]
    if not names:
        raise ValueError(f'sensors {sensors!r}: comma separated, from {", ".join(SENSOR_NAMES)}')
    SensorSet.from_names(names)                 # SensorError names an unknown one
    return ','.join(sorted(set(names), key=SENSOR_NAMES.index))


def _demo_bank(sensors: str, calibration_path=None):
    """The demo's disturbance-aware bank (tools/options.py DEMO: level-3 hypotheses, the tacho's
    rotor speed a known input, the gust's shaping states) on `sensors`."""
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.disturbance import disturbance_aware_setup
    from hums_mmae.study.rigid import sensor_set
    from hums_mmae.tools.options import DEMO
    setup = BankSetup(sensor_set(sensors, None), level=3,
                      calibration_path=None if calibration_path is None else str(calibration_path))
    return disturbance_aware_setup(setup, known_inputs=DEMO['known_inputs'],
                                   gust_model=DEMO['gust_model'])


def aircraft_setup(calibration_path, sensors: str | None = None):
    """The demo's bank (tools/options.py DEMO) with another aircraft's calibration, on the
    demo's sensors or on `sensors` (the calibration's own: BankSetup refuses another)."""
    return _demo_bank(demo_sensors() if sensors is None else check_sensors(sensors),
                      calibration_path)


def calibrate_aircraft(aircraft: int, out, runs: int = CALIBRATION_RUNS,
                       seed: int = CALIBRATION_SEED, sensors: str | None = None) -> Path:
    """The aircraft's own calibration for the demo's bank from `runs` simulated healthy runs
    (what `hums calibrate --simulate --truth realistic --aircraft A --runs 30 --sensors hub
    --hypotheses level --known-inputs rotor_speed --gust-model dryden` writes; `sensors` for
    another set): a fielded aircraft is calibrated on its own healthy flights, not flown with
    another's."""
    from hums_mmae.tools.calibrate import calibrate_command, write_calibration
    setup = _demo_bank(demo_sensors() if sensors is None else check_sensors(sensors))
    cal = calibrate_command(setup, [], simulate=True, truth='realistic', aircraft=aircraft,
                            runs=runs, seed=seed, harmonics=8, min_runs=3)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return write_calibration(cal, out)


def build_pool(campaigns: Campaigns, aircraft: int, healthy_runs: int, runs_per_fault: int,
               seed: int, truth: str = 'realistic', log=print, zero_runs: int = 60) -> dict:
    """The aircraft's pool (module docstring): healthy runs with every fault's profile, and per
    fault `runs_per_fault` runs at designed changes evenly over [0, CHANGE_SPAN x limit] with
    their actual changes and profiles, and `zero_runs` at change 0 about its reference trim
    (add_zero_runs); every run's classical features (E43) and E36's innovation features (E46)
    beside, and the bank's calibration runs' (new_classical_section). Seeds: pool_flights."""
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.realistic import run_fault_changes
    if healthy_runs < 2 or runs_per_fault < 2:
        raise ParameterError(f'pool of {healthy_runs} healthy and {runs_per_fault} runs per '
                             'fault: at least 2 each')
    fidelity = truth_spec(truth, campaigns.setup.params_path)
    t0 = time.perf_counter()
    pool = {'aircraft': int(aircraft), 'truth': truth, 'seed': int(seed),
            'sensors': ','.join(campaigns.setup.sensors.names),
            'limits': dict(campaigns.limits),
            'grids': {f: list(g) for f, g in campaigns.estimator.grids.items()},
            'spread': severity_spread(fidelity), 'healthy': {}, 'faults': {}}
    classical = new_classical_section(campaigns, log)
    for key, name, fault, n, s, designed in pool_flights(campaigns, healthy_runs,
                                                         runs_per_fault, seed):
        rec, u = _fly(campaigns, pool, fault, n, s, designed)
        _add_run_features(classical, key, campaigns, rec, u)
        if name is None:
            pool['healthy'] = {f: campaigns.estimator.profile(f, rec.z, u)
                               for f in campaigns.limits}
        else:
            actual = run_fault_changes(fault, fidelity, aircraft, s, 0, n, designed)
            pool['faults'][name] = {'change': np.asarray(actual, float),
                                    'profile': campaigns.estimator.profile(name, rec.z, u)}
        log(f'aircraft {aircraft}: {key} {n} runs, {time.perf_counter() - t0:.0f} s')
    add_zero_runs(pool, campaigns, zero_runs, seed, log, classical)
    pool['classical'] = classical
    pool['build_s'] = time.perf_counter() - t0
    return pool


def pool_flights(campaigns: Campaigns, healthy_runs: int, runs_per_fault: int, seed: int,
                 zero_runs: int | None = None) -> list:
    """The truth calls of a pool, in flying order: (key, fault name or None, the truth's fault,
    runs, seed, run changes): the healthy runs (`seed`), each fault's runs at designed changes
    evenly over (0, CHANGE_SPAN x limit] (seed + 1 + k) and, with zero_runs, its runs at
    change 0 about its reference trim (zero_flights). build_pool flies them, and
    add_classical_features again for an older pool (a truth run is its seed's)."""
    out = [('healthy', None, None, int(healthy_runs), int(seed), None)]
    for k, name in enumerate(campaigns.limits):
        designed = np.linspace(0.0, CHANGE_SPAN * campaigns.limits[name], runs_per_fault + 1)[1:]
        out.append((f'fault.{name}', name, campaigns.reference_fault(name), int(runs_per_fault),
                    int(seed) + 1 + k, designed))
    return out + (zero_flights(campaigns, zero_runs, seed) if zero_runs is not None else [])


def zero_flights(campaigns: Campaigns, runs: int, seed: int) -> list:
    """pool_flights' runs at change 0 (add_zero_runs): fault k's at seed + 11 + k."""
    return [(f'zero.{name}', name, campaigns.reference_fault(name), int(runs),
             int(seed) + 11 + k, np.zeros(int(runs))) for k, name in enumerate(campaigns.limits)]


def _fly(campaigns: Campaigns, pool: dict, fault, runs: int, seed: int, changes=None) -> tuple:
    """(record, known inputs) of one truth call of the pool's aircraft and truth."""
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    setup, params = campaigns.setup, campaigns.setup.params()
    rec = simulate_truth(params, fault, setup.sensors, n_runs=runs, n_revs=RUN_REVS,
                         samples_per_rev=setup.samples_per_rev, seed=seed,
                         fidelity=truth_spec(pool['truth'], setup.params_path),
                         aircraft=pool['aircraft'], run_changes=changes)
    return rec, setup.inputs_from_record(rec, params)


def add_zero_runs(pool: dict, campaigns: Campaigns, runs: int, seed: int, log=print,
                  classical: dict | None = None) -> dict:
    """Per fault, `runs` runs at change 0 flown as a full campaign flies its flights before the
    onset: about the fault's reference trim with the blade's change 0 (simulate_truth's
    run_changes), seeds seed + 11 + k. A damaged campaign's run at c = 0 is drawn from these,
    not from the healthy runs (flown about the healthy trim): the two differ (aircraft 1, 90
    runs: the pitch link's 2-run flight estimate 0.114 +- 0.068 of its limit against
    0.099 +- 0.058), and mixing them put a step into the estimates at the onset that the full
    path does not have. With `classical` (a pool's classical section), their features too."""
    t0 = time.perf_counter()
    for key, name, fault, n, s, changes in zero_flights(campaigns, runs, seed):
        rec, u = _fly(campaigns, pool, fault, n, s, changes)
        pool['faults'][name]['zero'] = campaigns.estimator.profile(name, rec.z, u)
        if classical is not None:
            _add_run_features(classical, key, campaigns, rec, u)
        log(f"aircraft {pool['aircraft']}: {name} {runs} runs at change 0, "
            f'{time.perf_counter() - t0:.0f} s')
    pool['zero_runs'] = int(runs)
    return pool


def add_classical_features(pool: dict, campaigns: Campaigns, log=print,
                           check_runs: int = 2) -> dict:
    """An older pool (without the classical section, or with one without E46's innovation
    features) given it: its truth runs flown again with the pool's own seeds (pool_flights: the
    truth draws a run from its seed, so these are the pool's runs) for their features alone
    (classical and innovation), the calibration runs' beside. The cost is the
    pool's truth runs again, nearly all of a pool's cost (the sub-banks' filtering is about
    1 % of it), and the campaigns stay paired with the bank's figures already measured on the
    pool. That they are the same runs is checked: the first `check_runs` runs of every call
    are filtered again and must give the stored profiles (to 1e-6 of their range), and the
    classical features already stored (a pool given E43's before E46) must be given again, or
    PoolError."""
    t0 = time.perf_counter()
    stored_classical = pool.get('classical', {}).get('features', {})
    classical = new_classical_section(campaigns, log)
    calls = pool_flights(campaigns, next(iter(pool['healthy'].values())).shape[0],
                         next(iter(pool['faults'].values()))['change'].size, pool['seed'],
                         pool.get('zero_runs'))
    for key, name, fault, n, s, changes in calls:
        rec, u = _fly(campaigns, pool, fault, n, s, changes)
        _add_run_features(classical, key, campaigns, rec, u)
        kind, _, fname = key.partition('.')
        check = name or next(iter(campaigns.limits))
        stored = (pool['healthy'][check] if kind == 'healthy' else
                  pool['faults'][fname]['profile' if kind == 'fault' else 'zero'])[:check_runs]
        k = stored.shape[0]
        again = campaigns.estimator.profile(check, rec.z[:k], None if u is None else u[:k])
        if not np.allclose(again, stored, rtol=0.0, atol=1e-6 * max(np.ptp(stored), 1.0)):
            raise PoolError(f"{key}: the truth flown again with the pool's seed {s} is not the "
                            "pool's runs (its profiles differ): rebuild the pool")
        if key in stored_classical and not np.allclose(
                classical['features'][key], stored_classical[key], rtol=1e-9, atol=0.0,
                equal_nan=True):
            raise PoolError(f"{key}: the truth flown again with the pool's seed {s} gives other "
                            'classical features than the pool keeps: rebuild the pool')
        log(f"aircraft {pool['aircraft']}: {key} {n} runs flown again for their features, "
            f'{time.perf_counter() - t0:.0f} s')
    pool['classical'] = classical
    return pool


def run_classical_features(campaigns: Campaigns, rec) -> tuple:
    """(features (runs, p), speed (runs, 1)) of a truth record's runs for the classical
    trend (E43): the classical detector's features (core/classical.py run_features, its
    default harmonics and window; NaN for a run with a missing sample in the window) and its
    regressor, the tacho's mean rotor speed deviation (study/classical.py)."""
    from hums_mmae.core.classical import DEFAULT_HARMONICS, complete_runs, run_features
    from hums_mmae.study.classical import tacho_speed_deviation
    setup = campaigns.setup
    f = run_features(rec.z, setup.samples_per_rev, DEFAULT_HARMONICS)
    f[~complete_runs(rec.z, setup.samples_per_rev)] = np.nan
    return f, tacho_speed_deviation(rec, setup.params().rotor_speed)


def run_innovation_features(campaigns: Campaigns, rec, u) -> np.ndarray:
    """(runs, p) E36's features of a truth record's runs for E46: the harmonics 0..H of the
    TSA of the bank's baseline filter's whitened innovations (its known inputs u and gust
    states applied, the bank's own start), over the samples the bank accepted; NaN for a run
    whose average misses a phase (core/innovation_decision.innovation_features)."""
    from hums_mmae.core.innovation_decision import innovation_features
    setup = campaigns.setup
    hist = setup.bank().run(rec.z, store_residuals=True, u=u,
                            u_history=setup.history_from_record(rec))
    return innovation_features(hist.norm_residual[:, :, 0, :], hist.phase, setup.samples_per_rev,
                               used=hist.rejected == 0)


def _add_run_features(classical: dict, key: str, campaigns: Campaigns, rec, u) -> None:
    """A truth call's runs' classical features and speed (E43) and innovation features (E46)
    into a pool's classical section under `key`."""
    classical['features'][key], classical['speed'][key] = run_classical_features(campaigns, rec)
    classical['innovation'][key] = run_innovation_features(campaigns, rec, u)


def calibration_provenance(campaigns: Campaigns) -> dict:
    """The simulated healthy runs the campaigns' bank was calibrated on (its calibration
    file's provenance: aircraft, seed, runs, revolutions, truth), so that the classical trend
    learns mu and C_s from the very runs the bank's calibration learnt from (E43)."""
    path = campaigns.setup.calibration_path
    if not path:
        raise PoolError("the classical trend learns from the bank's calibration runs: the bank "
                        'has no calibration')
    cal = json.loads(Path(path).read_text())
    provs = [r.get('provenance') or {} for r in cal.get('regimes', [])]
    keys = ('source', 'aircraft', 'seed', 'runs', 'revs_per_run', 'truth_fidelity')
    picked = {tuple(p.get(k) for k in keys) for p in provs}
    if len(picked) != 1 or provs[0].get('source') != 'simulated':
        raise PoolError(f"{path}: the classical trend re-flies the calibration's simulated "
                        'runs; this calibration was not learnt from one set of simulated runs')
    return {k: provs[0][k] for k in keys[1:]} | {'fidelity': provs[0].get('fidelity'),
                                                'path': str(path)}


def new_classical_section(campaigns: Campaigns, log=print) -> dict:
    """A pool's classical section (E43, E44, E46) with the classical and innovation features of
    the bank's calibration runs, re-flown (calibration_provenance; their truth checked against
    the calibration's)."""
    from hums_mmae.core.classical import DEFAULT_HARMONICS
    from hums_mmae.core.innovation_decision import INNOVATION_HARMONICS
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    prov = calibration_provenance(campaigns)
    setup = campaigns.setup
    fidelity = truth_spec(prov['truth_fidelity'], setup.params_path)
    if prov['fidelity'] is not None and fidelity.as_dict() != prov['fidelity']:
        raise PoolError(f"{prov['path']}: calibrated on another {prov['truth_fidelity']} truth "
                        'than this one: its runs cannot be re-flown')
    t0 = time.perf_counter()
    rec = simulate_truth(setup.params(), None, setup.sensors, n_runs=int(prov['runs']),
                         n_revs=int(prov['revs_per_run']),
                         samples_per_rev=setup.samples_per_rev, seed=int(prov['seed']),
                         fidelity=fidelity, aircraft=int(prov['aircraft']))
    section = {'harmonics': DEFAULT_HARMONICS, 'window_revs': None,
               'innovation_harmonics': INNOVATION_HARMONICS,
               'calibration': {k: v for k, v in prov.items() if k != 'fidelity'},
               'features': {}, 'speed': {}, 'innovation': {}}
    _add_run_features(section, 'calibration', campaigns, rec,
                      setup.inputs_from_record(rec, setup.params()))
    log(f"aircraft {prov['aircraft']}: the calibration's {prov['runs']} healthy runs (seed "
        f"{prov['seed']}) re-flown for the classical and innovation trends, "
        f'{time.perf_counter() - t0:.0f} s')
    return section


def classical_severity(pool: dict, campaigns: Campaigns):
    """E43's estimator of the pool's aircraft (core/classical_trend.ClassicalSeverity): the
    classical detector's fit (mu, the tacho speed regressed out, the shrunk C_s) on the
    features of the bank's calibration runs kept in the pool, the signatures the bank's
    hypotheses' (study/classical.model_signatures), scaled to their changes."""
    from hums_mmae.core.classical import ClassicalDetector
    from hums_mmae.core.classical_trend import ClassicalSeverity
    from hums_mmae.study.classical import model_signatures
    setup, cl = campaigns.setup, pool['classical']
    detector = ClassicalDetector(model_signatures(setup.models()), setup.samples_per_rev,
                                 channels=setup.sensors.channels, harmonics=cl['harmonics'],
                                 window_revs=cl['window_revs'], baseline_name=setup.names[0])
    f, speed = cl['features']['calibration'], cl['speed']['calibration']
    keep = np.all(np.isfinite(f), axis=1)
    detector.fit_features(f[keep], speed[keep], incomplete_dropped=int(np.sum(~keep)))
    missing = set(campaigns.limits) - set(detector.names[1:])
    if missing:
        raise PoolError(f'the bank has no hypothesis of {", ".join(sorted(missing))}: no '
                        'classical signature')
    return ClassicalSeverity(detector, sv.bank_references(setup))


def innovation_severity(pool: dict, campaigns: Campaigns):
    """E46's estimator of the pool's aircraft (core/classical_trend.InnovationSeverity): E37's
    mu and shrunk covariance learnt on the innovation features of the bank's calibration runs
    kept in the pool (the runs the bank and E43 learn from), the signatures E36's of the bank's
    hypotheses through its baseline filter over a run of the pool's revolutions
    (innovation_signatures), scaled to their changes."""
    from hums_mmae.core.classical_trend import InnovationSeverity
    from hums_mmae.core.innovation_decision import innovation_signatures
    setup, cl = campaigns.setup, pool['classical']
    f = cl['innovation']['calibration']
    revs = int(cl['calibration'].get('revs_per_run') or RUN_REVS)
    if revs != RUN_REVS:
        raise PoolError(f'the calibration runs have {revs} revolutions, the pool runs '
                        f'{RUN_REVS}: E46\'s features of the two are not alike')
    signatures = innovation_signatures(setup.bank(), setup.samples_per_rev, RUN_REVS,
                                       cl.get('innovation_harmonics', 2),
                                       warm_start_revs=setup.warm_start_revs)
    return InnovationSeverity.learn(f, signatures, setup.names[1:], sv.bank_references(setup))


def signature_linearity(campaigns: Campaigns, severity) -> dict:
    """E43's expected change at each grid change of every fault's severity sub-bank, its
    signature the sub-bank's own model there (y*(c) - y*(0), the truth's change in the model
    family): where the signature is not linear in the change, E43 (the signature at the bank's
    change) is biased; per fault the grid, E43's mean there and the bias over the limit."""
    from hums_mmae.core.classical import harmonic_coefficients
    out = {}
    for name, lim in campaigns.limits.items():
        models = campaigns.estimator.sub_setup(name).models()
        base = np.asarray(models[0].y0)
        shifts = np.stack([harmonic_coefficients(np.asarray(m.y0) - base,
                                                 severity.detector.harmonics).ravel()
                           for m in models])
        grid = np.asarray(campaigns.estimator.grids[name])
        mean = severity.mean_estimate(shifts)[:, severity.faults.index(name)]
        out[name] = {'grid': grid.tolist(), 'expected_estimate': mean.tolist(),
                     'bias_over_limit': ((mean - grid) / lim).tolist(),
                     'bank_change': severity.bank_changes[name]}
    return out


def innovation_linearity(campaigns: Campaigns, severity) -> dict:
    """E46's expected change at each grid change of every fault's severity sub-bank: the
    sub-bank's own models' innovation signatures through its baseline filter (grid point 0,
    the bank's baseline) as the runs' mean shift (E46 is linear in the features, so its mean
    is E46 of the shift); where the signature is not linear in the change E46 is biased. Per
    fault the grid, E46's mean there and the bias over the limit."""
    from hums_mmae.core.innovation_decision import innovation_signatures
    out = {}
    for name, lim in campaigns.limits.items():
        sub = campaigns.estimator.sub_setup(name)
        shifts = innovation_signatures(campaigns.estimator.bank(name), sub.samples_per_rev,
                                       RUN_REVS, warm_start_revs=sub.warm_start_revs)
        shifts = np.vstack([np.zeros(shifts.shape[1]), shifts])       # grid point 0 itself
        j = severity.faults.index(name)
        mean = (severity.run_estimates(severity.mean + shifts)[0] -
                severity.run_estimates(severity.mean[None])[0])[:, j]
        grid = np.asarray(campaigns.estimator.grids[name])
        out[name] = {'grid': grid.tolist(), 'expected_estimate': mean.tolist(),
                     'bias_over_limit': ((mean - grid) / lim).tolist(),
                     'bank_change': severity.bank_changes[name]}
    return out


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
    meta = {k: v for k, v in pool.items() if k not in ('healthy', 'faults', 'classical')}
    if 'classical' in pool:   # the runs' classical features (E43), an optional section
        cl = pool['classical']
        meta['classical'] = {k: v for k, v in cl.items()
                             if k not in ('features', 'speed', 'innovation')}
        for group in ('features', 'speed', 'innovation'):
            arrays.update({f'classical_{group}__{key}': v
                           for key, v in cl.get(group, {}).items()})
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
            if 'classical' in meta:
                pool['classical'] = dict(meta['classical'], features={}, speed={})
                if 'innovation_harmonics' in meta['classical']:   # E46's features kept too
                    pool['classical']['innovation'] = {}
            for key in data.files:
                kind, _, name = key.partition('__')
                if kind == 'healthy':
                    pool['healthy'][name] = data[key]
                elif kind in ('change', 'profile', 'zero'):
                    pool['faults'].setdefault(name, {})[kind] = data[key]
                elif kind in ('classical_features', 'classical_speed',
                              'classical_innovation') and 'classical' in pool:
                    pool['classical'][kind.partition('_')[2]][name] = data[key]
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, PoolError):
            raise
        raise PoolError(f'{path}: not a readable campaign pool ({exc})') from None
    return pool


def _select(damaged, idx, fault_rows, zero_rows) -> np.ndarray:
    """Rows of a campaign's drawn runs (ResampledCampaigns.draw_run_indices): fault_rows[idx]
    where damaged, zero_rows[idx] (the runs at change 0) elsewhere."""
    fault_rows, zero_rows = np.asarray(fault_rows), np.asarray(zero_rows)
    return np.where(damaged.reshape((-1,) + (1,) * (fault_rows.ndim - 1)),
                    fault_rows[np.where(damaged, idx, 0)], zero_rows[np.where(damaged, 0, idx)])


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
        self.classical = classical_severity(pool, campaigns) if 'classical' in pool else None
        self.fisher = None if self.classical is None else self.classical.fisher_per_run()
        self.innovation = innovation_severity(pool, campaigns) \
            if 'innovation' in pool.get('classical', {}) else None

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
        damaged, idx = self.draw_run_indices(name, changes, rng, conditions)
        e = self.pool['faults'][name]
        return _select(damaged, idx, e['profile'], e['zero'])

    def draw_run_indices(self, name: str, changes, rng, conditions=None) -> tuple:
        """(damaged, index) of draw_runs' pool runs: damaged[r] True for a run of the fault's
        pool runs (index into them), False for one of its runs at change 0 (index into those)."""
        e = self.pool['faults'][name]
        changes = np.asarray(changes, dtype=float)
        conditions = self.conditions(changes.size) if conditions is None else \
            np.asarray(conditions)
        target = changes * (1.0 + self.pool['spread'] * rng.uniform(-1.0, 1.0, changes.size))
        idx = self._healthy_runs(conditions, rng, self._zero[name])
        damaged = np.zeros(changes.size, dtype=bool)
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
            idx[runs], damaged[runs] = order[nearest], True
        return damaged, idx

    def columns(self, spec: CampaignSpec, seed: int, hours, growth, runs: dict) -> dict:
        """The classical (E43), bound (E44) and, with the pool's innovation features, innovation
        (E46) columns of a campaign whose runs are `runs` ({fault: (features, speed, true
        changes, innovation features or None)} per run, flights of spec.runs_per_flight):
        each fault's per-flight estimate through the bank's own tracker, limit and advisory
        rule (Campaigns.track_series), so that only the per-flight estimate differs. The
        bound's noise is the campaign's own (seeded [seed, aircraft, 44])."""
        from hums_mmae.core.classical_trend import cramer_rao_measurements, flight_means
        c, k = self.campaigns, spec.runs_per_flight
        rng = np.random.default_rng([seed, spec.aircraft, 44])
        out = {'classical': {'faults': {}}, 'bound': {'faults': {}}}
        if self.innovation is not None:
            out['innovation'] = {'faults': {}}
        for name, (f, speed, truth, innovation) in runs.items():
            j = self.classical.faults.index(name)
            est, sd = self.classical.run_estimates(f, speed)
            m, s = flight_means(est[:, j], sd[j], k)
            out['classical']['faults'][name] = c.track_series(name, m, s, hours, spec, growth)[0]
            m, s = cramer_rao_measurements(truth, self.fisher[name], k, rng)
            out['bound']['faults'][name] = c.track_series(name, m, s, hours, spec, growth)[0]
            if self.innovation is not None:   # E46 on the same runs
                j = self.innovation.faults.index(name)
                est, sd = self.innovation.run_estimates(innovation)
                m, s = flight_means(est[:, j], sd[j], k)
                out['innovation']['faults'][name] = c.track_series(name, m, s, hours, spec,
                                                                   growth)[0]
        for col in out.values():
            col['advisory'] = any(e['advisory'] for e in col['faults'].values())
        return out

    def other_sd_column(self, spec: CampaignSpec, hours, growth, profiles: dict) -> dict:
        """{bank_sd_column(settings): column}: the bank's column again with the other per-flight
        sd of E25 (TrendSettings.flight_sd: the measurement's own or E45's curvature), the same
        flights' profiles, estimates, tracker, limit and advisory rule, so the two sds are
        compared on the same campaigns."""
        c = self.campaigns
        other = dataclasses.replace(c.settings, flight_sd=other_flight_sd(c.settings))
        col = {'faults': {}}
        for name, ll in profiles.items():
            m, s = tr.trend_measurements(name, ll, c.estimator.grids[name], c.limits[name],
                                         other)
            col['faults'][name] = c.track_series(name, m, s, hours, spec, growth)[0]
        col['advisory'] = any(e['advisory'] for e in col['faults'].values())
        return {bank_sd_column(c.settings): col}

    def other_combination_column(self, spec: CampaignSpec, hours, growth,
                                 run_profiles: dict) -> dict:
        """{bank_runs_column(settings): column}: the bank's column again with the other flight
        combination (TrendSettings.flight_combination: E21's sum or E49), the same campaigns'
        runs' profiles ({fault: (flights, runs, G)}), the same sd, tracker, limit and advisory
        rule, so the two combinations are compared on the same campaigns."""
        c = self.campaigns
        other = dataclasses.replace(c.settings,
                                    flight_combination=other_combination(c.settings))
        col = {'faults': {}}
        for name, runs in run_profiles.items():
            grid = c.estimator.grids[name]
            ll, down = tr.combine_flight_runs(runs, grid, other)
            m, s = tr.trend_measurements(name, ll, grid, c.limits[name], other)
            entry = c.track_series(name, m, s, hours, spec, growth)[0]
            entry['series']['down_weighted'] = [int(v) for v in down]
            col['faults'][name] = entry
        col['advisory'] = any(e['advisory'] for e in col['faults'].values())
        return {bank_runs_column(c.settings): col}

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
        cl = self.pool.get('classical')
        profiles = {}                # the flights' profiles (flights, G) per tracked fault
        run_profiles = {}            # ... and their runs' (flights, runs, G)
        if healthy:
            # each run a healthy pool run of its flight condition, the same for every sub-bank
            growth, idx = None, self._healthy_runs(self.conditions(n_f * k), rng)
            for name in c.limits:
                run_profiles[name] = self.pool['healthy'][name][idx].reshape(n_f, k, -1)
            inn = cl.get('innovation') if cl is not None else None
            runs = {} if cl is None else {
                name: (cl['features']['healthy'][idx], cl['speed']['healthy'][idx],
                       np.zeros(idx.size), None if inn is None else inn['healthy'][idx])
                for name in c.limits}
        else:
            growth = spec.growth(c.limits[spec.fault])
            changes = growth.change(np.repeat(hours, k))
            damaged, idx = self.draw_run_indices(spec.fault, changes, rng)
            e = self.pool['faults'][spec.fault]
            run_profiles[spec.fault] = _select(damaged, idx, e['profile'],
                                               e['zero']).reshape(n_f, k, -1)
            if cl is not None:   # the same runs' features and actual changes
                f, z = f'fault.{spec.fault}', f'zero.{spec.fault}'
                inn = cl.get('innovation')
                runs = {spec.fault: (
                    _select(damaged, idx, cl['features'][f], cl['features'][z]),
                    _select(damaged, idx, cl['speed'][f], cl['speed'][z]),
                    _select(damaged, idx, e['change'], np.zeros(e['zero'].shape[0])),
                    None if inn is None else _select(damaged, idx, inn[f], inn[z]))}
        for name, flight_runs in run_profiles.items():   # E21's sum or E49 over the runs
            ll, down = tr.combine_flight_runs(flight_runs, c.estimator.grids[name], c.settings)
            out['faults'][name] = c.track_fault(name, ll, hours, spec, growth, down)
            profiles[name] = ll
        out['advisory'] = any(e['advisory'] for e in out['faults'].values())
        out['columns'] = self.other_sd_column(spec, hours, growth, profiles)
        out['columns'].update(self.other_combination_column(spec, hours, growth, run_profiles))
        if cl is not None:
            out['columns'].update(self.columns(spec, seed, hours, growth, runs))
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



def _sensors_tag(sensors: str | None) -> str:
    """'' for the demo's sensors (the file names of the pools and calibrations before the
    option), else '_' and the set ('_accel', '_hub+accel')."""
    if sensors is None or check_sensors(sensors) == demo_sensors():
        return ''
    return '_' + check_sensors(sensors).replace(',', '+')


def pool_path(pool_dir, aircraft: int, healthy_runs: int, runs_per_fault: int, seed: int,
              sensors: str | None = None) -> Path:
    return Path(pool_dir) / (f'pool_aircraft{aircraft}{_sensors_tag(sensors)}_s{seed}'
                             f'_h{healthy_runs}_m{runs_per_fault}.npz')


def aircraft_campaigns(aircraft: int, pool_dir, settings=None, log=print,
                       sensors: str | None = None) -> Campaigns:
    """The campaigns' bank for an aircraft: the demo's, with the shipped calibration for aircraft
    1 (the demo aircraft) on the demo's sensors and the aircraft's own for any other aircraft or
    sensor set (calibrate_aircraft, kept in pool_dir)."""
    tag = _sensors_tag(sensors)
    if aircraft == 1 and not tag:
        return Campaigns(settings=settings)
    cal = Path(pool_dir) / f'cal_aircraft{aircraft}{tag}.json'
    if not cal.is_file():
        log(f'aircraft {aircraft}: calibrating on {CALIBRATION_RUNS} simulated healthy runs '
            f'(seed {CALIBRATION_SEED}, sensors {sensors or demo_sensors()}) -> {cal}')
        calibrate_aircraft(aircraft, cal, sensors=sensors)
    return Campaigns(setup=aircraft_setup(cal, sensors), settings=settings)


def aircraft_pool(aircraft: int, pool_dir, healthy_runs: int, runs_per_fault: int, seed: int,
                  settings=None, log=print, classical: bool = True,
                  sensors: str | None = None) -> ResampledCampaigns:
    """The aircraft's resampled campaigns on `sensors` (default the demo's): its pool from
    pool_dir, built (and kept) when absent; with `classical`, an older pool without its runs'
    classical features is given them (add_classical_features: its truth runs flown again, about
    a pool's cost) and kept."""
    c = aircraft_campaigns(aircraft, pool_dir, settings, log, sensors)
    path = pool_path(pool_dir, aircraft, healthy_runs, runs_per_fault, seed, sensors)
    want = ','.join(c.setup.sensors.names)
    if path.is_file():
        pool = load_pool(path)
        if pool.get('sensors', demo_sensors()) != want:   # a pool before the option: the demo's
            raise PoolError(f"{path}: a pool of the {pool.get('sensors')} sensors, not {want}")
        if classical and 'innovation' not in pool.get('classical', {}):
            log(f'aircraft {aircraft}: {path} has no classical or innovation features (an older '
                f"pool): its truth runs flown again for them (the pool's build took "
                f"{pool.get('build_s', float('nan')):.0f} s)")
            save_pool(add_classical_features(pool, c, log), path)
        elif not classical:
            pool.pop('classical', None)
    else:
        log(f'aircraft {aircraft}: flying its pool ({healthy_runs} healthy runs, '
            f'{runs_per_fault} per fault, seed {seed}) -> {path}')
        pool = build_pool(c, aircraft, healthy_runs, runs_per_fault, seed, log=log)
        save_pool(pool, path)
    return ResampledCampaigns(pool, c)


COLUMNS = ('bank', 'classical', 'innovation', 'bound')


def other_flight_sd(settings) -> str:
    """The per-flight sd of E25 that the settings' bank does not take (TrendSettings.flight_sd:
    'measurement' or 'curvature', E45): the paired bank column's."""
    return next(v for v in tr.FLIGHT_SDS if v != settings.flight_sd)


def other_combination(settings) -> str:
    """The flight combination that the settings' bank does not take (TrendSettings.
    flight_combination: 'sum', E21, or 'huber', E49): the paired bank column's."""
    return next(v for v in sv.FLIGHT_COMBINATIONS if v != settings.flight_combination)


def bank_runs_column(settings) -> str:
    """The paired bank column's name: 'bank_runs_' and its combination (other_combination)."""
    return f'bank_runs_{other_combination(settings)}'


def bank_sd_column(settings) -> str:
    """The paired bank column's name: 'bank_sd_' and its flight sd (other_flight_sd)."""
    return f'bank_sd_{other_flight_sd(settings)}'


def column_names(summary: dict) -> list:
    """A resampled summary's columns in the table's order: the bank, the bank with the other
    flight sd (E45 or the measurement's), the bank with the other flight combination (E21's
    sum or E49), then the classical trend, the innovation trend (E46) and the bound if there."""
    cols = summary['columns']
    return ['bank'] + [c for c in cols if c.startswith('bank_sd_')] + \
        [c for c in cols if c.startswith('bank_runs_')] + \
        [c for c in COLUMNS[1:] if c in cols]


def classical_summary(flyer: ResampledCampaigns) -> dict:
    """An aircraft's classical trend (E43) and bound (E44): the fit's runs and shrinkage, d'
    and a run's Fisher information per fault, and E43's bias from the signatures'
    nonlinearity (signature_linearity); with the pool's innovation features, E46's (under
    'innovation': d', a run's Fisher information and sd, innovation_linearity)."""
    cl, det = flyer.classical, flyer.classical.detector
    fit = det.summary()
    inn = flyer.innovation
    extra = {} if inn is None else {'innovation': {
        'separability': inn.separability, 'bank_changes': inn.bank_changes,
        'fisher_per_run': inn.fisher_per_run(),
        'run_sd_over_limit': {f: 1.0 / np.sqrt(i) / flyer.campaigns.limits[f]
                              for f, i in inn.fisher_per_run().items()},
        'linearity': innovation_linearity(flyer.campaigns, inn)}}
    return extra | {'calibration_runs': flyer.pool['classical']['calibration'],
            'fit': {k: fit[k] for k in ('training_runs', 'training_incomplete_dropped',
                                        'features', 'shrinkage', 'regressors_used')},
            'separability': fit['separability'], 'bank_changes': cl.bank_changes,
            'fisher_per_run': flyer.fisher,
            'run_sd_over_limit': {f: 1.0 / np.sqrt(i) / flyer.campaigns.limits[f]
                                  for f, i in flyer.fisher.items()},
            'linearity': signature_linearity(flyer.campaigns, cl)}


def columns_table(summary: dict) -> list:
    """The printed table of a resampled run's three columns: in time (or, healthy, campaigns
    with an advisory) with its binomial s.e., per aircraft, the lead's median and 10-90 %."""
    spec, cols = summary['spec'], summary['columns']
    healthy = spec['fault'] in (None, 'none')
    head = (f"{'column':<21} {'advisories':>18} {'per aircraft':>24}  by fault" if healthy else
            f"{'column':<21} {'in time':>16} {'per aircraft':>24}  {'lead median (10-90 %)':>22} "
            "never")
    names = column_names(summary)
    sd = summary.get('trend_settings', {}).get('flight_sd', 'measurement')
    runs = summary.get('trend_settings', {}).get('flight_combination', 'sum')
    lines = [f"{spec['fault']}, {spec['law']}: {' / '.join(names)}, the same campaigns (bank: "
             f"flight sd {sd}, runs combined by {runs}; bank_sd_*: the other flight sd, E45 or "
             "the measurement's; bank_runs_*: the other combination, E21's sum or E49; "
             'classical: E43; innovation: E46; bound: E44)', head]
    for col in names:
        st = cols[col]
        if healthy:
            b, per = st['advisory'], st['advisory_rate_per_aircraft']
            by = ', '.join(f"{f} {v['k']}" for f, v in st['by_fault'].items())
        else:
            b, per = st['in_time'], st['in_time_rate_per_aircraft']
        digits = 3 if healthy else 2      # a healthy rate near the goal's 0.05
        rate = f"{b['k']}/{b['n']} = {b['rate']:.{digits}f}+-{b['se']:.{digits}f}"
        per_text = ' / '.join(f'{v:.2f}' for v in per.values())
        if healthy:
            lines.append(f'{col:<21} {rate:>18} {per_text:>24}  {by}')
            continue
        lead = st.get('lead_fraction')
        lead_text = (f"{lead['median']:.2f} ({lead['p10']:.2f}-{lead['p90']:.2f})"
                     if lead else '-')
        lines.append(f"{col:<21} {rate:>16} {per_text:>24}  {lead_text:>22} "
                     f"{st['never_advised']}")
    return lines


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
                                'median': float(np.median(leads)),
                                'p90': float(np.quantile(leads, 0.9)), 'max': float(leads.max())}
    hours = np.array([e['advisory_hours'] for e in entries if e['advisory_hours'] is not None])
    if hours.size:
        out['advisory_hours'] = {'mean': float(hours.mean()), 'sd': float(hours.std(ddof=1))
                                 if hours.size > 1 else 0.0,
                                 'quantiles_10_50_90': np.quantile(hours, [0.1, 0.5, 0.9]).tolist()}
    return out


def run_resampled(spec: CampaignSpec, aircraft, campaigns: int, seed: int = 0, out=None,
                  log=print, settings=None, healthy_runs: int = 240, runs_per_fault: int = 160,
                  pool_seed: int = 9100, pool_dir=None, prediction: bool = True,
                  classical_columns: bool = True, sensors: str | None = None) -> dict:
    """`hums campaign --path resampled`: `campaigns` resampled campaigns per aircraft (seeds
    seed, seed + 1, ...), each aircraft's pool built once (kept in pool_dir, default
    OUT/pools); campaign.json as the full path's with the goal's figures over the aircraft
    (resampled_stats) and, beside the bank's, the bank with the other per-flight sd (E45's
    curvature or the measurement's own: `bank_sd_*`) and, with classical_columns, the classical
    trend's (E43) and the bound's (E44), all on the same campaigns (`columns`,
    `columns_table`; per aircraft the classical fit, d' and E43's bias from the signatures'
    nonlinearity under `classical`). `sensors`: the bank's sensor set (default the demo's hub
    loads), each aircraft calibrated on it and its pool flown with it."""
    from hums_mmae.study.campaign import summarize
    t0 = time.perf_counter()
    pool_dir = Path(pool_dir if pool_dir is not None
                    else (Path(out) / 'pools' if out is not None else 'pools'))
    by_aircraft, first_c, classical = {}, None, {}
    for a in aircraft:
        flyer = aircraft_pool(int(a), pool_dir, healthy_runs, runs_per_fault, pool_seed,
                              settings, log, classical_columns, sensors)
        first_c = first_c or flyer.campaigns
        s = dataclasses.replace(spec, aircraft=int(a))
        by_aircraft[int(a)] = [flyer.fly(s, seed + i) for i in range(campaigns)]
        log(f'aircraft {a}: {campaigns} campaigns, {time.perf_counter() - t0:.0f} s')
        if flyer.classical is not None:
            classical[int(a)] = classical_summary(flyer)
    results = [r for rs in by_aircraft.values() for r in rs]
    stats = resampled_stats(by_aircraft, spec.fault)
    timing = {'total': time.perf_counter() - t0,
              'per_campaign': (time.perf_counter() - t0) / max(len(results), 1)}
    summary = summarize(spec, results, first_c, stats, timing, out, prediction)
    summary['path'] = {'name': 'resampled', 'equation': 'E35', 'healthy_runs': healthy_runs,
                       'runs_per_fault': runs_per_fault, 'pool_seed': pool_seed,
                       'pool_dir': str(pool_dir),
                       'sensors': ','.join(first_c.setup.sensors.names) if first_c else sensors}
    # the bank with the other flight sd (E45 or the measurement's) and, with the pools'
    # features, the classical trend (E43) and the bound (E44), on the same campaigns
    summary['columns'] = {'bank': stats}
    summary['column_series'] = {}
    shared = [col for col in (results[0]['columns'] if results else {})
              if all(col in r['columns'] for r in results)]   # every aircraft's pool has it
    for col in shared:
        of = {a: [{'spec': r['spec'], 'seed': r['seed'], 'faults': r['columns'][col]['faults'],
                   'advisory': r['columns'][col]['advisory']} for r in rs]
              for a, rs in by_aircraft.items()}
        summary['columns'][col] = resampled_stats(of, spec.fault)
        summary['column_series'][col] = [
            {'seed': r['seed'], 'aircraft': r['spec']['aircraft'],
             'faults': {f: e['series'] for f, e in r['faults'].items()}}
            for rs in of.values() for r in rs]
    if classical:
        summary['classical'] = classical
    if results:
        summary['columns_table'] = columns_table(summary)
    if out is not None:
        (Path(out) / 'campaign.json').write_text(json.dumps(summary, indent=1))
    return summary
