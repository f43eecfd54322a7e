"""What each `hums` subcommand does: the parser (hums_mmae.cli) calls ``cmd_<name>(args)`` with
the parsed arguments; each returns the exit code. Imports happen inside the commands, so a
command loads only what it uses."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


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
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.rigid import sensor_set
    from hums_truth.rigid.faults import CASE3_SEVERITY
    sensors = sensor_set(args.sensors, getattr(args, 'noise', None))
    case3 = getattr(args, 'hypotheses', 'level') == 'case3'
    return BankSetup(sensors, level=None if case3 else args.level,
                     severities=CASE3_SEVERITY if case3 else None,
                     samples_per_rev=args.samples_per_rev,
                     p_min=args.p_min, process_noise_scale=args.process_noise_scale,
                     measurement_noise_scale=args.measurement_noise_scale,
                     params_path=args.params,
                     calibration_path=getattr(args, 'calibration', None) or None,
                     known_inputs=getattr(args, 'known_inputs', 'none'),
                     gust_model=getattr(args, 'gust_model', 'none'),
                     gust_sigma_w=getattr(args, 'gust_sigma', None),
                     gust_length_m=getattr(args, 'gust_length', None),
                     # E30, E31: options of `hums calibrate` (the bank's warm start, decision)
                     warm_start_revs=getattr(args, 'warm_start_revs', 0),
                     decision=getattr(args, 'decision', 'argmax'),
                     design_p_fa=getattr(args, 'design_p_fa', 0.05))


def cmd_model_check(args):
    if args.blade == 'elastic':
        from hums_mmae.study.elastic import elastic_model_check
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
        from hums_mmae.study.elastic import write_elastic_signatures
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


def cmd_model_mismatch(args):
    from hums_mmae.study.mismatch import model_mismatch
    from hums_truth.fidelity import truth_spec
    truth_spec(args.truth, args.params)          # bad names fail here, before any work
    if args.healthy_runs < 3:
        raise ValueError(f'--healthy-runs {args.healthy_runs}: at least 3 (a covariance)')
    reports = {}
    for name in args.sensors.split(','):
        reports[name] = model_mismatch(name, args.truth, aircraft=args.aircraft, runs=args.runs,
                                       out=args.out, samples_per_rev=args.samples_per_rev,
                                       params_path=args.params, healthy_runs=args.healthy_runs)
    lines = []
    for k, r in reports.items():
        summary, sep = r['summary'], r['separability']
        lines.append(f"{k}: model error / sigma {summary['model_error_over_sigma_max']:.3g} "
                     f"(max channel), figure {r['figure']}")
        lines.append(f"  {'fault':<14} {'signature/sigma':>15} {'error/signature':>15} "
                     f"{'d_prime ideal':>13} {'d_prime ' + r['truth']:>{max(13, 8 + len(r['truth']))}}")
        for fault, d_ideal in sep['ideal'].items():
            ratio = summary['model_error_over_signature_min'][fault]
            lines.append(f"  {fault:<14} {summary['signature_over_sigma_max'][fault]:>15.3g} "
                         f"{'-' if ratio is None else format(ratio, '.3g'):>15} {d_ideal:>13.3g} "
                         f"{sep['truth'][fault]:>{max(13, 8 + len(r['truth']))}.3g}")
    lines.append("(signature/sigma: largest channel; error/signature: model error over the "
                 "signature on its best channel; d_prime = sqrt(s' C^-1 s), harmonics 0..2, C "
                 f"from {args.healthy_runs} healthy runs of each truth)")
    _print(reports, args.json, '\n'.join(lines))
    return 0


def cmd_run(args):
    from hums_mmae.study.rigid import plot_single_run, single_run
    setup = _setup(args)
    result = single_run(setup, args.fault, args.true_level, seed=args.seed, blade=args.blade,
                        truth=args.truth, aircraft=args.aircraft, revs=args.revs)
    if args.plot:
        plot_single_run(result, args.plot, setup)
        result['plot'] = args.plot
    q_last = result['fitness_per_revolution'][-1]
    text = (f"truth {result['true_label']}: identified {result['identified']} "
            f"({'DAMAGE' if result['detected'] else 'no damage'}), fitness of revolution {args.revs} "
            + ', '.join(f'{n} {q:.3f}' for n, q in zip(result['names'], q_last)))
    if not args.json:
        result.pop('prob')
        result.pop('time_s')
    _print({k: v for k, v in result.items() if args.json or k}, args.json, text)
    return 0


def cmd_study_cell(args):
    from hums_mmae.study.cells import use_shared_gain_cache

    use_shared_gain_cache()
    if args.blade == 'elastic':
        from hums_mmae.study.elastic import elastic_study_cell
        if args.sensors != 'hub':
            raise ValueError('the elastic blade has hub-load sensors only (--sensors hub)')
        if args.detector == 'classical':
            raise ValueError('--detector classical is for the articulated rotor (--blade rigid)')
        result = elastic_study_cell(args.crack, runs=args.runs, seed=args.seed, batch=args.batch,
                                    tol=args.tol, samples_per_rev=args.samples_per_rev,
                                    p_min=args.p_min, process_noise_scale=args.process_noise_scale,
                                    params_path=args.params, truth=args.truth,
                                    aircraft=args.aircraft, revs=args.revs)
        text = (f"crack {args.crack}: {result['n_runs']} runs, identified {result['identified_model']} "
                f"in {result['identified_probability']:.2f} of runs; counts {result['counts']}")
        _print(result, args.json, text)
        return 0
    from hums_mmae.study.rigid import study_cell
    setup = _setup(args)
    severity = None
    if setup.severities is not None and args.fault != 'none':
        severity = setup.severities[args.fault]
    if args.detector == 'classical':
        from hums_mmae.study.classical import classical_study_cell
        result = classical_study_cell(
            setup, args.fault, runs=args.runs, seed=args.seed, batch=args.batch, tol=args.tol,
            severity=severity, truth=args.truth, aircraft=args.aircraft,
            training_runs=args.training_runs, training_sessions=args.training_sessions,
            harmonics=args.classical_harmonics, window_revs=args.window_revs,
            p_fa=args.design_pfa, threshold=args.classical_threshold,
            identification=args.identification, speed_regressor=not args.no_speed_regressor,
            revs=args.revs)
    else:
        result = study_cell(setup, args.fault, runs=args.runs, seed=args.seed, batch=args.batch,
                            tol=args.tol, severity=severity, truth=args.truth, aircraft=args.aircraft,
                            revs=args.revs)
    rates = {k: result[k] for k in ('p_fa', 'p_d', 'p_i') if result[k] is not None}
    text = (('classical detector: ' if args.detector == 'classical' else '')
            + f"{result['true']} with {result['sensors']} sensors: {result['n_runs']} runs, "
            + ', '.join(f'{k} = {v:.3f}' for k, v in rates.items())
            + f"; identified counts {dict(zip(result['names'], result['identified_counts']))}")
    _print(result, args.json, text)
    return 0


def _study_settings(args):
    from hums_mmae.study.cases import StudySettings
    for flag, value in (('--runs', args.runs), ('--case8-runs', args.case8_runs)):
        if value is not None and value < 1:
            raise ValueError(f'{flag} = {value}: runs per cell must be a positive integer')
    tiers = None
    if args.case8_tiers is not None:
        try:
            tiers = tuple(int(v) for v in args.case8_tiers.split(',') if v.strip())
        except ValueError:
            raise ValueError(f'--case8-tiers = {args.case8_tiers!r}: comma-separated tier numbers '
                             '1..8') from None
        if not tiers or not all(1 <= t <= 8 for t in tiers):
            raise ValueError(f'--case8-tiers = {args.case8_tiers!r}: tier numbers 1..8')
    settings = StudySettings(runs=args.runs, seed=args.seed, samples_per_rev=args.samples_per_rev,
                             case8_runs=args.case8_runs, case8_tiers=tiers)
    if args.quick:   # the reduced study of the CI test: few cells, few runs
        settings = StudySettings(runs=min(args.runs, 12), min_runs=12, seed=args.seed,
                                 samples_per_rev=args.samples_per_rev,
                                 noise_levels=(1e-4, 1e-2), levels=(1, 3),
                                 case8_runs=None if args.case8_runs is None else min(args.case8_runs, 12),
                                 case8_tiers=tiers)
    return settings


def cmd_study_cases(args):
    from hums_mmae.study.full import CASES, run_study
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


def _number_list(text: str, flag: str) -> list:
    try:
        return [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise ValueError(f'{flag} = {text!r}: comma-separated numbers') from None


def cmd_study_calibrated(args):
    from hums_mmae.study.calibrated import case9

    def ints(text, flag):
        values = [int(v) for v in _number_list(text, flag)]
        if not values or min(values) < 0:
            raise ValueError(f'{flag} = {text!r}: comma-separated non-negative integers')
        return tuple(values)
    sensors = tuple(x.strip() for x in args.sensors.split(',') if x.strip())
    bad = [x for x in sensors if x not in ('tip', 'hub', 'accel')]
    if bad or not sensors:
        raise ValueError(f'--sensors {args.sensors!r}: tip, hub, accel')
    ks = ints(args.k, '--k')
    if min(ks) < 1 or args.runs < 1:
        raise ValueError('--k values and --runs must be >= 1')
    summary = case9(args.out, sensors, ints(args.aircraft, '--aircraft'), ks, args.runs,
                    args.budget_s, log=(lambda *a: None) if args.json else print)
    text = (f"case 9: {len(summary['rows'])} cells ({summary['runs_per_cell']} runs each), "
            f"{len(summary['missing'])} not run; figure {summary['figure']}; runs to within 0.05 "
            f"of the ideal: " + json.dumps({s: {a: v['K'] for a, v in x.items()}
                                             for s, x in summary['runs_to_ideal'].items()}))
    _print(summary, args.json, text)
    return 0


def cmd_study_disturbance(args):
    from hums_mmae.study.disturbance import Grid, disturbance_study

    def names(text):
        return tuple(v.strip() for v in text.split(',') if v.strip())

    def ints(text, flag):
        try:
            return tuple(int(v) for v in names(text))
        except ValueError:
            raise ValueError(f'{flag} = {text!r}: comma-separated integers') from None
    grid = Grid(sensors=names(args.sensors), environments=names(args.environments),
                revs=ints(args.revs, '--revs'), aircraft=ints(args.aircraft, '--aircraft'),
                runs=args.runs, seed=args.seed, columns=names(args.columns),
                calibration_runs=args.calibration_runs)
    summary = disturbance_study(args.out, grid, args.scheduler,
                                log=(lambda *a: None) if args.json else print)
    text = (f"case 10: {summary['cells']['total']} cells ({summary['cells']['cached']} cached) in "
            f"{summary['timing_s']:.0f} s; report {summary['report']}")
    _print(summary, args.json, text)
    return 0


def cmd_fleet(args):
    from hums_mmae.nodes import ground_station_pg, ground_station_store

    try:
        rows = ground_station_pg.fleet_report(args.store) if ground_station_pg.is_url(args.store) \
            else ground_station_store.fleet_report(args.store)
    except ground_station_store.StoreError as e:
        raise ValueError(str(e)) from None
    text = "\n".join(f"{r['aircraft'] or '(unnamed)'} / {r['experiment']}: "
                     f"{r['last_verdict'] or 'no verdict yet'} ({r['evidence_runs']} runs of "
                     f"evidence, {r['final_decisions']} final decisions; {r['design']})"
                     for r in rows) or "no experiments"
    _print(rows, args.json, text)
    return 0


def cmd_study_sequential(args):
    from pathlib import Path

    from hums_mmae.study.sequential import run_study, summary_lines, usable_folds
    from hums_runtime import jsonio

    usable_folds(args.runs, args.threshold_folds)   # a bad --threshold-folds before any run
    banks = tuple(v.strip() for v in args.banks.split(',') if v.strip())
    bad = [b for b in banks if b not in ('ideal', 'demo', 'blind')]
    if bad or not banks:
        raise ValueError(f"--banks {args.banks!r}: 'ideal', 'demo' and / or 'blind'")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = run_study(banks, runs=args.runs, sequences=args.sequences, alpha=args.alpha,
                       beta=args.beta, seed=args.seed,
                       design_out={b: out / f'design_{b}.json' for b in banks},
                       log=(lambda *a: None) if args.json else print,
                       blind_calibration=args.blind_calibration or None,
                       threshold_folds=args.threshold_folds, splits=args.splits)
    jsonio.write_json_atomic(out / 'sequential.json', result)
    (out / 'sequential.md').write_text('\n'.join(summary_lines(result)) + '\n')
    _print(result, args.json, '\n'.join(summary_lines(result)))
    return 0


def cmd_study_severity(args):
    from hums_mmae.study.severity import severity_study

    def names(text):
        return tuple(v.strip() for v in text.split(',') if v.strip())
    summary = severity_study(sensors=names(args.sensors), faults=names(args.faults),
                             factors=tuple(float(v) for v in names(args.factors)),
                             truths=names(args.truths), runs=args.runs, aircraft=args.aircraft,
                             seed=args.seed, out=args.out,
                             log=(lambda *a: None) if args.json else print)
    text = f"severity: {len(summary['rows'])} cells in {summary['timing_s']:.0f} s; report {summary.get('report')}"
    _print(summary, args.json, text)
    return 0


def cmd_study_onset(args):
    from hums_mmae.study.onset import OnsetStudy, run_study, summary_lines

    def names(text):
        return tuple(v.strip() for v in text.split(',') if v.strip())
    study = OnsetStudy(sensors=names(args.sensors), faults=names(args.faults),
                       truths=names(args.truths), aircraft=args.aircraft, seed=args.seed,
                       onset_runs=args.onset_runs, onset_revs=args.onset_revs,
                       onset_rev=args.onset_rev, healthy_runs=args.healthy_runs,
                       healthy_revs=args.healthy_revs, design_rate=args.design_rate,
                       realistic_banks=names(args.banks),
                       drift_sd_fraction=args.drift_sd_fraction,
                       settings=names(args.settings), onset_shape=args.onset_shape,
                       ramp_revs=args.ramp_revs, warm_start_revs=args.warm_start_revs,
                       calibration_runs=args.calibration_runs,
                       calibration_revs=args.calibration_revs, regimes=args.regimes,
                       regime_airspeed_gap_kt=args.regime_airspeed_gap_kt)
    result = run_study(study, out_dir=args.out, log=(lambda *a: None) if args.json else print)
    _print(result, args.json, '\n'.join(summary_lines(result)))
    return 0


def _fault_scales(text: str) -> tuple:
    """--flight-sd-scales 'fault=scale,...' (or 'none') as TrendSettings.flight_sd_scales."""
    if text.strip().lower() == 'none':
        return ()
    out = []
    for item in text.split(','):
        fault, sep, value = item.partition('=')
        try:
            out.append((fault.strip(), float(value)))
        except ValueError:
            sep = ''
        if not sep:
            raise ValueError(f"--flight-sd-scales = {text!r}: FAULT=SCALE, comma separated")
    return tuple(out)


def cmd_campaign(args):
    from hums_mmae.study.campaign import CampaignSpec, run_campaigns
    spec = CampaignSpec(fault=args.fault, law=args.law, onset_h=args.onset,
                        limit_hours=args.limit_hours, flight_hours=args.flight_hours,
                        runs_per_flight=args.runs_per_flight)
    from hums_mmae.core.trend import TrendSettings
    trend = {'model': args.trend_model}
    if args.trend_measurement is not None:
        trend['measurement'] = args.trend_measurement
    if args.flight_sd is not None:
        trend['flight_sd'] = args.flight_sd
    if args.flight_sd_scales is not None:
        trend['flight_sd_scales'] = _fault_scales(args.flight_sd_scales)
    if args.growth_time_constants is not None:
        text = args.growth_time_constants.strip()
        trend['growth_time_constants_h'] = () if text.lower() == 'none' else \
            tuple(_number_list(text, '--growth-time-constants'))
    if args.exponential_probability is not None:
        trend['exponential_probability'] = args.exponential_probability
    if args.flight_combination is not None:
        trend['flight_combination'] = args.flight_combination
    if args.huber_threshold is not None:
        trend['huber_threshold'] = args.huber_threshold
    settings = TrendSettings(**trend)       # a ParameterError names a bad value
    seeds = _number_list(args.aircraft, '--aircraft')
    if not seeds or min(seeds) < 0 or any(a != int(a) for a in seeds):
        raise ValueError(f'--aircraft = {args.aircraft!r}: comma-separated integer seeds >= 0')
    aircraft = [int(a) for a in seeds]
    log = (lambda *a: None) if args.json else print
    if args.path == 'resampled':
        from hums_mmae.study.campaign_pool import check_sensors, run_resampled
        sensors = None if args.sensors is None else check_sensors(args.sensors)
        pool_runs = _number_list(args.pool_runs, '--pool-runs')
        if len(pool_runs) != 2 or min(pool_runs) < 2 or any(v != int(v) for v in pool_runs):
            raise ValueError(f'--pool-runs = {args.pool_runs!r}: HEALTHY,PER_FAULT, each >= 2')
        summary = run_resampled(spec, aircraft, args.campaigns, args.seed, args.out, log=log,
                                settings=settings, healthy_runs=int(pool_runs[0]),
                                runs_per_fault=int(pool_runs[1]), pool_seed=args.pool_seed,
                                pool_dir=args.pool_dir,
                                classical_columns=not args.no_classical_columns,
                                sensors=sensors)
    else:
        if args.sensors is not None:
            raise ValueError("--sensors: with --path resampled (--path full flies the demo's "
                             'bank and calibration)')
        if aircraft != [1]:
            raise ValueError('--path full flies the demo aircraft 1 only; other aircraft '
                             '(their own calibrations): --path resampled')
        summary = run_campaigns(spec, args.campaigns, args.seed, args.out, log=log,
                                budget_s=args.budget_s, settings=settings)
    if args.json:
        summary = {k: v for k, v in summary.items() if k != 'first'}
    text = '\n'.join(summary['advisory_lines'] + [json.dumps(summary['stats'])]
                     + summary.get('columns_table', []) + [f"figure {summary.get('figure')}"])
    _print(summary, args.json, text)
    return 0


def cmd_study_detectability(args):
    from hums_mmae.study.detectability import detectability_bound
    if args.samples_per_rev < 16 or args.draws < 100:
        raise ValueError('--samples-per-rev must be >= 16 and --draws >= 100')
    if args.noise is not None and not args.noise > 0:
        raise ValueError(f'--noise = {args.noise!r}: a positive sigma')
    if args.runs < 0:
        raise ValueError(f'--runs = {args.runs}: 0 (bound only) or a positive number of runs')
    if args.budget_s is not None and not args.budget_s >= 0:
        raise ValueError(f'--budget-s = {args.budget_s!r}: seconds, >= 0')
    if args.tip_noise is not None and not args.tip_noise > 0:
        raise ValueError(f'--tip-noise = {args.tip_noise!r}: a positive sigma')
    map_sensors = [v.strip() for v in args.map_sensors.split(',') if v.strip()]
    if not map_sensors or set(map_sensors) - {'hub', 'tip'}:
        raise ValueError(f'--map-sensors = {args.map_sensors!r}: comma-separated, from hub, tip')
    if args.out is not None and Path(args.out).is_file():
        raise ValueError(f'--out = {args.out!r} is a file, not a directory')
    locations = None if args.locations is None else _number_list(args.locations, '--locations')
    depths = _number_list(args.depths, '--depths')
    map_depths = _number_list(args.map_depths, '--map-depths')
    map_locations = _number_list(args.map_locations, '--map-locations')
    from hums_truth.elastic.params import check_depth_ratio, check_location
    for a in map_depths:
        check_depth_ratio(a, '--map-depths: depth ratio a/h')
    for x in map_locations:
        check_location(x, '--map-locations: crack location')
    result = detectability_bound(args.params, depths, locations, args.samples_per_rev, args.noise,
                                 args.draws, args.seed)
    lines = ['information bound (hub loads):', f"{'x/R':>5} {'detected a/h':>13} {'localised a/h':>14}"]
    for x, row in result['smallest_depth_ratio'].items():
        lines.append(f"{x:>5} {str(row['detected']):>13} {str(row['localised']):>14}")
    if args.runs > 0:
        from hums_mmae.study.detectability import monte_carlo_map
        noise = {'hub': args.noise, 'tip': args.tip_noise}
        result['monte_carlo'] = monte_carlo_map(
            map_sensors, {k: v for k, v in noise.items() if v is not None}, args.params, map_depths,
            map_locations, args.runs, args.seed, args.draws, budget_s=args.budget_s,
            cached_only=args.cached_only)
        lines.append(f"bank's Monte-Carlo map ({args.runs} runs per cell) | bound of the same signals:")
        lines.append(f"{'sensors':>7} {'x/R':>5} {'localised a/h':>14} {'detected a/h':>13} | "
                     f"{'localised':>9} {'detected':>9}")
        for group, rep in result['monte_carlo']['sensors'].items():
            for x, row in rep['smallest_depth_ratio'].items():
                lines.append(f"{group:>7} {x:>5} {str(row['bank']['localised']):>14} "
                             f"{str(row['bank']['detected']):>13} | {str(row['bound']['localised']):>9} "
                             f"{str(row['bound']['detected']):>9}")
        if args.out is not None:
            from hums_mmae.study.figures import detectability_map_figure
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            path, _ = detectability_map_figure(result['monte_carlo'], out / 'detectability_map.png')
            result['monte_carlo']['figure'] = str(path)
    _print(result, args.json, '\n'.join(lines))
    return 0


def cmd_calibrate(args):
    from hums_mmae.tools.calibrate import calibrate_command, check_out_file, write_calibration
    check_out_file(args.out)  # before the work
    if args.harmonics == 'all':
        harmonics = None
    else:
        try:
            harmonics = int(args.harmonics)
        except ValueError:
            raise ValueError(f"--harmonics {args.harmonics!r}: an integer 0..N/2 or 'all'") from None
    if args.min_runs < 1:
        raise ValueError('--min-runs must be >= 1')
    setup = _setup(args)
    if args.regimes == 'flight_state':
        return _calibrate_regimes(args, setup, harmonics)
    cal = calibrate_command(setup, args.bags, simulate=args.simulate, truth=args.truth,
                            aircraft=args.aircraft, runs=args.runs, seed=args.seed,
                            harmonics=harmonics, min_runs=args.min_runs,
                            revs_per_run=args.revs, fit_noise=not args.no_noise_fit,
                            folds=0 if args.simulate else args.folds, out=args.out)
    if args.monte_carlo:
        if not args.simulate or args.monte_carlo < 1:
            raise ValueError('--monte-carlo RUNS needs --simulate and RUNS >= 1')
        from hums_mmae.tools.calibrate import monte_carlo_figures
        cal = monte_carlo_figures(cal, setup, args.out, truth=args.truth, aircraft=args.aircraft,
                                  runs=args.monte_carlo, seed=args.seed + 1, revs_per_run=args.revs)
    path = write_calibration(cal, args.out)
    summary = {'calibration': str(path), **cal.summary(), 'provenance': cal.provenance}
    w = cal.whiteness
    # the nominal-noise filter itself may have been skipped by the search (it did not converge)
    before = w['nominal_noise'] or {'nis_mean': float('nan'), 'lag1_max_abs': float('nan')}
    text = (f"calibration {path}: {cal.provenance['runs_used']} of {cal.provenance['runs_in']} "
            f"healthy runs used, outliers {cal.outliers or 'none'}; correction rms "
            f"{summary['correction_rms_over_sigma']:.3g} sigma, baseline standard error rms "
            f"{summary['baseline_se_rms_over_sigma']:.3g} sigma (H = {cal.harmonics}); noise "
            f"scales Q x{cal.process_noise_scale:g}, R x{cal.measurement_noise_scale:.3g}; "
            f"innovations: NIS {before['nis_mean']:.3g} -> "
            f"{w['calibrated']['nis_mean']:.3g}, |lag-1| {before['lag1_max_abs']:.3g}"
            f" -> {w['calibrated']['lag1_max_abs']:.3g}")
    if cal.provenance.get('outlier_population'):
        text += (f"\noutliers: {cal.provenance['outlier_population']} of "
                 f"{cal.provenance['runs_in']} runs lie beyond the outlier threshold, more than "
                 'a rare run: a population the healthy aircraft flies (a flight condition of its '
                 'own), kept')
    if cal.gust is not None:
        text += (f"\ngust (E18): sigma_w {cal.gust['sigma_w_m_s']:.3g} m/s, L_w "
                 f"{cal.gust['length_m']:.3g} m")
        if cal.gust.get('at_search_edge'):
            text += ("; WARNING: at the edge of the search's light-to-severe turbulence: the "
                     "gust states absorb a model error that is not turbulence (they may absorb "
                     "fault signatures too; consider --gust-model none for these sensors)")
    mc = cal.monte_carlo or {}
    if mc.get('method') == 'cross_validated_recorded_runs':   # issue 28.9: the ground station's
        cells = mc['cells']                                     # design, from the runs themselves
        text += (f"\nhealthy statistics ({mc['folds']}-fold cross-validation, each run against a "
                 f"baseline learnt without it): single-run p_FA {cells['none']['p_fa']:.2f} of "
                 f"{cells['none']['n_runs']} runs; p_D (fault signatures added to the held-out "
                 "runs) " + ", ".join(f"{f} {c['p_d']:.2f}" for f, c in cells.items()
                                      if f != 'none')
                 + "; the sequential verdict's design is in the file (hums fly --calibration)")
    elif args.bags and args.folds:
        text += ("\nWARNING: too few complete runs (fewer than 4) for the healthy statistics: "
                 "none written (hums fly refuses to design the ground station's test from the "
                 "defaults without --design-from-defaults); record more healthy runs")
    if cal.provenance.get('warm_start_revs'):   # E30: how much history each recorded run had
        short = [h for b in cal.provenance.get('bags', [])
                 for h in b.get('warm_start_history_revs', []) if h < setup.warm_start_revs]
        text += (f"\nwarm start (E30): {setup.warm_start_revs} revolutions of tacho before each "
                 "run" + (f"; {len(short)} recorded run(s) had less (the recording's start)"
                          if short else ""))
    if cal.evidence_decision is not None and cal.evidence_decision.get('rule') == 'E37':
        e = cal.evidence_decision   # E36/E37's signatures, covariance and threshold
        text += (f"\ninnovation-average decision (E37): threshold {e['threshold']:.3g} at design "
                 f"p_FA {e['design_p_fa']:g} (leave-one-out over the {e['evidence']['runs']} "
                 f"calibration runs), d' per fault "
                 + ", ".join(f"{n} {d:.3g}" for n, d in zip(setup.names[1:], e['separability'])))
        if e.get('realized_p_fa_90') is not None:   # E48: what K runs leave of the design
            low, high = e['realized_p_fa_90']
            text += (f"\n  with K = {e['calibration_runs']} calibration runs this aircraft's own "
                     f"p_FA lies in {low:.3f}-{high:.3f} (90 %, E48: the design is their mean; "
                     "more healthy runs narrow it)")
    elif cal.evidence_decision is not None:   # E31's learnt healthy statistics
        e = cal.evidence_decision
        text += (f"\nevidence decision (E31): threshold {e['threshold']:.3g} at design p_FA "
                 f"{e['design_p_fa']:g}, healthy statistics from "
                 + (e['learnt_on'] if 'learnt_on' in e else f"the {e['runs']} calibration runs "
                    "(in-sample)"))
    if w.get('skipped'):
        text += ("\nnoise search: skipped {} candidate(s) whose filter did not converge "
                 "(periodic Riccati solution): {}".format(len(w['skipped']), '; '.join(
                     f"step {s['step']} Q x{s['process_noise_scale']:g} "
                     f"R x{s['measurement_noise_scale']:.3g}" for s in w['skipped'])))
    _print(summary, args.json, text)
    return 0


def _calibrate_regimes(args, setup, harmonics):
    """`hums calibrate --simulate --regimes flight_state`: one baseline per flight regime."""
    from hums_mmae.core.calibration import CalibrationError
    from hums_mmae.tools.calibrate import calibrate_by_flight_state, write_calibration
    if not args.simulate or args.bags:
        # recorded flights would need the bags' flight-state topic per run: not built yet
        raise CalibrationError('--regimes flight_state: only with --simulate (recorded flights '
                               'are calibrated as one regime)')
    if args.monte_carlo:
        raise CalibrationError('--monte-carlo with --regimes flight_state: not supported (the '
                               "ground station's design figures are per regime)")
    cal_set = calibrate_by_flight_state(setup, truth=args.truth, aircraft=args.aircraft,
                                        runs=args.runs, seed=args.seed, harmonics=harmonics,
                                        min_runs=args.min_runs, revs_per_run=args.revs,
                                        fit_noise=not args.no_noise_fit)
    path = write_calibration(cal_set, args.out)
    summary = {'calibration': str(path), 'regimes': [
        {'regime': c.regime.to_dict(), **c.summary(), 'provenance': c.provenance}
        for c in cal_set.calibrations]}
    lines = [f"calibration {path}: {len(cal_set.calibrations)} flight regime(s)"]
    for c in cal_set.calibrations:
        s = c.summary()
        lines.append(f"  {c.regime.describe()}: {c.provenance['runs_used']} of "
                     f"{c.provenance['runs_in']} runs (truth flight conditions "
                     f"{c.provenance['truth_flight_conditions']}), correction rms "
                     f"{s['correction_rms_over_sigma']:.3g} sigma, noise scales "
                     f"Q x{c.process_noise_scale:g}, R x{c.measurement_noise_scale:.3g}, NIS "
                     f"{c.whiteness['calibrated']['nis_mean']:.3g}")
    _print(summary, args.json, '\n'.join(lines))
    return 0


def cmd_experiment(args):
    from hums_mmae.core.experiment import experiment_report
    result = experiment_report(args.pfa, args.pd, args.target_pfa, args.target_pd, args.n_max)
    _print(result, args.json, json.dumps(result, indent=1, default=_jsonable))
    return 0


def cmd_bench(args):
    if args.soak is not None:
        from hums_mmae.bench.soak import soak
        result = soak(args.soak, Path(args.out) if args.out else None)
    elif args.ros:
        from hums_mmae.bench.flights import ros_bench
        result = ros_bench(args)
    elif getattr(args, 'node', False):
        from hums_mmae.bench.node import bench_node
        result = bench_node(flights=args.flights, flight_runs=args.flight_runs,
                            variants=getattr(args, 'flight_variants', None))
    elif getattr(args, 'startup', False):
        from hums_mmae.bench.startup import bench_startup
        result = bench_startup()
    elif getattr(args, 'study_scaling', False):
        from hums_mmae.bench.main import bench_study_scaling
        result = bench_study_scaling()
    elif getattr(args, 'calibration', False):
        from hums_mmae.bench.calibration import bench_calibration
        result = bench_calibration()
    elif args.truth:
        from hums_mmae.bench.core import bench_truth
        result = bench_truth(runs=args.runs)
    elif args.study:
        from hums_mmae.bench.main import bench_study
        result = bench_study(args.scheduler, args.study_out, args.study_cases)
    else:
        from hums_mmae.bench.main import bench
        result = bench(runs=args.runs)
    print(json.dumps(result, indent=1, default=_jsonable))
    return 0


def cmd_fly(args):
    from hums_mmae.tools import fly

    return fly.run(args)


def cmd_replay(args):
    from hums_mmae.tools import replay

    return replay.run(args)


def cmd_monitor(args):
    from hums_mmae.tools import monitor

    return monitor.run(args)


def cmd_analyze(args):
    from hums_mmae.tools import analyze

    return analyze.run(args)


def cmd_bag_recover(args):
    import sys

    from hums_mmae.tools import bagio

    try:
        src = bagio.resolve_bag(args.bag)
        out = Path(args.out) if args.out else src.with_name(src.name + "_recovered")
        if out.exists():
            raise bagio.BagError(f"--out {out} exists already")
        before = bagio.bag_info(src)
        done = bagio.recover_bag(src, out)
        after = bagio.bag_info(done)
    except bagio.BagError as e:
        print(f"hums bag recover: {e}", file=sys.stderr)
        return 2
    print(f"{done}: {sum(after.counts.values())} messages"
          + (f" ({before.truncated_bytes} bytes after the last complete chunk dropped)"
             if before.truncated_bytes else "")
          + ("; the original was already complete" if before.complete else ""))
    return 0
