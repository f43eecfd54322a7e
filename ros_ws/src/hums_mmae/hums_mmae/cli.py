"""`hums`: the command line of the rotor HUMS prototype. `hums COMMAND --help` explains each.

This module only builds the parser and dispatches to hums_mmae.commands; it imports nothing
heavy, so `hums --help` and `hums COMMAND --help` answer at once.
"""
from __future__ import annotations

import argparse
import sys

from hums_mmae.study.case_names import (
    CASE9_AIRCRAFT,
    CASE9_K,
    CASE9_RUNS,
    CASE9_SENSORS,
    CASE10_AIRCRAFT,
    CASE10_CALIBRATION_RUNS,
    CASE10_COLUMNS,
    CASE10_ENVIRONMENTS,
    CASE10_REVS,
    CASE10_RUNS,
    CASE10_SENSORS,
    CASES,
)
from hums_mmae.tools import options
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS

# the true faults a command accepts ('none' = undamaged); hums_truth.rigid.faults.FAULT_NAMES, checked
# by the tests (importing the rotor model here would cost the --help its speed)
FAULT_CHOICES = ('none', 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture')


def _case_numbers(text: str) -> tuple:
    """'1-7' or '3,4,8' -> the study's case names (case_names.CASES), in case order."""
    by_number = {n: name for name, n in CASES.items()}
    try:
        numbers = set()
        for part in text.split(','):
            lo, dash, hi = part.strip().partition('-')
            numbers.update(range(int(lo), int(hi if dash else lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: case numbers as N-M or N,N,...') from None
    unknown = sorted(numbers - set(by_number))
    if unknown or not numbers:
        raise argparse.ArgumentTypeError(f'{text!r}: the study has cases {min(by_number)}-'
                                         f'{max(by_number)} (hums study all)')
    return tuple(by_number[n] for n in sorted(numbers))


def _names(text: str) -> tuple:
    """'a,b' -> ('a', 'b'); the names are checked where they are used."""
    names = tuple(x.strip() for x in text.split(',') if x.strip())
    if not names:
        raise argparse.ArgumentTypeError(f'{text!r}: NAME,NAME,...')
    return names


SENSORS_DEFAULT = 'tip'   # of every one-bank command; hums fly's: options.FLY_DEFAULTS (the same)


def _add_bank_options(p, sensors_default=SENSORS_DEFAULT):
    p.add_argument('--sensors', action=options.SensorsAction, default=sensors_default,
                   valid=('tip', 'hub', 'accel'),
                   help='sensor groups: tip hub accel, as tip hub or tip,hub (default '
                        '%(default)s)')
    p.add_argument('--noise', type=float, default=None,
                   help='noise sigma of the tip group [m, rad] (or of the single group given); '
                        'default: the nominal sigma of each group')
    p.add_argument('--level', type=int, default=3,
                   help='bank damage level k = 1..5: every damaged hypothesis at its k-th level')
    p.add_argument('--samples-per-rev', type=int, default=128, help='32..512 (default 128)')
    p.add_argument('--p-min', type=float, default=5e-4, help='probability floor of E9 (default 5e-4)')
    p.add_argument('--process-noise-scale', type=float, default=1.0,
                   help="filters' process noise sigma / truth's (compensation, default 1)")
    p.add_argument('--measurement-noise-scale', type=float, default=1.0,
                   help="filters' sensor noise sigma / truth's (R compensation, default 1)")
    p.add_argument('--known-inputs', choices=('none', 'rotor_speed'), default='none',
                   help="rotor_speed: the filters take the tacho-measured rotor-speed deviation "
                        "and its rate as known inputs (E16, docs/method.md); none: they assume "
                        "the design speed (default %(default)s)")
    p.add_argument('--gust-model', choices=('none', 'dryden'), default='none',
                   help="dryden: every filter is augmented with the gust's shaping states "
                        "(E18, docs/method.md 2.2), their intensity and scale learnt by "
                        "hums calibrate or given by --gust-sigma and --gust-length; none: gusts "
                        "are white held loads (default %(default)s)")
    p.add_argument('--gust-sigma', type=float, default=None,
                   help="with --gust-model dryden: the gust's vertical intensity sigma_w [m/s] "
                        "(default: the calibration's)")
    p.add_argument('--gust-length', type=float, default=None,
                   help="with --gust-model dryden: the gust's Dryden scale L_w [m] (default: "
                        "the calibration's)")
    p.add_argument('--params', default=None,
                   help='rotor parameter YAML (default: packaged data/articulated.yaml; with '
                        '--blade elastic an edited copy of data/elastic.yaml)')


def _add_revs_option(p, *flags, help_extra=''):
    """--revs: the single run's length in revolutions (hums_truth.acquisition)."""
    p.add_argument(*(flags or ('--revs',)), dest='revs', type=options.number(int, 1, MAX_RUN_REVS),
                   default=DEFAULT_RUN_REVS,
                   help=f'revolutions of a single run, 1..{MAX_RUN_REVS}; the verdict is the '
                        f"decision of its last (default {DEFAULT_RUN_REVS}, the paper's){help_extra}")


def _add_calibration_option(p):
    p.add_argument('--calibration', default=None, metavar='CAL.json',
                   help='calibrated baseline from `hums calibrate`: every hypothesis predicts '
                        "the aircraft's own healthy output plus its model change; the file's "
                        'noise scales multiply the two above (docs/calibration.md)')


def _add_truth_options(p):
    p.add_argument('--truth', default='ideal', help="truth fidelity: ideal (the filters' model), "
                   'realistic (every effect), an acquisition environment (calm, light_1000ft, '
                   'light_100ft, moderate: docs/rotor.md) or effect names, comma separated: dynamic_inflow, '
                   'tolerances, damper_temperature, rotor_speed, turbulence, sensors, '
                   'flight_condition, severity_spread (magnitudes: truth_fidelity in --params)')
    p.add_argument('--aircraft', type=int, default=0,
                   help='seed of the as-built aircraft (tolerances, sensor calibration, flights)')


def _add_classical_options(p):
    p.add_argument('--detector', default='bank', choices=('bank', 'classical'),
                   help='bank: the MMAE filter bank (default); classical: the fielded-HUMS '
                        'detector on the same truth runs (TSA harmonics, Mahalanobis distance to '
                        "the aircraft's healthy runs, nearest model signature; docs/method.md 5.1)")
    g = p.add_argument_group('classical detector (--detector classical)')
    g.add_argument('--training-runs', type=int, default=30,
                   help='healthy runs of the same aircraft and truth it learns from, another seed '
                        '(default %(default)s)')
    g.add_argument('--training-sessions', type=int, default=1,
                   help='truth calls the training runs are flown in, each its own seed (default '
                        '%(default)s: one, as hums calibrate --simulate)')
    g.add_argument('--classical-harmonics', type=int, default=2,
                   help='harmonics 0..H of the synchronous average per channel (default %(default)s)')
    g.add_argument('--window-revs', type=int, default=None,
                   help='average the last W revolutions of a run (default: all)')
    g.add_argument('--design-pfa', type=float, default=0.05,
                   help='design false-alarm probability of the threshold (default %(default)s)')
    g.add_argument('--classical-threshold', default='chi2', choices=('chi2', 'leave_one_out', 'held_out'),
                   help='chi2: the chi-square quantile; leave_one_out: the empirical one over the '
                        'training runs; held_out: over as many more healthy runs (default %(default)s)')
    g.add_argument('--identification', default='glrt', choices=('glrt', 'fixed'),
                   help='glrt: nearest signature direction, amplitude free (default); fixed: at '
                        'the modelled amplitude')
    g.add_argument('--no-speed-regressor', action='store_true',
                   help="do not regress the features on the runs' tacho-measured rotor speed")


def _add_tool_commands(sub) -> None:
    """fly, replay, monitor, analyze: the ROS 2 operator tools."""
    p = sub.add_parser(
        "fly", help="simulated flight of the ROS 2 system (truth, MMAE, ground station, "
        "recorder): per-revolution decisions, the final verdict, a bag under bags/",
        description="Launch ros_ws/launch/hums_flight.py: truth -> MMAE -> ground station, "
        "everything recorded. --json prints the verdict, the decisions, the bag path and per "
        "topic the messages published and recorded.")
    options.add_fly_arguments(p)
    p.set_defaults(command='cmd_fly')

    p = sub.add_parser(
        "replay", help="republish a recorded flight (raw bytes, original timing)",
        description="Replay a recorded flight: republish the bag's raw CDR messages with their original timing.")
    options.add_replay_arguments(p)
    p.set_defaults(command='cmd_replay')

    p = sub.add_parser(
        "monitor", help="live terminal dashboard of a running system (optionally Foxglove "
        "WebSocket on 127.0.0.1)",
        description='live terminal dashboard of a running HUMS system (+ optional Foxglove bridge)')
    options.add_monitor_arguments(p)
    p.set_defaults(command='cmd_monitor')

    bag = sub.add_parser("bag", help="bag maintenance: recover a bag cut off by a crash"
                         ).add_subparsers(dest="bag_command", required=True, metavar="SUBCOMMAND")
    p = bag.add_parser(
        "recover", help="rewrite a bag cut off by a crash (recorder killed: no metadata.yaml, no "
        "MCAP summary) as a complete bag, up to its last complete chunk",
        description="Rewrite a cut-off bag as a complete rosbag2 (MCAP) bag that every rosbag2 / "
        "MCAP tool reads. The original is left as it is.")
    p.add_argument("bag", help="the cut-off rosbag2 directory (or its flight directory)")
    p.add_argument("--out", default=None,
                   help="where to write the complete bag (default: <bag>_recovered)")
    p.set_defaults(command="cmd_bag_recover")

    p = sub.add_parser(
        "analyze", help="offline analysis of a recorded flight: re-run the bank, compare with "
        "the recorded probabilities, plots and a short report",
        description='recorded-flight analysis, no ROS graph needed')
    options.add_analyze_arguments(p)
    p.set_defaults(command='cmd_analyze')


# ---------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = options.HumsParser(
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
    p.add_argument('--samples-per-rev', type=int, default=128,
                   help='samples per revolution N, 32..512')
    p.add_argument('--params', default=None, help='rotor parameter YAML (default: packaged)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_model_check')
    p = model.add_parser('mismatch', help="model error: rms of (noise-free truth - each filter's "
                         'prediction) per channel over the noise sigma and over each fault '
                         'signature, and a PNG per sensor set')
    p.add_argument('--sensors', action=options.SensorsAction, default='tip,hub,accel',
                   help='sensor sets, as tip hub accel or tip,hub,accel')
    _add_truth_options(p)
    p.add_argument('--runs', type=options.number(int, 1), default=4, help='truth runs (default 4)')
    p.add_argument('--healthy-runs', type=int, default=30,
                   help="healthy runs K (with noise) of the ideal truth and of the truth examined "
                        "that give the disturbance covariance of the separability d' (default 30)")
    p.add_argument('--out', default='out/mismatch', help='output directory of the PNGs')
    p.add_argument('--samples-per-rev', type=int, default=128, help='samples per revolution N')
    p.add_argument('--params', default=None, help='rotor parameter YAML (default: packaged)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_model_mismatch')

    p = sub.add_parser('signatures', help='noise-free fault signatures (faulty - baseline over one '
                       'revolution): a PNG and a JSON of peak differences per sensor set')
    p.add_argument('--sensors', action=options.SensorsAction, default='tip,hub,accel',
                   help='sensor groups, comma separated: tip, hub, accel')
    p.add_argument('--blade', default='rigid', choices=('rigid', 'elastic'),
                   help='elastic: crack signatures of the hingeless blade (hub loads)')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--samples-per-rev', type=int, default=128,
                   help='samples per revolution N, 32..512')
    p.add_argument('--params', default=None, help='rotor parameter YAML (default: packaged)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_signatures')

    p = sub.add_parser('run', help='one single run (--revs revolutions): truth, bank, verdict, and '
                       'optionally the probability time history plot')
    _add_bank_options(p)
    p.add_argument('--fault', default='pitch_link', choices=FAULT_CHOICES, help='true fault')
    p.add_argument('--true-level', type=int, default=None, help='level of the true fault '
                   '(default: the bank level)')
    p.add_argument('--blade', type=int, default=0, choices=(0, 1), help='faulty blade')
    p.add_argument('--seed', type=int, default=0, help='seed of the noise')
    _add_truth_options(p)
    p.add_argument('--hypotheses', default='level', choices=('level', 'case3'),
                   help="bank: every fault at --level, or the one-level set of study cases 3, 4, 8")
    _add_calibration_option(p)
    _add_revs_option(p)
    p.add_argument('--plot', default=None, help='write the probability plot (PNG) here')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_run')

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
    p.add_argument('--runs', type=options.number(int, 1), default=150,
                   help='maximum runs (default 150)')
    p.add_argument('--batch', type=int, default=50, help='runs per batch (default 50)')
    p.add_argument('--tol', type=float, default=0.03, help='standard-error tolerance (default 0.03)')
    p.add_argument('--seed', type=int, default=0, help='seed of the noise')
    _add_truth_options(p)
    p.add_argument('--hypotheses', default='level', choices=('level', 'case3'),
                   help="bank: every fault at --level, or the one-level set of study cases 3, 4, 8")
    _add_calibration_option(p)
    _add_classical_options(p)
    _add_revs_option(p, help_extra='; a --calibration should come from runs of this length')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_cell')

    p = study.add_parser('calibrated', help='study case 9: the calibrated baseline on the '
                         'realistic truth (case-3 bank, tip, hub and accel): uncalibrated, calibrated '
                         'on K = 1, 3, 10, 30 healthy runs, on another aircraft, at another damper '
                         'temperature, against the ideal truth; table, figure')
    p.add_argument('--out', default='out/study', help='output directory (case9.json, PNG)')
    p.add_argument('--runs', type=options.number(int, 1), default=CASE9_RUNS,
                   help='runs per cell (default %(default)s)')
    p.add_argument('--sensors', action=options.SensorsAction, default=','.join(CASE9_SENSORS),
                   help='sensor sets, comma separated (default %(default)s)')
    p.add_argument('--aircraft', default=','.join(map(str, CASE9_AIRCRAFT)),
                   help='aircraft seeds, comma separated (default %(default)s)')
    p.add_argument('--k', default=','.join(map(str, CASE9_K)),
                   help='healthy calibration runs, comma separated (default %(default)s)')
    p.add_argument('--budget-s', type=float, default=None,
                   help='stop starting cells after this many seconds; the rest are listed')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_calibrated')

    p = study.add_parser('disturbance', help='study case 10: the case-3 bank on fresh aircraft in '
                         'the acquisition environments (calm, light turbulence at 1000 ft and 100 ft), '
                         "runs of 5 and 50 revolutions: the ideal bank, today's calibrated bank, the "
                         'disturbance-aware bank and the classical detector side by side; p_FA, p_I '
                         'per fault, smallest p_D with their standard errors and spread over aircraft')
    p.add_argument('--out', default='out/study', help='output directory (case10.json, case10.md; '
                   'default %(default)s)')
    p.add_argument('--scheduler', default=None, help="Dask scheduler address; 'local' runs "
                   'without Dask; default: a local Dask cluster sized to the machine')
    p.add_argument('--runs', type=options.number(int, 1), default=CASE10_RUNS,
                   help='runs per cell (default %(default)s; every run kept)')
    p.add_argument('--sensors', action=options.SensorsAction, default=','.join(CASE10_SENSORS),
                   help='sensor sets, comma separated (default %(default)s)')
    p.add_argument('--environments', default=','.join(CASE10_ENVIRONMENTS),
                   help='acquisition environments, comma separated (default %(default)s)')
    p.add_argument('--revs', default=','.join(map(str, CASE10_REVS)),
                   help='single-run lengths in revolutions, comma separated (default %(default)s)')
    p.add_argument('--aircraft', default=','.join(map(str, CASE10_AIRCRAFT)),
                   help='aircraft seeds, comma separated (default %(default)s: seeds no other case '
                        'uses)')
    p.add_argument('--calibration-runs', type=options.number(int, 3),
                   default=CASE10_CALIBRATION_RUNS,
                   help='healthy runs K of each calibration and of the classical training '
                        '(default %(default)s)')
    p.add_argument('--columns', default=','.join(CASE10_COLUMNS),
                   help='columns to run, comma separated (default %(default)s; '
                        'disturbance_aware_e37: the disturbance-aware bank with the warm start, '
                        'E30, deciding on the synchronous average of its innovations, E36, E37, '
                        'which needs --calibration-runs >= 19; tacho_aware_e37: the same '
                        'decision on the same bank without its gust states; '
                        'disturbance_aware_e31, by name only: the same bank with the evidence '
                        'decision, E31). The report checks the goals of issue 27 on every '
                        'column, and on the recommended bank (per sensor set the E37 column '
                        'chosen for it: tacho_aware_e37 on accel, else disturbance_aware_e37), '
                        'and each bank beside the classical detector')
    p.add_argument('--seed', type=int, default=0, help='seed of the noise')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_disturbance')

    p = study.add_parser('sequential', help="the ground station's verdict modes measured "
                         '(docs/method.md 6.3): per truth class a cell of single runs with their '
                         'evidence (E19); the design (E20) learnt on half the runs, the OC and the '
                         'ASN of the sequential, identity and n_of_nd modes from run sequences '
                         'resampled from the other half')
    p.add_argument('--banks', default='ideal,demo', help="banks: 'ideal' (ideal truth, hub, "
                   "the paper's filters), 'demo' (realistic aircraft 1, the demo's "
                   "calibrated disturbance-aware bank), 'blind' (realistic aircraft 1, the "
                   'paper\'s filters calibrated by --blind-calibration); default %(default)s')
    p.add_argument('--blind-calibration', default='', help="bank 'blind': its calibration "
                   '(hums calibrate --simulate --truth realistic --aircraft 1 --runs 30 '
                   '--sensors hub --hypotheses level)')
    p.add_argument('--runs', type=options.number(int, 4), default=200,
                   help='single runs per truth class (default %(default)s)')
    p.add_argument('--sequences', type=options.number(int, 1), default=1000,
                   help='resampled run sequences per truth class and mode (default %(default)s)')
    p.add_argument('--alpha', type=float, default=0.01, help='design false-verdict rate')
    p.add_argument('--beta', type=float, default=0.01, help='design missed-verdict rate')
    p.add_argument('--seed', type=int, default=3000, help='seed of the runs and the resampling')
    p.add_argument('--threshold-folds', type=options.number(int, 0), default=5,
                   help="the sequential test's thresholds from the design runs' log ratios "
                   'cross-fitted in this many folds (E34; default %(default)s); 0: Wald\'s '
                   'thresholds (E20)')
    p.add_argument('--splits', type=options.number(int, 1), default=1,
                   help='also the sequential mode over this many design / held-out splits of '
                   "the same runs (seeds --seed, --seed + 1, ...): its error rates' and ASN's "
                   'spread (default %(default)s: the one split)')
    p.add_argument('--out', default='out/sequential', help='output directory (sequential.json, '
                   'sequential.md, design_<bank>.json: the design learnt on all runs, the ground '
                   "station's design_file; default %(default)s)")
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_sequential')

    p = study.add_parser('severity', help='the severity estimate per run (E21-E23, a severity '
                         'sub-bank of the fault over a grid): bias, rms error and 90 %% interval '
                         'coverage per fault and sensor set at 0.5, 1 and 1.5 x the case-3 '
                         "bank's change, on the ideal truth and on the realistic truth (the "
                         'disturbance-aware bank calibrated on 30 healthy runs)')
    p.add_argument('--out', default='out/severity', help='output directory (severity.json, '
                   'severity.md, severity_cells.jsonl: finished cells, kept; default %(default)s)')
    p.add_argument('--runs', type=options.number(int, 1), default=40,
                   help='runs per cell (default %(default)s)')
    p.add_argument('--sensors', action=options.SensorsAction, default='hub,accel',
                   help='sensor sets (default %(default)s)')
    p.add_argument('--faults', default='pitch_link,lag_damper,pitch_bearing,moisture',
                   help='faults (default %(default)s)')
    p.add_argument('--truths', default='ideal,realistic', help='truths (default %(default)s)')
    p.add_argument('--factors', default='0.5,1,1.5', help="true changes as multiples of the "
                   "bank's (default %(default)s)")
    p.add_argument('--aircraft', type=int, default=1, help='realistic aircraft (default 1)')
    p.add_argument('--seed', type=int, default=0, help='seed of the noise')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_severity')

    p = study.add_parser('onset', help='faults that start during a flight (E27-E29): the '
                         "bank's detection delay in revolutions (median, 95th percentile) per "
                         'fault and sensor set after a step onset, against its false alarms per '
                         'flight hour on long healthy flights, for the transition-model settings '
                         "and the CUSUM, beside the classical HUMS detector's CUSUM and the "
                         "separability bound (E41) on the same runs, on the ideal and the "
                         'realistic truth; the trade-off plot')
    p.add_argument('--out', default='out/onset', help='output directory (onset.json, onset.md, '
                   'onset_tradeoff.png; default %(default)s)')
    p.add_argument('--sensors', action=options.SensorsAction, default='tip,hub',
                   help='sensor sets (default %(default)s)')
    p.add_argument('--faults', default='pitch_link,lag_damper,pitch_bearing,moisture',
                   help='faults (default %(default)s)')
    p.add_argument('--truths', default='ideal,realistic', help='truths (default %(default)s)')
    p.add_argument('--aircraft', type=options.number(int, 0), default=93,
                   help='realistic aircraft (default %(default)s: no other case flies it)')
    p.add_argument('--banks', default='calibrated,disturbance_aware',
                   help="the realistic truth's banks (default %(default)s)")
    p.add_argument('--drift-sd-fraction', type=options.number(float, 0.0), default=0.5,
                   help="the drift's k: the CUSUM's (E28) drift max(0, healthy mean + k sd) per fault "
                   '(default %(default)s)')
    p.add_argument('--onset-runs', type=options.number(int, 1), default=24,
                   help='onset runs per fault (default %(default)s)')
    p.add_argument('--onset-revs', type=options.number(int, 3), default=12,
                   help='revolutions per onset run (default %(default)s)')
    p.add_argument('--onset-rev', type=options.number(int, 1), default=4,
                   help='the revolution the fault starts at (default %(default)s)')
    p.add_argument('--healthy-runs', type=options.number(int, 2), default=16,
                   help='long healthy flights (default %(default)s)')
    p.add_argument('--healthy-revs', type=options.number(int, 3), default=100,
                   help='revolutions per healthy flight (default %(default)s)')
    p.add_argument('--design-rate', type=float, default=0.1, help="the CUSUM's design false "
                   'alarms per flight hour (default %(default)s)')
    p.add_argument('--settings', default='floor,markov_1e-2,markov_1e-5',
                   help="the bank's transition-model settings (default %(default)s)")
    p.add_argument('--onset-shape', choices=('step', 'ramp'), default='step',
                   help="the fault's onset: a step, or a ramp over --ramp-revs revolutions; the "
                   "delay is counted from the ramp's start (default %(default)s)")
    p.add_argument('--ramp-revs', type=options.number(int, 1), default=4,
                   help="a ramp's revolutions (default %(default)s)")
    p.add_argument('--warm-start-revs', type=options.number(int, 0), default=0,
                   help="the realistic disturbance-aware bank's warm start (E30) from the rotor "
                   'speed of this many revolutions before the run (default %(default)s: off)')
    p.add_argument('--calibration-runs', type=options.number(int, 2), default=30,
                   help="the realistic banks' calibration: healthy runs (default %(default)s)")
    p.add_argument('--calibration-revs', type=options.number(int, 1, MAX_RUN_REVS),
                   default=DEFAULT_RUN_REVS,
                   help="the realistic banks' calibration: revolutions per healthy run "
                   '(default %(default)s)')
    p.add_argument('--regimes', choices=('none', 'flight_state'), default='none',
                   help="the realistic banks' baselines: one for every flight state, or one per "
                   'regime of the measured flight state (default %(default)s)')
    p.add_argument('--regime-airspeed-gap-kt', type=options.number(float, 0.0, low_open=True),
                   default=3.0,
                   help='--regimes flight_state: runs whose measured airspeeds are within this '
                   'gap [kt] are one regime (default %(default)s, docs/method.md 4.1)')
    p.add_argument('--seed', type=int, default=9300, help='seed of the runs (default %(default)s)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_onset')

    p = study.add_parser('detectability', help='crack detectability map, information bound: the '
                         'smallest physical crack a/h detected and localised per true location '
                         '(ideal matched-filter classifier on the hub-load signatures)')
    p.add_argument('--params', default=None, help='an edited copy of data/elastic.yaml')
    p.add_argument('--depths', default='0.1,0.2,0.3,0.4,0.5',
                   help='grid of crack depth ratios a/h, comma-separated (default %(default)s)')
    p.add_argument('--locations', default=None, help='true x/R, comma-separated (default: the '
                   "parameter file's truth_locations)")
    p.add_argument('--noise', type=float, default=None, help='hub-load sensor sigma [N, N m] '
                   '(default 1 kN, 1 kN m)')
    p.add_argument('--samples-per-rev', type=int, default=64, help='signature sampling')
    p.add_argument('--draws', type=int, default=20000, help='noise draws of the classifier')
    p.add_argument('--seed', type=int, default=0, help='seed of the noise draws')
    p.add_argument('--runs', type=options.number(int, 1), default=50,
                   help="the bank's Monte-Carlo map: runs per cell "
                   '(cells cached; 0 = the information bound only; default %(default)s)')
    p.add_argument('--map-sensors', default='hub,tip', help='sensor sets of the Monte-Carlo map, '
                   'comma-separated, from hub, tip (default %(default)s)')
    p.add_argument('--map-depths', default='0.1,0.2,0.3,0.4,0.5', help='a/h ladder of the '
                   'Monte-Carlo map, bisected per location (default %(default)s)')
    p.add_argument('--map-locations', default='0.1,0.3,0.5,0.7,0.9', help='true x/R of the '
                   'Monte-Carlo map (default %(default)s)')
    p.add_argument('--tip-noise', type=float, default=None, help='tip sensor sigma of the map '
                   '[m, rad] (default 1e-3)')
    p.add_argument('--budget-s', type=float, default=None, help='the Monte-Carlo map starts no new '
                   'a/h level after this many seconds (unresolved searches reported as ranges)')
    p.add_argument('--cached-only', action='store_true', help='the Monte-Carlo map from cached '
                   'cells only (no new cell is run)')
    p.add_argument('--out', default=None, help='write the map figure (PNG) into this directory')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_study_detectability')

    for name, number in (('all', None), *CASES.items()):
        p = study.add_parser(name, help='every case of the study (1-7)' if number is None else
                             f'study case {number} ({name})')
        p.add_argument('--out', default='out/study', help='output directory (JSON, PNG, report.md; '
                       'default %(default)s)')
        p.add_argument('--scheduler', default=None, help="Dask scheduler address; 'local' runs "
                       'without Dask; default: a local Dask cluster sized to the machine')
        p.add_argument('--runs', type=options.number(int, 1), default=150,
                       help='maximum runs per cell')
        p.add_argument('--case8-runs', type=int, default=None,
                       help='runs of every realistic-truth cell (case 8 and the realistic column '
                            'of the case 3, 4, 5 tables; default: --runs)')
        p.add_argument('--case8-tiers', default=None,
                       help='case 8: run only these tiers of cells, comma separated (1 ideal and '
                            'realistic, 2 effects alone undamaged, 3 realistic Q/R x3, 4 other '
                            'aircraft undamaged, 5 ideal Q/R x3, 6 effects alone with faults, 7 '
                            'other aircraft with faults, 8 the rest of the Q/R sweep); default all')
        p.add_argument('--seed', type=int, default=0, help='seed of the noise')
        p.add_argument('--samples-per-rev', type=int, default=128,
                   help='samples per revolution N, 32..512')
        p.add_argument('--quick', action='store_true', help='reduced grid and runs (a smoke run)')
        p.add_argument('--json', action='store_true', help='print the result as JSON')
        p.set_defaults(command='cmd_study_cases')

    p = sub.add_parser('fleet', help="every aircraft's verdicts in a ground-station store "
                       '(issue 30: several aircraft share one store, parameter aircraft)')
    p.add_argument('store', help='the ground-station SQLite store')
    p.add_argument('--json', action='store_true', help='print the report as JSON')
    p.set_defaults(command='cmd_fleet')

    p = sub.add_parser('calibrate', help="calibrated baseline from healthy flights: the "
                       "aircraft's periodic output per phase (TSA), Q/R scales that whiten the "
                       'healthy innovations, outlier runs; a versioned JSON (docs/calibration.md)',
                       description='hums calibrate BAG_OR_FLIGHT_DIR... --out cal.json, or '
                       'hums calibrate --simulate --truth realistic --aircraft SEED --runs K '
                       '--out cal.json. The bank options say which bank it is for.')
    p.add_argument('bags', nargs='*', metavar='BAG_OR_FLIGHT_DIR',
                   help='recorded healthy flights (rosbag2 or `hums fly` flight directories)')
    p.add_argument('--out', required=True, help='the calibration file to write (JSON)')
    p.add_argument('--simulate', action='store_true',
                   help='calibrate on simulated healthy runs instead of bags')
    _add_truth_options(p)
    p.add_argument('--runs', type=options.number(int, 1), default=30,
                   help='with --simulate: healthy runs K')
    p.add_argument('--seed', type=int, default=0, help='with --simulate: seed of the runs')
    # the default of every one-bank command (fly, run, study cell): a calibration is for the
    # bank that flies it (issue 28.11: calibrate's was hub, fly's tip)
    _add_bank_options(p)
    p.add_argument('--hypotheses', default='level', choices=('level', 'case3'),
                   help='bank the calibration is for (only its baseline is used)')
    p.add_argument('--harmonics', default='8', help='harmonics H of the rotor speed kept in the '
                   "correction (aircraft - model), or 'all' for the plain TSA (default 8: "
                   'docs/calibration.md, choice of H)')
    p.add_argument('--min-runs', type=int, default=3,
                   help='fewest complete healthy runs accepted (default 3)')
    _add_revs_option(p, '--revs', '--revs-per-run',
                     help_extra=': calibrate on runs as long as the runs the bank will decide; '
                                '--monte-carlo flies runs of this length too')
    p.add_argument('--monte-carlo', type=int, default=0, metavar='RUNS',
                   help='with --simulate: also fly the calibrated bank RUNS runs per true case '
                        'on the same truth and store its single-run p_FA / p_D (the ground '
                        "station's design figures for `hums fly --calibration`)")
    p.add_argument('--folds', type=options.number(int, 0), default=5, metavar='K',
                   help="from recorded flights: the healthy statistics the ground station "
                        "designs its test from (each run's evidence and decision against a "
                        "baseline learnt without it: K-fold cross-validation of the runs; the "
                        "single-run p_FA and the sequential verdict's design, written into the "
                        "calibration; docs/calibration.md); 0: none (hums fly then refuses to "
                        "design from the defaults without --design-from-defaults)")
    p.add_argument('--no-noise-fit', action='store_true',
                   help='keep the nominal Q and R (only the periodic baseline)')
    p.add_argument('--warm-start-revs', type=options.number(int, 0, 160), default=0, metavar='H',
                   help="a bank with E30's warm start (docs/method.md 2.1; needs --known-inputs "
                        "rotor_speed): each run's filters start from their response to the "
                        'tacho-measured rotor speed of the H revolutions before it, from the '
                        "recording's own tacho (its first run from the truth's tacho pre-roll, "
                        "or from x0 without one, as the MMAE node) or the "
                        "simulated runs' pre-run tacho; 0: from x0 (default %(default)s)")
    p.add_argument('--decision', default='argmax', choices=('argmax', 'evidence', 'innovation_tsa'),
                   help="evidence: a bank deciding by E31, whose healthy statistics are learnt "
                        'into the calibration (from recordings on the --folds held-out runs, '
                        'else on the calibration runs themselves); innovation_tsa: by E37, the '
                        "average of the baseline filter's innovations (E36): its signatures, "
                        'shrunk covariance and leave-one-out threshold learnt on the calibration '
                        'runs (at least 19 at p_FA 0.05); argmax: E11 (default %(default)s)')
    p.add_argument('--design-p-fa', type=options.number(float, 0.0, 1.0, low_open=True),
                   default=0.05, metavar='P',
                   help="with --decision evidence / innovation_tsa: E31's / E37's design "
                        'single-run p_FA (default %(default)s)')
    p.add_argument('--regimes', default='none', choices=('none', 'flight_state'),
                   help="with --simulate: 'flight_state' learns one baseline per flight regime, "
                        "the healthy runs grouped by their measured airspeed and gross weight "
                        "(one file of several regimes, docs/calibration.md); 'none' (default): "
                        'one baseline for every flight state')
    p.add_argument('--json', action='store_true', help='print the calibration summary as JSON')
    p.set_defaults(command='cmd_calibrate')

    p = sub.add_parser('campaign', help="a simulated campaign (issue 31): the demo aircraft's "
                       'flights with a fault growing over flight hours (a linear or exponential '
                       'law from an onset), each flight\'s severity (E21-E23), the trend (E24-E26) '
                       'and the maintenance advisory, with a plot; --campaigns K: the advisory '
                       'timing over K campaigns')
    p.add_argument('--fault', default='pitch_link', choices=FAULT_CHOICES,
                   help="the growing fault ('none': a healthy campaign; default %(default)s)")
    p.add_argument('--law', default='linear', choices=('linear', 'exponential'),
                   help='growth law (default %(default)s)')
    p.add_argument('--onset', type=float, default=20.0, help='onset [flight hours] (default 20)')
    p.add_argument('--limit-hours', type=float, default=120.0,
                   help='the law reaches the limit at these flight hours (default 120)')
    p.add_argument('--flight-hours', type=float, default=2.0,
                   help='flight hours between flights (default 2)')
    p.add_argument('--runs-per-flight', type=options.number(int, 1), default=2,
                   help='single runs per flight (default 2)')
    p.add_argument('--campaigns', type=options.number(int, 1), default=1,
                   help='campaigns, seeds seed.. (default 1)')
    p.add_argument('--budget-s', type=float, default=None,
                   help='stop starting campaigns after this many seconds')
    p.add_argument('--seed', type=int, default=0, help='seed of the first campaign')
    p.add_argument('--trend-model', default='hinge', choices=('hinge', 'line'),
                   help="the trend: 'hinge' (E32-E33: flat flights, then growth from an "
                   "estimated onset; the default) or 'line' (E24-E25 from the first flight)")
    p.add_argument('--trend-measurement', default=None, choices=('likelihood', 'posterior'),
                   help="each flight's measurement for the trend (E25): 'likelihood', its "
                   "profile's own Gaussian fit (E38), or 'posterior', E23's median and the "
                   "posterior's sd (default: the trend's, core/trend.py TrendSettings)")
    p.add_argument('--flight-sd', default=None, choices=('measurement', 'curvature'),
                   help="each flight's sd for the trend (E25), the estimate unchanged: "
                   "'measurement', the measurement's own (E23's posterior sd, which follows "
                   "its estimate), or 'curvature', E45: the flight profile's curvature at half "
                   "the limit, independent of the estimate (default: the trend's, core/trend.py "
                   "TrendSettings); with --path resampled the bank's column with the other sd "
                   "is shown beside it on the same campaigns (bank_sd_*)")
    p.add_argument('--flight-sd-scales', default=None, metavar='FAULT=SCALE,...',
                   help="with --flight-sd curvature: E45's sd times a scale per fault, e.g. "
                   "'lag_damper=0.65' (a fault not named: 1, E45 alone; 'none': 1 for every "
                   "fault; default: the trend's, lag_damper=0.65, chosen on development "
                   "aircraft)")
    p.add_argument('--growth-time-constants', default=None, metavar='HOURS',
                   help="the hinge's exponential growth laws (E39) beside its straight line: "
                   "time constants in flight hours, comma separated, or 'none' for the "
                   "straight line only (default: the trend's, core/trend.py TrendSettings)")
    p.add_argument('--exponential-probability', type=float, default=None,
                   help="with --growth-time-constants: a growing hypothesis' prior probability "
                   "of being exponential, split evenly over the laws (E39; default: the "
                   "trend's)")
    p.add_argument('--flight-combination', default=None, choices=('sum', 'huber'),
                   help="a flight's profile from its runs': 'sum', E21 (the runs' profiles "
                   "summed), or 'huber', E49 (each run tempered by a Huber weight of its "
                   "leave-one-out residual against the flight's other runs, robust to one "
                   "outlying run; default: the trend's, core/trend.py TrendSettings); with "
                   "--path resampled the bank's column with the other combination is shown "
                   "beside it on the same campaigns (bank_runs_*)")
    p.add_argument('--huber-threshold', type=float, default=None, metavar='H',
                   help="with --flight-combination huber: E49's h, the residual in its robust "
                   "sd beyond which a run is tempered, 1..10 (default: the trend's)")
    p.add_argument('--path', default='full', choices=('full', 'resampled'),
                   help="'full': every run of every flight through the truth (minutes a "
                   "campaign); 'resampled' (E35, docs/method.md 4.3): each aircraft's runs "
                   'flown once as a pool, every flight resampled from it (about a second a '
                   'campaign; default %(default)s)')
    p.add_argument('--aircraft', default='1', help='realistic aircraft seeds, comma separated '
                   '(more than one: --path resampled; aircraft 1 flies the shipped demo '
                   'calibration, any other its own from 30 simulated healthy runs; default 1)')
    p.add_argument('--sensors', default=None,
                   help="with --path resampled: the bank's sensor set, comma separated from tip, "
                   "hub, accel (default: the demo's, hub); each aircraft is calibrated on it "
                   '(aircraft 1 too, unless hub) and its pool flown with it')
    p.add_argument('--pool-runs', default='240,160', help='with --path resampled: the pool\'s '
                   'healthy runs and runs per fault (default %(default)s)')
    p.add_argument('--pool-seed', type=int, default=9100,
                   help='with --path resampled: seed of the pools\' runs (default %(default)s)')
    p.add_argument('--pool-dir', default=None, help='with --path resampled: where the pools '
                   'and the aircraft calibrations are kept (default OUT/pools)')
    p.add_argument('--no-classical-columns', action='store_true',
                   help="with --path resampled: the bank's column only; by default the "
                   'classical trend (E43), the innovation trend (E46) and the bound (E44) '
                   "beside it on the same campaigns (an older pool without its runs' classical "
                   'or innovation features then flies its truth runs again for them, about its '
                   'build time, and keeps them)')
    p.add_argument('--out', default='out/campaign', help='output directory (campaign.json, '
                   'campaign.png; default %(default)s)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_campaign')

    p = sub.add_parser('experiment', help='N-of-n_D statistical experiment (E12, E13): smallest N '
                       'and n_D meeting the target P_FA / P_D from single-run p_FA / p_D')
    p.add_argument('--pfa', type=float, required=True, help='single-run false-alarm probability')
    p.add_argument('--pd', type=float, required=True, help='single-run detection probability')
    p.add_argument('--target-pfa', type=float, default=0.05,
                   help='required experiment false-alarm probability P_FA (E12)')
    p.add_argument('--target-pd', type=float, default=0.95,
                   help='required experiment detection probability P_D (E13)')
    p.add_argument('--n-max', type=int, default=500, help='largest N searched')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(command='cmd_experiment')

    p = sub.add_parser('bench', help='benchmarks (JSON): truth, bank vs filterpy, Monte-Carlo cell')
    p.add_argument('--runs', type=options.number(int, 1), default=150,
                   help='runs of the core benchmarks')
    p.add_argument('--ros', action='store_true', help='benchmark the ROS pipeline instead')
    p.add_argument('--truth', action='store_true', help='instead: the rigid truth (ideal and '
                   'realistic), the Python loop over samples against the flight kernel')
    p.add_argument('--study', action='store_true', help='time the whole study (default settings, '
                   'fresh cell cache, models cached) and one cell')
    p.add_argument('--calibration', action='store_true', help='instead: calibrating from 30 '
                   'healthy realistic runs (goal < 5 s) and a calibrated vs an uncalibrated '
                   '150-run cell, side by side')
    p.add_argument('--scheduler', default=None, help='with --study: Dask scheduler (default local '
                   'cluster)')
    p.add_argument('--study-out', default=None, metavar='DIR',
                   help='with --study: keep the timed study in DIR (DIR/report: the report, '
                        'DIR/cells: its cell cache) instead of a temporary directory; DIR must '
                        'be new or empty, so the cells are still timed from an empty cache')
    p.add_argument('--study-cases', default=None, metavar='N-M|N,N,...', type=_case_numbers,
                   help='with --study: time these study cases only (e.g. 1-7: the goal < 2 min; '
                        'default: all, 1-8, goal < 5 min)')
    p.add_argument('--study-scaling', action='store_true', help='instead: a few study cells on a '
                   'local Dask cluster of 1, then of 2 workers (and in-process): the speed-up')
    p.add_argument('--node', action='store_true', help='instead: the MMAE node\'s cost per '
                   'sample, layer by layer (batch, live step, node callbacks, with a cProfile), '
                   'and --flights real flights at 1x with every sensor (CPU, loss, latency)')
    p.add_argument('--flights', type=options.number(int, 0), default=3,
                   help='with --node: flights (0: none)')
    p.add_argument('--flight-runs', type=options.number(int, 1), default=20,
                   help='with --node: single runs per flight')
    p.add_argument('--flight-variants', type=_names, default=None, metavar='NAME,NAME,...',
                   help='with --node: fly only these variants beside the defaults, e.g. '
                   'severity_estimates_none (bench/node.py flight_variants; an unknown name '
                   'lists them; default: all)')
    p.add_argument('--startup', action='store_true', help='instead: `hums --help` and `hums fly '
                   '--runs 1` from the command to the first published sample (warm model cache), '
                   'each several times')
    p.add_argument('--soak', type=options.POSITIVE, default=None, metavar='MINUTES',
                   help='instead: a MINUTES-long flight at 1x with every sensor; messages lost '
                   'per topic, RSS per node (start, end, slope), bag size and write rate, late '
                   'samples, ground-station store size')
    p.add_argument('--out', default=None, help='with --soak: where the flight goes (default: '
                   'a temporary directory, kept)')
    p.add_argument('--json', action='store_true', help='(output is always JSON)')
    p.set_defaults(command='cmd_bench')

    _add_tool_commands(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a bad option (2, its one line already printed)
        return int(exc.code or 0)
    if 'numpy' not in sys.modules:
        # One BLAS thread in every command, as the flown nodes and Dask's workers have it
        # (before numpy's import, or it does not take effect; the user's own setting wins):
        # the project's matrices are small, and OpenBLAS's second thread only spins against
        # the work on a 2-core machine. Measured: `hums bench --node`, E37's end-of-run solves
        # 4.0-4.6 ms with OpenBLAS's threads on the loaded machine, 0.43 ms with one; `hums
        # study disturbance --scheduler local` (in-process), user CPU 143-191 s -> 121 s on
        # the same cells (numpy's and scipy's OpenBLAS each kept a spinning thread)
        import os

        from hums_runtime.environment import single_thread_blas
        single_thread_blas(os.environ)
    from hums_mmae import commands

    try:
        return int(getattr(commands, args.command)(args) or 0)
    except (ValueError, OSError) as exc:  # bad input: parameters, sensors, dimensions, files
        print(f'hums: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
