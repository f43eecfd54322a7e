"""`hums campaign` (issue 31 items 3-5): an aircraft's series of flights with a fault growing
over flight hours (hums_truth rigid/growth.py), each flight's severity estimate (core/
severity.py, E21-E23), its trend and the maintenance advisory (core/trend.py, E24-E26), through
the Monte-Carlo path: the truth flies every flight's runs in one batch (realistic truth,
simulate_truth's run_changes: the law's change at the flight's hours, about one reference trim of
the fault, the severity spread on top per run), the severity sub-banks filter them all at once.

The bank is the demo's (tools/options.py DEMO: hub loads, the disturbance-aware bank, the
calibration shipped for aircraft 1). A flight's estimate sums the log-likelihood profiles of its
runs (E21 over the flight; or E49's robust combination, TrendSettings.flight_combination). A
damaged campaign tracks its fault; a healthy one tracks all four (an advisory on any of them
counts). The advisory's lead is judged against the law: the limit is
reached at t_L = law.hours_to(limit); the advisory at t_a is in time when
t_L - t_a >= 0.2 (t_L - t_onset), i.e. with at least 20 % of the fault's life from its onset to
the limit left (issue 31's goal, in these words).
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_truth.acquisition import DEFAULT_RUN_REVS

RUN_REVS = DEFAULT_RUN_REVS   # a campaign's runs: the paper's 5-revolution acquisitions

LEAD_FRACTION = 0.2
GRID_POINTS = 11
GRID_SPAN = 1.25                  # the grid reaches 1.25 x the limit


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    fault: str = 'pitch_link'       # or 'none': a healthy campaign
    law: str = 'linear'
    onset_h: float = 20.0
    limit_hours: float = 120.0      # the law reaches the limit then (its rate follows)
    flight_hours: float = 2.0       # hours between flights
    runs_per_flight: int = 2
    aircraft: int = 1
    truth: str = 'realistic'
    extra_hours: float = 0.0        # fly on past the limit (0: stop at the limit's flight)

    def growth(self, limit: float):
        from hums_truth.rigid.growth import FaultGrowth
        span = self.limit_hours - self.onset_h
        if self.law == 'linear':
            return FaultGrowth(self.fault, 'linear', self.onset_h, rate_per_h=limit / span)
        # exponential: from 10 % of the limit at the onset to the limit at limit_hours
        return FaultGrowth(self.fault, 'exponential', self.onset_h, initial=0.1 * limit,
                           time_constant_h=span / np.log(10.0))

    def flight_times(self) -> np.ndarray:
        end = self.limit_hours + self.extra_hours
        return np.arange(self.flight_hours, end + 1e-9, self.flight_hours)


def demo_setup():
    """The demo's bank (tools/options.py DEMO) as a BankSetup."""
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.disturbance import disturbance_aware_setup
    from hums_mmae.study.rigid import sensor_set
    from hums_mmae.tools.options import DEMO
    from hums_runtime.environment import resolve_package_uri
    setup = BankSetup(sensor_set(DEMO['sensors'], None), level=3,
                      calibration_path=resolve_package_uri(DEMO['calibration']))
    return disturbance_aware_setup(setup, known_inputs=DEMO['known_inputs'],
                                   gust_model=DEMO['gust_model'])


class Campaigns:
    """The bank and severity sub-banks, built once for many campaigns."""

    def __init__(self, setup=None, limits: dict | None = None,
                 settings: tr.TrendSettings | None = None):
        self.setup = demo_setup() if setup is None else setup
        self.limits = tr.default_limits() if limits is None else dict(limits)
        self.settings = tr.TrendSettings() if settings is None else settings
        grids = {f: sv.change_grid(f, GRID_SPAN * lim / 2.0, GRID_POINTS, 2.0)
                 for f, lim in self.limits.items()}
        self.estimator = sv.SeverityEstimator(self.setup, self.limits, grids=grids)

    def reference_fault(self, name: str):
        """The truth's reference trim: the grid point nearest half the limit (its trim cached
        with the sub-bank's)."""
        grid = np.asarray(self.estimator.grids[name])
        return sv.fault_of_change(name, float(grid[np.argmin(np.abs(grid - 0.5 * self.limits[name]))]))

    def track_fault(self, name: str, flight_profiles, hours, spec: CampaignSpec,
                    growth=None, down_weighted=None) -> dict:
        """One fault's entry of a campaign from its flights' profiles (flights, G) (each
        flight's runs combined, tr.combine_flight_runs: E21's sum or E49): the flights'
        estimates (E22-E23), the trend after each (E24-E26, E32-E33), the advisory and, for the
        growing fault (growth given), its lead against the law; `down_weighted` (per flight, the
        runs E49 tempered) kept in the entry's series. The full path (fly) and the resampled one
        (campaign_pool) share it."""
        grid = self.estimator.grids[name]
        est = sv.estimate(name, flight_profiles, grid)       # the flight's report (E23)
        measured, sds = tr.trend_measurements(name, flight_profiles, grid, self.limits[name],
                                              self.settings)  # the trend's input (E38)
        entry, states = self.track_series(name, measured, sds, hours, spec, growth)
        entry['estimates'] = [e.to_dict() for e in est]
        entry['trend'] = [s.to_dict() for s in states]
        if entry['advisory']:
            at = [s for s in states if s.hours == entry['advisory_hours']][0]
            entry['advisory_text'] = at.text()
        entry['limit_value'] = sv.physical(name, self.limits[name])
        # what the trend took (retrack re-tracks it): E38's fit, or E23's with 'posterior'
        entry['series']['measurement'] = self.settings.measurement
        entry['series']['flight_sd'] = self.settings.flight_sd      # E45 or the measurement's
        entry['series']['flight_combination'] = self.settings.flight_combination   # E21 / E49
        if down_weighted is not None:
            entry['series']['down_weighted'] = [int(v) for v in down_weighted]
        return entry

    def track_series(self, name: str, measured, sds, hours, spec: CampaignSpec,
                     growth=None) -> tuple:
        """(entry, states): the trend (the settings' tracker) over per-flight measurements and
        their sds, the advisory and, for the growing fault, its lead against the law: the
        bank's column (track_fault) and the classical and bound columns of a resampled
        campaign (E43, E44; campaign_pool) take the same tracker, limit and advisory rule."""
        states = tr.track(name, self.limits[name], hours, measured, sds, self.settings)
        final = states[-1]
        entry = {'advisory': final.advisory, 'advisory_hours': final.advisory_hours,
                 'limit': self.limits[name]}
        if growth is not None and name == spec.fault:
            t_limit = float(growth.hours_to(self.limits[name]))
            entry['true_change'] = growth.change(hours).tolist()
            entry['limit_hours'] = t_limit
            if final.advisory:
                lead = (t_limit - final.advisory_hours) / (t_limit - spec.onset_h)
                entry['lead_fraction'] = float(lead)
                entry['in_time'] = bool(lead >= LEAD_FRACTION)
            else:
                entry['lead_fraction'], entry['in_time'] = None, False
        entry['series'] = {'change': [float(v) for v in measured], 'sd': [float(v) for v in sds]}
        return entry, states

    def fly(self, spec: CampaignSpec, seed: int = 0) -> dict:
        """One campaign: per flight its estimates, the trend after it, the advisory."""
        from hums_truth.fidelity import truth_spec
        from hums_truth.rigid.truth import simulate_truth
        t0 = time.perf_counter()
        setup, params = self.setup, self.setup.params()
        hours = spec.flight_times()
        n_f, k = hours.size, spec.runs_per_flight
        run_hours = np.repeat(hours, k)
        healthy = spec.fault in (None, 'none')
        if healthy:
            fault, changes, growth = None, None, None
        else:
            growth = spec.growth(self.limits[spec.fault])
            fault = self.reference_fault(spec.fault)
            changes = growth.change(run_hours)
        rec = simulate_truth(params, fault, setup.sensors, n_runs=n_f * k, n_revs=RUN_REVS,
                             samples_per_rev=setup.samples_per_rev, seed=seed,
                             fidelity=truth_spec(spec.truth, setup.params_path),
                             aircraft=spec.aircraft, run_changes=changes)
        u = setup.inputs_from_record(rec, params)
        t_truth = time.perf_counter() - t0
        tracked = list(self.limits) if healthy else [spec.fault]
        out = {'spec': dataclasses.asdict(spec), 'seed': seed, 'hours': hours.tolist(),
               'faults': {}}
        for name in tracked:
            ll = self.estimator.profile(name, rec.z, u)
            ll, down = tr.combine_flight_runs(ll.reshape(n_f, k, -1), self.estimator.grids[name],
                                              self.settings)     # E21 or E49 over the runs
            out['faults'][name] = self.track_fault(name, ll, hours, spec, growth, down)
        out['advisory'] = any(e['advisory'] for e in out['faults'].values())
        out['timing_s'] = {'truth': t_truth, 'total': time.perf_counter() - t0}
        return out


def campaign_stats(results: list, fault: str) -> dict:
    """Advisory timing over campaigns of one fault (or healthy ones)."""
    n = len(results)
    if fault in (None, 'none'):
        k = sum(r['advisory'] for r in results)
        return {'fault': 'none', 'campaigns': n, 'advisory_rate': k / n if n else None,
                'advisories': k,
                'by_fault': {f: sum(r['faults'][f]['advisory'] for r in results)
                             for f in results[0]['faults']} if n else {}}
    entries = [r['faults'][fault] for r in results]
    leads = np.array([e['lead_fraction'] for e in entries if e['lead_fraction'] is not None])
    in_time = sum(e['in_time'] for e in entries)
    return {'fault': fault, 'campaigns': n, 'advised': int(leads.size),
            'in_time_rate': in_time / n if n else None, 'in_time': int(in_time),
            'lead_fraction': {'mean': float(leads.mean()), 'min': float(leads.min()),
                              'p10': float(np.quantile(leads, 0.1)),
                              'max': float(leads.max())} if leads.size else None,
            'advisory_hours': [e['advisory_hours'] for e in entries]}


def plot_campaign(result: dict, fault: str, path, sensors: str | None = None) -> None:
    """Severity against flight hours: the flights' estimates with their 90 % intervals, the
    trend's level with its 90 % band, the true law, the limit and the advisory's time;
    `sensors` (the bank's set) named in the title."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    entry = result['faults'][fault]
    hours = np.asarray(result['hours'])
    q = sv.quantity(fault)
    est = entry['estimates']
    v = np.array([e['value'] for e in est])
    lo = np.array([e['value_low'] for e in est])
    hi = np.array([e['value_high'] for e in est])
    scale = 100.0 if q['unit'] == '%' else 1.0
    level = np.array([s['level_value'] for s in entry['trend']])
    sd = np.array([np.sqrt(s['cov'][0][0]) for s in entry['trend']]) * scale
    fig, ax = plt.subplots(figsize=(13, 5.5))
    ax.errorbar(hours, v, yerr=[v - lo, hi - v], fmt='o', ms=3, color='0.45', lw=0.8,
                label='flight estimate, 90 % interval')
    ax.plot(hours, level, color='C0', lw=2, label='trend level (E24-E25; E32-E33 hinge)')
    ax.fill_between(hours, level - tr.Z90 * sd, level + tr.Z90 * sd, color='C0', alpha=0.2,
                    label='trend 90 % band')
    if 'true_change' in entry:
        ax.plot(hours, sv.physical(fault, np.asarray(entry['true_change'])), 'k--', lw=1.2,
                label='true severity (growth law)')
    # a resampled campaign's other columns: the same runs' classical estimate (E43), innovation
    # estimate (E46) and the bound's measurement (E44), each flight's
    for col, style, text in (('classical', dict(marker='v', color='C2'), 'classical trend (E43)'),
                             ('innovation', dict(marker='^', color='C9'),
                              'innovation trend (E46)'),
                             ('bound', dict(marker='x', color='C4'), 'bound (E44)')):
        other = result.get('columns', {}).get(col, {}).get('faults', {}).get(fault)
        if other is not None:
            ax.plot(hours, sv.physical(fault, np.asarray(other['series']['change'])), ls='none',
                    ms=4, **style, label=f'flight estimate, {text}' + (
                        f", advisory at {other['advisory_hours']:.0f} h" if other['advisory']
                        else ', no advisory'))
    ax.axhline(entry['limit_value'], color='C3', lw=1.5, label=f"limit {entry['limit_value']:.3g}")
    if entry['advisory']:
        ax.axvline(entry['advisory_hours'], color='C1', lw=2,
                   label=f"advisory at {entry['advisory_hours']:.0f} h")
        ax.text(0.01, 0.98, entry['advisory_text'], transform=ax.transAxes, va='top', fontsize=8,
                bbox=dict(facecolor='white', alpha=0.8, edgecolor='0.7'))
    if entry.get('limit_hours'):
        ax.axvline(entry['limit_hours'], color='C3', lw=1, ls=':', label='limit reached (truth)')
    ax.set_xlabel('flight hours')
    ax.set_ylabel(f"{q['quantity']} [{q['unit']}]")
    spec = result['spec']
    growth = ('healthy aircraft, tracked' if spec['fault'] in (None, 'none')
              else f"{spec['law']} growth from {spec['onset_h']:g} h")
    ax.set_title(f"campaign: {fault}, {growth}, "
                 f"{spec['truth']} aircraft {spec['aircraft']}"
                 + (f", {sensors} sensors" if sensors else '')
                 + f", {spec['runs_per_flight']} runs per flight every {spec['flight_hours']:g} h",
                 fontsize=10)
    ax.grid(alpha=0.3)
    # beside the axes: inside, any corner covers flights (a healthy campaign's lie along the
    # bottom, a growing fault's reach the top right)
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_campaigns(spec: CampaignSpec, campaigns: int = 1, seed: int = 0, out=None,
                  log=print, budget_s: float | None = None,
                  settings: tr.TrendSettings | None = None) -> dict:
    """`hums campaign`: `campaigns` campaigns of one spec (seeds seed, seed + 1, ...) under the
    trend settings (default TrendSettings(): the hinge); with out, DIR/campaign.json, the first
    campaign's plot DIR/campaign.png."""
    t0 = time.perf_counter()
    c = Campaigns(settings=settings)
    t_build = time.perf_counter() - t0
    results = []
    for i in range(campaigns):
        if budget_s is not None and time.perf_counter() - t0 > budget_s:
            log(f'budget of {budget_s:.0f} s reached after {i} campaigns')
            break
        results.append(c.fly(spec, seed + i))
    timing = {'build': t_build, 'total': time.perf_counter() - t0,
              'per_campaign': (time.perf_counter() - t0 - t_build) / max(len(results), 1)}
    return summarize(spec, results, c, campaign_stats(results, spec.fault), timing, out)


def summarize(spec: CampaignSpec, results: list, c: Campaigns, stats: dict, timing: dict,
              out=None, prediction: bool = True) -> dict:
    """campaign.json of campaigns flown (either path): the statistics, the first campaign, the
    advisory lines, every campaign's per-flight series (retrack), E26's prediction against the
    law (prediction_stats, when asked: it re-tracks every series) and, with out, the files."""
    fault = spec.fault
    summary = {'spec': dataclasses.asdict(spec), 'stats': stats,
               'limits': {f: {'change': lim, 'value': sv.physical(f, lim), **sv.quantity(f)}
                          for f, lim in c.limits.items()},
               'trend_settings': dataclasses.asdict(c.settings),
               'first': results[0] if results else None,
               'timing_s': timing}
    advice = []
    for r in results[:1]:
        for f, e in r['faults'].items():
            advice.append(e.get('advisory_text') or f"{f}: no advisory; "
                          + tr_text(e))
    summary['advisory_lines'] = advice
    # every campaign's per-flight estimates: the trend can be re-run on them (retrack)
    summary['series'] = [{'seed': r['seed'], 'hours': r['hours'],
                          'aircraft': r['spec']['aircraft'],
                          'faults': {f: {**e['series'], 'limit_hours': e.get('limit_hours')}
                                     for f, e in r['faults'].items()}} for r in results]
    # E26's time to the limit against the law's (coverage, bias, lead; prediction_stats)
    summary['prediction'] = prediction_stats(summary, c.settings) if results and prediction \
        else {}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'campaign.json').write_text(json.dumps(summary, indent=1))
        if results:
            name = fault if fault not in (None, 'none') else list(c.limits)[0]
            plot_campaign(results[0], name, out / 'campaign.png',
                          sensors='+'.join(c.setup.sensors.names))
            summary['figure'] = str(out / 'campaign.png')
    return summary


def retrack(summary: dict, settings: tr.TrendSettings) -> dict:
    """The advisory statistics of a campaign.json's series under other trend settings."""
    spec = summary['spec']
    limits = {f: v['change'] for f, v in summary['limits'].items()}
    results = []
    for s in summary['series']:
        faults = {}
        for f, e in s['faults'].items():
            sds = [max(v, 1e-6 * limits[f]) for v in e['sd']]
            final = tr.track(f, limits[f], s['hours'], e['change'], sds, settings)[-1]
            entry = {'advisory': final.advisory, 'advisory_hours': final.advisory_hours}
            if e.get('limit_hours') is not None:
                t_l = e['limit_hours']
                lead = None if not final.advisory else \
                    (t_l - final.advisory_hours) / (t_l - spec['onset_h'])
                entry.update(lead_fraction=lead, in_time=bool(lead is not None
                                                              and lead >= LEAD_FRACTION))
            faults[f] = entry
        results.append({'faults': faults, 'advisory': any(x['advisory'] for x in faults.values())})
    return campaign_stats(results, spec['fault'])


PREDICTION_WINDOW_H = (40.0, 110.0)   # flight hours whose time-to-limit predictions are scored


def prediction_stats(summary: dict, settings: tr.TrendSettings,
                     window_h=PREDICTION_WINDOW_H) -> dict:
    """How E26's time to the limit compares with the law's, over a campaign.json's series
    re-tracked under ``settings``: per campaign, of its flights within ``window_h`` (after the
    onset, before the limit), the fraction whose 90 % interval holds the true time left
    (coverage) and the median of the median's relative error (T_0.5 - T) / T (> 0: optimistic,
    the dangerous side); the same at the advisory's flight; the advisory's lead (as retrack).
    A healthy series counts its advisories per fault. The spread is over campaigns (a
    campaign's flights are correlated: one count per campaign)."""
    spec = summary['spec']
    limits = {f: v['change'] for f, v in summary['limits'].items()}
    per: dict = {}
    for s in summary['series']:
        for f, e in s['faults'].items():
            sds = [max(v, 1e-6 * limits[f]) for v in e['sd']]
            states = tr.track(f, limits[f], s['hours'], e['change'], sds, settings)
            final = states[-1]
            d = per.setdefault(f, {'advisories': 0, 'campaigns': 0, 'coverage': [],
                                   'relative_error': [], 'covered_at_advisory': [],
                                   'relative_error_at_advisory': [], 'lead_fraction': []})
            d['campaigns'] += 1
            d['advisories'] += int(final.advisory)
            t_l = e.get('limit_hours')
            if t_l is None:
                continue
            if final.advisory:
                d['lead_fraction'].append((t_l - final.advisory_hours) / (t_l - spec['onset_h']))
            covered, rel = [], []
            for x in states:
                left = t_l - x.hours
                inside = bool(x.time_to_limit_low_h <= left <= x.time_to_limit_high_h)
                err = (min(x.time_to_limit_h, 1e4) - left) / left if left > 0 else None
                if window_h[0] <= x.hours <= window_h[1]:
                    covered.append(inside)
                    rel.append(err)
                if final.advisory and x.hours == final.advisory_hours and err is not None:
                    d['covered_at_advisory'].append(inside)
                    d['relative_error_at_advisory'].append(err)
            if covered:
                d['coverage'].append(float(np.mean(covered)))
                d['relative_error'].append(float(np.median(rel)))

    def spread(v):
        v = np.asarray(v, float)
        return None if not v.size else {'mean': float(v.mean()), 'min': float(v.min()),
                                        'max': float(v.max()), 'n': int(v.size)}
    out = {}
    for f, d in per.items():
        out[f] = {'campaigns': d['campaigns'], 'advisories': d['advisories']}
        if d['coverage']:
            out[f].update({'coverage': spread(d['coverage']),
                           'relative_error': spread(d['relative_error']),
                           'covered_at_advisory': int(sum(d['covered_at_advisory'])),
                           'relative_error_at_advisory': spread(d['relative_error_at_advisory']),
                           'lead_fraction': spread(d['lead_fraction']),
                           'in_time': int(sum(x >= LEAD_FRACTION for x in d['lead_fraction']))})
    return out


def tr_text(entry: dict) -> str:
    return entry['trend'][-1]['text'] if entry['trend'] else ''
