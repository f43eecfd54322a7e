"""The diagnosis beside case 11 (docs/method.md section 8): why the realistic truth's CUSUM
(E28 with its drift) finds no fault but moisture within the runs. Per truth, bank and sensor set:

- healthy flights: each fault's per-revolution log-likelihood ratio to the baseline (E28's
  increment), its mean and sd, its autocorrelation over revolutions, the per-flight means and
  their correlation with the flight's true airspeed and gross weight (the flight condition the
  bank's single regime does not know) and, per revolution, with the rotor speed the tacho saw;
- damaged runs (a pitch link and a lag damper at case 3's severity, from the first sample):
  the true fault's mean increment, whose gap to the healthy mean is the fault's evidence per
  revolution.

`python -m hums_mmae.study.onset_diagnosis [--sensors tip,hub] [--out FILE]` prints the JSON.
The seeds (4242 healthy, 4343 damaged, aircraft 93) are this diagnosis's own.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

AIRCRAFT = 93
HEALTHY_SEED = 4242
DAMAGED_SEED = 4343
SKIP_REVS = 2
BANKS = (('ideal', 'standard'), ('realistic', 'calibrated'), ('realistic', 'disturbance_aware'))


def increment_stats(increments: np.ndarray, max_lag: int = 6, **flight_values) -> dict:
    """increments (runs, revs) of one fault; flight_values name -> (runs,): the statistics of
    the module docstring (a correlation with a constant is None)."""
    x = np.asarray(increments, float)
    if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] <= max_lag + 1:
        raise ValueError(f'increments {x.shape}: (runs >= 2, revs > {max_lag + 1})')
    flight_means = x.mean(axis=1)
    dev = x - flight_means[:, None]

    def corr(a, b):
        a, b = np.ravel(a), np.ravel(b)
        return None if a.std() == 0 or b.std() == 0 else float(np.corrcoef(a, b)[0, 1])
    out = {'mean': float(x.mean()), 'sd': float(x.std(ddof=1)),
           'within_flight_sd': float(x.std(axis=1, ddof=1).mean()),
           'flight_means': flight_means.tolist(),
           'flights_positive': float((flight_means > 0).mean()),
           'autocorrelation': [float(np.mean([corr(r[:-k], r[k:]) or 0.0 for r in dev]))
                               for k in range(1, max_lag + 1)]}
    for name, v in flight_values.items():
        if v is not None:
            out[f'corr_flight_mean_{name}'] = corr(flight_means, np.asarray(v, float))
    return out


def _bank(truth, bank, sensors):
    from hums_mmae.core.bank import FilterBank
    from hums_mmae.study.onset import cell_setup
    setup = cell_setup(sensors, truth, AIRCRAFT, 30, 'calibrated' if bank == 'standard' else bank)
    return setup, FilterBank(setup.models(), p_min=5e-4)


def _increments(setup, fb, fault, runs, revs, seed, truth):
    from hums_mmae.core import onset as onset_core
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    params = setup.params()
    rec = simulate_truth(params, fault, setup.sensors, n_runs=runs, n_revs=revs,
                         samples_per_rev=setup.samples_per_rev, seed=seed, first_run=0,
                         fidelity=truth_spec(truth, setup.params_path),
                         aircraft=AIRCRAFT if truth != 'ideal' else 0)
    u = None if setup.known_inputs == 'none' else setup.inputs_from_record(rec, params)
    hist = fb.run(rec.z, u=u, store_residuals=False)
    ll = onset_core.revolution_log_likelihoods(hist.log_lik, setup.samples_per_rev)
    return rec, ll[:, SKIP_REVS:, 1:] - ll[:, SKIP_REVS:, :1]


def diagnose(sensors=('tip', 'hub'), healthy_runs=12, healthy_revs=40, damaged_runs=6,
             damaged_revs=10) -> dict:
    from hums_truth.rigid.faults import CASE3_SEVERITY, Fault
    out = {'aircraft': AIRCRAFT, 'seeds': {'healthy': HEALTHY_SEED, 'damaged': DAMAGED_SEED},
           'skip_revs': SKIP_REVS, 'cells': {}}
    for truth, bank in BANKS:
        for s in sensors:
            setup, fb = _bank(truth, bank, s)
            names = setup.names[1:]
            rec, inc = _increments(setup, fb, None, healthy_runs, healthy_revs, HEALTHY_SEED,
                                   truth)
            n = setup.samples_per_rev
            rev_t = rec.sample_times()[:, ::n]
            # the rotor speed of each revolution with a next tacho pulse in the run
            omega = 2 * np.pi / np.diff(rev_t, axis=1)[:, SKIP_REVS:]
            k = omega.shape[1]
            cell = {'healthy': {}, 'damaged': {},
                    'airspeed_kt': None if rec.true_airspeed_kt is None
                    else np.asarray(rec.true_airspeed_kt).tolist(),
                    'gross_weight_kg': None if rec.true_gross_weight_kg is None
                    else np.asarray(rec.true_gross_weight_kg).tolist()}
            for j, f in enumerate(names):
                st = increment_stats(inc[:, :, j], airspeed=rec.true_airspeed_kt,
                                     gross_weight=rec.true_gross_weight_kg)
                if k > 1 and omega.std() > 0:
                    dev = omega - omega.mean(axis=1, keepdims=True)
                    st['corr_rev_rotor_speed'] = float(np.corrcoef(inc[:, :k, j].ravel(),
                                                                   dev.ravel())[0, 1])
                cell['healthy'][f] = st
            for f in ('pitch_link', 'lag_damper'):
                _, dinc = _increments(setup, fb, Fault(f, severity=CASE3_SEVERITY[f]),
                                      damaged_runs, damaged_revs, DAMAGED_SEED, truth)
                x = dinc[:, :, names.index(f)]
                cell['damaged'][f] = {'mean': float(x.mean()), 'sd': float(x.std(ddof=1)),
                                      'se': float(x.std(ddof=1) / np.sqrt(x.size)),
                                      'gap_to_healthy': float(x.mean()
                                                              - cell['healthy'][f]['mean'])}
            out['cells'][f'{truth}/{bank}/{s}'] = cell
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--sensors', default='tip,hub')
    p.add_argument('--out', default=None)
    args = p.parse_args(argv)
    result = diagnose(tuple(s for s in args.sensors.split(',') if s))
    text = json.dumps(result, indent=1)
    if args.out:
        with open(args.out, 'w') as fh:
            fh.write(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
