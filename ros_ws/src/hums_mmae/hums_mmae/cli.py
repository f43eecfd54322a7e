"""`hums`: the command line of the rotor HUMS prototype. `hums COMMAND --help` explains each."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hums_truth.rigid.faults import FAULT_NAMES

FAULT_CHOICES = ('none',) + FAULT_NAMES


def _print(obj, as_json: bool, text: str | None = None) -> None:
    if as_json:
        print(json.dumps(obj, indent=1, default=_jsonable))
    elif text is not None:
        print(text)


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def _setup(args):
    from .study import sensor_set
    from .system import BankSetup
    sensors = sensor_set(args.sensors, getattr(args, 'noise', None))
    return BankSetup(sensors, level=args.level, samples_per_rev=args.samples_per_rev,
                     p_min=args.p_min, process_noise_scale=args.process_noise_scale,
                     params_path=args.params)


def _add_bank_options(p, sensors_default='tip'):
    p.add_argument('--sensors', default=sensors_default,
                   help='sensor groups, comma separated: tip, hub, accel (default %(default)s)')
    p.add_argument('--noise', type=float, default=None,
                   help='noise sigma of the tip group [m, rad] (or of the single group given); '
                        'default: the nominal sigma of each group')
    p.add_argument('--level', type=int, default=3,
                   help='bank damage level k = 1..5: every damaged hypothesis at its k-th level')
    p.add_argument('--samples-per-rev', type=int, default=128, help='32..512 (default 128)')
    p.add_argument('--p-min', type=float, default=5e-4, help='probability floor of E9 (default 5e-4)')
    p.add_argument('--process-noise-scale', type=float, default=1.0,
                   help="filters' process noise sigma / truth's (compensation, default 1)")
    p.add_argument('--params', default=None, help='rotor parameter YAML (default: packaged)')


# ---------------------------------------------------------------------------------------------
def cmd_model_check(args):
    if args.blade == 'elastic':
        from .study_elastic import elastic_model_check
        result = elastic_model_check(args.params, args.samples_per_rev)
        text = json.dumps({k: v for k, v in result.items() if k in ('passed', 'failures')})
        _print(result, args.json, text)
        return 0 if result['passed'] else 1
    from hums_truth.params import RotorParams
    from hums_truth.rigid.check import model_check
    result = model_check(RotorParams.load(args.params), level=args.level,
                         samples_per_rev=args.samples_per_rev)
    lines = []
    for h in result['hypotheses']:
        f = h['natural_frequency_per_rev']
        lines.append(f"{h['hypothesis']:<20} flap {f['flap'][0]:.3f}/{f['flap'][1]:.3f}  "
                     f"lag {f['lag'][0]:.3f}/{f['lag'][1]:.3f}  pitch {f['pitch'][0]:.2f}/"
                     f"{f['pitch'][1]:.2f} /rev  Floquet |mult| {h['floquet_max_multiplier']:.4f}  "
                     f"thrust {h['trim']['thrust_N'] / 1e3:.2f} kN  lin.err "
                     f"{h['linearization_error']['0.001']:.1e}")
    lines.append('PASSED' if result['passed'] else 'FAILED: ' + '; '.join(result['failures']))
    _print(result, args.json, '\n'.join(lines))
    return 0 if result['passed'] else 1


def cmd_signatures(args):
    if args.blade == 'elastic':
        from .study_elastic import write_elastic_signatures
        if args.sensors not in ('hub', 'tip,hub,accel'):
            raise ValueError('the elastic blade has hub-load sensors only (--sensors hub)')
        report = write_elastic_signatures(args.out, args.params, args.samples_per_rev, 'hub')
        _print(report, args.json, f"elastic hub: {report['figure']}")
        return 0
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.signatures import write_signatures
    params = RotorParams.load(args.params)
    reports = {}
    for name in args.sensors.split(','):
        reports[name] = write_signatures(params, SensorSet.from_names([name]), args.out,
                                         args.samples_per_rev)
    text = '\n'.join(f"{k}: {r['figure']}" for k, r in reports.items())
    _print(reports, args.json, text)
    return 0


def cmd_run(args):
    from .study import plot_single_run, single_run
    setup = _setup(args)
    result = single_run(setup, args.fault, args.true_level, seed=args.seed, blade=args.blade)
    if args.plot:
        plot_single_run(result, args.plot, setup)
        result['plot'] = args.plot
    q_last = result['fitness_per_revolution'][-1]
    text = (f"truth {result['true_label']}: identified {result['identified']} "
            f"({'DAMAGE' if result['detected'] else 'no damage'}), fitness of the 5th revolution "
            + ', '.join(f'{n} {q:.3f}' for n, q in zip(result['names'], q_last)))
    if not args.json:
        result.pop('prob')
        result.pop('time_s')
    _print({k: v for k, v in result.items() if args.json or k}, args.json, text)
    return 0


def cmd_study_cell(args):
    if args.blade == 'elastic':
        from .study_elastic import elastic_study_cell
        if args.sensors != 'hub':
            raise ValueError('the elastic blade has hub-load sensors only (--sensors hub)')
        result = elastic_study_cell(args.crack, runs=args.runs, seed=args.seed, batch=args.batch,
                                    tol=args.tol, samples_per_rev=args.samples_per_rev,
                                    p_min=args.p_min, process_noise_scale=args.process_noise_scale)
        text = (f"crack {args.crack}: {result['n_runs']} runs, identified {result['identified_model']} "
                f"in {result['identified_probability']:.2f} of runs; counts {result['counts']}")
        _print(result, args.json, text)
        return 0
    from .study import study_cell
    setup = _setup(args)
    result = study_cell(setup, args.fault, runs=args.runs, seed=args.seed, batch=args.batch,
                        tol=args.tol)
    rates = {k: result[k] for k in ('p_fa', 'p_d', 'p_i') if result[k] is not None}
    text = (f"{result['true']} with {result['sensors']} sensors: {result['n_runs']} runs, "
            + ', '.join(f'{k} = {v:.3f}' for k, v in rates.items())
            + f"; identified counts {dict(zip(result['names'], result['identified_counts']))}")
    _print(result, args.json, text)
    return 0


def _study_settings(args):
    from .fullstudy.cases import StudySettings
    settings = StudySettings(runs=args.runs, seed=args.seed, samples_per_rev=args.samples_per_rev)
    if args.quick:   # the reduced study of the CI test: few cells, few runs
        settings = StudySettings(runs=min(args.runs, 12), min_runs=12, seed=args.seed,
                                 samples_per_rev=args.samples_per_rev,
                                 noise_levels=(1e-4, 1e-2), levels=(1, 3))
    return settings


def cmd_study_cases(args):
    from .fullstudy.main import CASES, run_study
    names = tuple(CASES) if args.study_command == 'all' else (args.study_command,)
    summary = run_study(args.out, names, args.scheduler, _study_settings(args))
    if args.json and args.study_command == 'crack':     # `hums study crack --json`: the table
        print(json.dumps(summary['cases']['5_elastic_crack'], indent=1, default=_jsonable))
        return 0
    text = (f"study {', '.join(names)}: {summary['cells']['total']} cells "
            f"({summary['cells']['cached']} cached) in {summary['timing_s']['total']:.0f} s; "
            f"report {Path(args.out) / 'report.md'}")
    _print(summary, args.json, text)
    return 0


def cmd_experiment(args):
    from .experiment import experiment_report
    result = experiment_report(args.pfa, args.pd, args.target_pfa, args.target_pd, args.n_max)
    _print(result, args.json, json.dumps(result, indent=1, default=_jsonable))
    return 0


def cmd_bench(args):
    if args.ros:
        from .bench_ros import ros_bench
        result = ros_bench(args)
    elif args.study:
        from .bench import bench_study
        result = bench_study(args.scheduler)
    else:
        from .bench import bench
        result = bench(runs=args.runs)
    print(json.dumps(result, indent=1, default=_jsonable))
    return 0


# ---------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='hums', description='Rotor health and usage monitoring by multiple-model adaptive '
        'estimation (MMAE): models, single runs, Monte-Carlo study cells, statistical experiment, '
        'benchmarks, and the ROS 2 system.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    model = sub.add_parser('model', help='rotor model checks').add_subparsers(
        dest='model_command', required=True, metavar='SUBCOMMAND')
    p = model.add_parser('check', help='frequencies, Floquet stability, trim and linearization '
                         'error of the baseline and every fault (non-zero exit if a check fails)')
    p.add_argument('--blade', default='rigid', choices=('rigid', 'elastic'),
                   help='rigid articulated rotor (default) or hingeless elastic blade')
    p.add_argument('--level', type=int, default=3, help='fault level to check (default 3)')
    p.add_argument('--samples-per-rev', type=int, default=128)
    p.add_argument('--params', default=None)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_model_check)

    p = sub.add_parser('signatures', help='noise-free fault signatures (faulty - baseline over one '
                       'revolution): a PNG and a JSON of peak differences per sensor set')
    p.add_argument('--sensors', default='tip,hub,accel')
    p.add_argument('--blade', default='rigid', choices=('rigid', 'elastic'),
                   help='elastic: crack signatures of the hingeless blade (hub loads)')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--samples-per-rev', type=int, default=128)
    p.add_argument('--params', default=None)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_signatures)

    p = sub.add_parser('run', help='one single run (5 revolutions): truth, bank, verdict, and '
                       'optionally the probability time history plot')
    _add_bank_options(p)
    p.add_argument('--fault', default='pitch_link', choices=FAULT_CHOICES, help='true fault')
    p.add_argument('--true-level', type=int, default=None, help='level of the true fault '
                   '(default: the bank level)')
    p.add_argument('--blade', type=int, default=0, choices=(0, 1), help='faulty blade')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--plot', default=None, help='write the probability plot (PNG) here')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_run)

    study = sub.add_parser('study', help='Monte-Carlo study').add_subparsers(
        dest='study_command', required=True, metavar='SUBCOMMAND')
    p = study.add_parser('cell', help='one Monte-Carlo cell: repeat a true case with fresh seeds '
                         'until the identification probability converges (<= --runs)')
    _add_bank_options(p)
    p.add_argument('--fault', default='pitch_link', choices=FAULT_CHOICES,
                   help="true fault ('none' = undamaged); at the bank level")
    p.add_argument('--blade', default='rigid', choices=('rigid', 'elastic'),
                   help='elastic: crack localisation on the hingeless blade (with --crack)')
    p.add_argument('--crack', default='none', help="elastic blade: true crack location x/R in (0, 1), "
                   "or 'none'")
    p.add_argument('--runs', type=int, default=150, help='maximum runs (default 150)')
    p.add_argument('--batch', type=int, default=50, help='runs per batch (default 50)')
    p.add_argument('--tol', type=float, default=0.03, help='standard-error tolerance (default 0.03)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_study_cell)

    from .fullstudy.main import CASES
    for name, number in (('all', None), *CASES.items()):
        p = study.add_parser(name, help='every case of the study (1-7)' if number is None else
                             f'study case {number} ({name})')
        p.add_argument('--out', default='out/study', help='output directory (JSON, PNG, report.md; '
                       'default %(default)s)')
        p.add_argument('--scheduler', default=None, help="Dask scheduler address; 'local' runs "
                       'without Dask; default: a local Dask cluster sized to the machine')
        p.add_argument('--runs', type=int, default=150, help='maximum runs per cell')
        p.add_argument('--seed', type=int, default=0)
        p.add_argument('--samples-per-rev', type=int, default=128)
        p.add_argument('--quick', action='store_true', help='reduced grid and runs (a smoke run)')
        p.add_argument('--json', action='store_true')
        p.set_defaults(func=cmd_study_cases)

    p = sub.add_parser('experiment', help='N-of-n_D statistical experiment (E12, E13): smallest N '
                       'and n_D meeting the target P_FA / P_D from single-run p_FA / p_D')
    p.add_argument('--pfa', type=float, required=True, help='single-run false-alarm probability')
    p.add_argument('--pd', type=float, required=True, help='single-run detection probability')
    p.add_argument('--target-pfa', type=float, default=0.05)
    p.add_argument('--target-pd', type=float, default=0.95)
    p.add_argument('--n-max', type=int, default=500)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_experiment)

    p = sub.add_parser('bench', help='benchmarks (JSON): truth, bank vs filterpy, Monte-Carlo cell')
    p.add_argument('--runs', type=int, default=150)
    p.add_argument('--ros', action='store_true', help='benchmark the ROS pipeline instead')
    p.add_argument('--study', action='store_true', help='time the whole study (default settings, '
                   'fresh cell cache, models cached) and one cell')
    p.add_argument('--scheduler', default=None, help='with --study: Dask scheduler (default local '
                   'cluster)')
    p.add_argument('--json', action='store_true', help='(output is always JSON)')
    p.set_defaults(func=cmd_bench)

    try:
        from . import cli_ros
    except ImportError:
        cli_ros = None
    if cli_ros is not None:
        cli_ros.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:   # parameter, sensor and dimension errors
        print(f'hums: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
