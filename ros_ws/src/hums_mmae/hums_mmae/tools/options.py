"""The command-line options of the operator tools (fly, replay, monitor, analyze).

Only argparse here: `hums --help` builds every subcommand's parser without importing rclpy,
matplotlib or the models. The launch script ros_ws/launch/hums_flight.py takes its options from
``add_fly_arguments``, so `hums fly` and the script accept the same flags.
"""

from __future__ import annotations

import argparse
import math
import re

from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS


def number(kind=float, low=None, high=None, low_open=False, what=""):
    """An argparse ``type`` that checks a range: a bad value is one line naming the flag
    (argparse adds "argument --flag:"), exit 2."""
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if low is not None and (v < low or (low_open and v == low)):
            raise argparse.ArgumentTypeError(f"must be {'>' if low_open else '>='} {low:g}"
                                             + (f" and <= {high:g}" if high is not None else "")
                                             + f"{what}, got {text}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be <= {high:g}{what}, got {text}")
        return v
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help shows every option's default (unless its help already says it); descriptions
    keep their line breaks."""

    def _get_help_string(self, action):
        text = action.help or ""
        if any(action.default is x for x in (None, False, argparse.SUPPRESS)) \
                or "default" in text \
                or action.option_strings == [] or action.nargs == 0:
            return text
        return f"{text} (default: %(default)s)".strip()


class HumsParser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and the defaults in --help; subparsers
    inherit it."""

    def __init__(self, *a, **k):
        k.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*a, **k)

    def add_subparsers(self, **k):
        k.setdefault("parser_class", HumsParser)
        return super().add_subparsers(**k)

    def error(self, message):
        if message.endswith("expected one argument"):  # e.g. --tip-sigma -1e-3
            flag = message.split(":")[0].replace("argument ", "").split("/")[-1]
            message += f" (a value that starts with '-' needs '=': {flag}=-1e-3)"
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


POSITIVE = number(float, 0.0, low_open=True)
NON_NEGATIVE = number(float, 0.0)
DOMAIN_ID = number(int, 0, 232, what=" (ROS domain ids are 0..232)")
PORT = number(int, 0, 65535)  # 0: a free port, reported


def ros_namespace(text: str) -> str:
    """--namespace: a ROS namespace ('heli1', '/heli1', '/fleet/heli1'), returned absolute; ''
    = the root namespace (issue 29.2)."""
    ns = "/" + text.strip().strip("/")
    if ns == "/":
        return ""
    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", ns):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a ROS namespace (names of letters, digits and '_', not starting "
            "with a digit, separated by '/': heli1, /fleet/heli1)")
    return ns


NAMESPACE_HELP = ("ROS namespace of the aircraft (e.g. heli1): every HUMS topic under it "
                  "(/heli1/hums/...), /diagnostics stays absolute")


class SensorsAction(argparse.Action):
    """``--sensors tip hub`` or ``--sensors tip,hub``: both accepted by every command (issue
    28.11). Stored as a list (``as_list``, hums fly) or comma-joined (the study commands);
    ``valid``: the names allowed (else the command checks them)."""

    def __init__(self, option_strings, dest, as_list=False, valid=None, **kw):
        kw.setdefault("nargs", "+")
        kw.setdefault("metavar", "SENSORS")
        self.as_list, self.valid = as_list, valid
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        names = [x.strip() for v in values for x in str(v).split(",") if x.strip()]
        bad = [n for n in names if self.valid and n not in self.valid]
        if bad or not names:
            what = bad[0] if bad else ""
            hint = " (a bag? give the bags before --sensors)" if "/" in what or "." in what \
                else ""
            parser.error(f"argument {option_string}: invalid choice {what!r}{hint} (choose "
                         f"from {', '.join(self.valid or ())}; as tip hub or tip,hub)")
        setattr(namespace, self.dest, names if self.as_list else ",".join(names))

# What a plain `hums fly` flies: a clearly detectable fault on the tip sensors.
FLY_DEFAULTS = {
    "fault": "lag_damper", "level": 3, "blade": 0, "sensors": ["tip"], "tip_sigma": 1e-3,
    "hub_sigma": 1000.0, "accel_sigma_g": 0.007, "samples_per_rev": 128, "bank_level": 3,
    "hypotheses": "level", "rtf": 1.0, "runs": 0, "seed": 0, "p_fa": 0.05, "p_d": 0.9,
    "target_p_fa": 0.05, "target_p_d": 0.95, "calibration": "", "experiment": "flight",
    "truth": "ideal", "aircraft": 0, "design_fault": "", "known_inputs": "none",
    "gust_model": "none", "accept_calibration_mismatch": False,
    "warm_start_revs": 0, "decision": "argmax", "design_p_fa": 0.05,
    "verdict_mode": "auto", "verdict_design": "", "alpha": 0.01, "beta": 0.01,
    "revs": DEFAULT_RUN_REVS, "fly_all": False, "design_from_defaults": False,
    "namespace": "", "ros_args": (),
}
# The README's main job (`make demo` = `hums fly --demo`): the honest case. A realistic aircraft
# (docs/rotor.md, truth fidelity: not the filters' model) flown by the disturbance-aware bank
# (the tacho-measured rotor speed as known inputs, E16, and the gust's shaping states, E17/E18:
# docs/method.md 2.1, 2.2) with the calibration made for that bank and that very aircraft from
# 30 of its healthy flights (the gust's intensity and scale learnt with it), which also carries
# the calibrated bank's Monte-Carlo p_FA / p_D on it. The ground station sizes its N-of-n_D test
# for moisture, the fault whose signature stands clearest of the model error that is left
# (docs/calibration.md). The calibration is shipped (calibrations/README.md has the command that
# regenerates it; tests/study/test_demo_calibration.py keeps it in step with the code).
DEMO = {"sensors": ["hub"], "fault": "moisture", "truth": "realistic", "aircraft": 1,
        "calibration": "package://hums_mmae/calibrations/demo_aircraft1_hub.json",
        "design_fault": "moisture", "known_inputs": "rotor_speed", "gust_model": "dryden",
        # issue 30: the sequential verdict on the runs' evidence, its design learnt by
        # hums study sequential on the same aircraft and bank (calibrations/README.md)
        "verdict_design": "package://hums_mmae/calibrations/demo_aircraft1_hub.verdict.json"}


def with_demo(o):
    """The fly options complete (a namespace built by a script may lack the newer ones: their
    defaults) and, with --demo, the DEMO options wherever the command line left the default."""
    for key, value in FLY_DEFAULTS.items():
        if not hasattr(o, key):
            setattr(o, key, value)
    if getattr(o, "demo", False):
        for key, value in DEMO.items():
            if getattr(o, key) == FLY_DEFAULTS[key]:
                setattr(o, key, value)
    return o


def add_fly_arguments(p: argparse.ArgumentParser) -> None:
    d = FLY_DEFAULTS
    p.add_argument("--demo", action="store_true",
                   help="the README's main job (make demo): a realistic aircraft "
                        f"({DEMO['truth']}, aircraft {DEMO['aircraft']}) flown with {DEMO['fault']} "
                        f"on the {'+'.join(DEMO['sensors'])} sensors, the disturbance-aware bank "
                        "(--known-inputs rotor_speed --gust-model dryden) and the calibration "
                        "shipped for it and that aircraft; options given explicitly still apply")
    p.add_argument("--fault", default=d["fault"],
                   choices=("none", "pitch_link", "lag_damper", "pitch_bearing", "moisture"),
                   help="true fault flown (default: %(default)s)")
    p.add_argument("--level", type=number(int, 1, 5), default=d["level"],
                   help="true damage level 1..5")
    p.add_argument("--blade", type=int, default=d["blade"], choices=(0, 1), help="faulty blade")
    p.add_argument("--sensors", action=SensorsAction, as_list=True,
                   valid=("tip", "hub", "accel"), default=d["sensors"],
                   help="sensor groups flown and used by the bank: tip hub accel, as tip hub or "
                        "tip,hub")
    p.add_argument("--tip-sigma", type=POSITIVE, default=d["tip_sigma"], help="tip noise (m, rad)")
    p.add_argument("--hub-sigma", type=POSITIVE, default=d["hub_sigma"], help="hub noise (N, N m)")
    p.add_argument("--accel-sigma-g", type=POSITIVE, default=d["accel_sigma_g"],
                   help="accelerometer noise (g)")
    p.add_argument("--samples-per-rev", type=number(int, 32, 512), default=d["samples_per_rev"],
                   help="samples per revolution N, 32..512")
    p.add_argument("--bank-level", type=number(int, 1, 5), default=d["bank_level"],
                   help="damage level of the bank's damaged hypotheses")
    p.add_argument("--hypotheses", default=d["hypotheses"], choices=("level", "case3"),
                   help="damaged hypotheses of the bank: at --bank-level, or the study case 3 "
                        "severities")
    p.add_argument("--rtf", type=POSITIVE, default=d["rtf"],
                   help="real-time factor: 1 = wall-clock pace, larger = faster")
    p.add_argument("--runs", type=number(int, 0), default=d["runs"],
                   help="single runs to fly (0 = the N of the ground-station design); the flight "
                        "ends at the verdict unless --ignore-verdict")
    p.add_argument("--revs", type=number(int, 1, MAX_RUN_REVS), default=d["revs"],
                   help=f"revolutions of a single run, 1..{MAX_RUN_REVS} (the truth's, the MMAE "
                        "node's and the ground station's revs_per_run; a --calibration or "
                        "--verdict-design must be made on runs of this length)")
    p.add_argument("--seed", type=number(int, 0), default=d["seed"],
                   help="seed of the truth's noise (run r uses its own stream)")
    p.add_argument("--truth", default=d["truth"],
                   help="the truth flown: ideal (the filters' own model), realistic (every "
                        "effect of docs/rotor.md, truth fidelity), an acquisition environment "
                        "(calm, light_1000ft, light_100ft, moderate) or effect names, comma "
                        "separated")
    p.add_argument("--aircraft", type=number(int, 0), default=d["aircraft"],
                   help="seed of the as-built aircraft a non-ideal truth flies")
    p.add_argument("--p-fa", type=number(float, 0, 1), default=d["p_fa"], help="single-run p_FA for the design")
    p.add_argument("--p-d", type=number(float, 0, 1), default=d["p_d"], help="single-run p_D for the design")
    p.add_argument("--design-from-defaults", action="store_true",
                   help="with a --calibration that carries no healthy statistics (hums calibrate "
                        "--simulate without --monte-carlo): let the ground station design its "
                        "test from --p-fa / --p-d anyway, with a printed WARNING and flight.json "
                        "design_from_defaults (without it such a flight is refused: a calibrated "
                        "bank's healthy p_FA is not the default's)")
    p.add_argument("--target-p-fa", type=number(float, 0, 1, low_open=True),
                   default=d["target_p_fa"], help="required experiment P_FA (E12)")
    p.add_argument("--target-p-d", type=number(float, 0, 1, low_open=True),
                   default=d["target_p_d"], help="required experiment P_D (E13)")
    p.add_argument("--calibration", default=d["calibration"],
                   help="a `hums calibrate` file: the bank flies with the calibrated baseline "
                        "and, if the file has them, the ground station designs from its "
                        "Monte-Carlo p_FA / p_D; or a Monte-Carlo result JSON with the "
                        "single-run p_FA / p_D (ground station only). A path, or "
                        "package://<package>/<path> for a shipped file")
    p.add_argument("--known-inputs", default=d["known_inputs"], choices=("none", "rotor_speed"),
                   help="the MMAE node's known_inputs: rotor_speed = the filters take the "
                        "tacho-measured rotor-speed deviation and its rate as known inputs (E16, "
                        "docs/method.md 2.1; a --calibration must be made for such a bank, "
                        "hums calibrate --known-inputs); none = they assume the design speed "
                        "(default %(default)s)")
    p.add_argument("--speed-source", default=None, choices=("sample_clock", "tacho"),
                   help="with --known-inputs rotor_speed: the MMAE node's speed_source "
                        "(default: the node's params file, sample_clock)")
    p.add_argument("--gust-model", default=d["gust_model"], choices=("none", "dryden"),
                   help="the MMAE node's gust_model: dryden = every filter is augmented with the "
                        "gust's shaping states (E17, E18, docs/method.md 2.2), their intensity and "
                        "scale learnt by the --calibration (hums calibrate --gust-model dryden) "
                        "unless --gust-sigma and --gust-length give them; none = gusts are white "
                        "held loads (default %(default)s)")
    p.add_argument("--gust-sigma", type=number(float, 1e-3, 5.0), default=None, metavar="M_S",
                   help="with --gust-model dryden: the filters' gust intensity sigma_w [m/s], "
                        "with --gust-length (default: the calibration's)")
    p.add_argument("--gust-length", type=number(float, 3.0, 600.0), default=None, metavar="M",
                   help="with --gust-model dryden: the filters' Dryden scale L_w [m], with "
                        "--gust-sigma (default: the calibration's)")
    p.add_argument("--warm-start-revs", type=number(int, 0, 160), default=d["warm_start_revs"],
                   metavar="H",
                   help="the MMAE node's warm_start_revs (E30, docs/method.md 2.1; needs "
                        "--known-inputs rotor_speed and a --calibration made with the same H, "
                        "hums calibrate --warm-start-revs): each run's filters start from their "
                        "model's response to the tacho-measured rotor speed of the H revolutions "
                        "before it (the flight's first run from the truth's tacho pre-roll, "
                        "from x0 without one); 0 = from x0 (default "
                        "%(default)s)")
    p.add_argument("--decision", default=d["decision"],
                   choices=("argmax", "evidence", "innovation_tsa"),
                   help="the MMAE node's single-run verdict: argmax = E11 on the last "
                        "revolution (the paper's); evidence = E31, the run's evidence thresholded "
                        "at --design-p-fa on the healthy statistics of the --calibration (hums "
                        "calibrate --decision evidence); innovation_tsa = E37 on the run's "
                        "average of the baseline filter's innovations (E36), its threshold the "
                        "--calibration's (hums calibrate --decision innovation_tsa, at the same "
                        "--design-p-fa) (default %(default)s)")
    p.add_argument("--design-p-fa", type=number(float, 0.0, 1.0, low_open=True),
                   default=d["design_p_fa"], metavar="P",
                   help="with --decision evidence: E31's single-run design p_FA (default "
                        "%(default)s)")
    p.add_argument("--design-fault", default=d["design_fault"],
                   choices=("", "pitch_link", "lag_damper", "pitch_bearing", "moisture"),
                   help="with a --calibration carrying Monte-Carlo figures: the damaged cell whose "
                        "p_D designs the experiment, i.e. the damage the N-of-n_D test is sized "
                        "to detect (default: the smallest p_D of all damaged cells, conservative)")
    p.add_argument("--accept-calibration-mismatch", action="store_true",
                   help="fly a --calibration made for another aircraft, truth or hypothesis set "
                        "(its provenance, its Monte-Carlo cells) with a printed warning and "
                        "flight.json calibration_mismatch; without it such a flight is refused")
    p.add_argument("--verdict-mode", default=d["verdict_mode"],
                   choices=("auto", "sequential", "identity", "n_of_nd"),
                   help="the ground station's verdict (docs/method.md 6): sequential = Wald's test "
                        "per fault on each run's evidence, identity = N-of-n_D per fault, n_of_nd "
                        "= the paper's count of detections; auto (default): sequential with a "
                        "--verdict-design, else n_of_nd")
    p.add_argument("--verdict-design", default=d["verdict_design"],
                   help="verdict design of the sequential / identity modes (hums study "
                        "sequential: design_<bank>.json; package:// URIs allowed)")
    p.add_argument("--alpha", type=float, default=d["alpha"],
                   help="sequential / identity: design false-verdict rate (default %(default)s)")
    p.add_argument("--beta", type=float, default=d["beta"],
                   help="sequential / identity: design missed-fault rate (default %(default)s)")
    p.add_argument("--experiment", default=d["experiment"], help="ground-station experiment name")
    p.add_argument("--db", default="", help="ground-station SQLite store (default: in the flight "
                                            "directory, i.e. a fresh count per flight)")
    p.add_argument("--new-store", action="store_true",
                   help="--db may be an existing empty file: start a new store in it (without "
                        "this, an empty or foreign file is an error)")
    p.add_argument("--flight-hours", type=float, default=-1.0,
                   help="the aircraft's airframe hours at this flight's start (the MMAE node's "
                        "flight_hours): the time axis of the ground station's severity trend "
                        "across the flights of one --db store (docs/method.md 4.3); default: "
                        "not known (the flights' recorded time counts)")
    p.add_argument("--severity-estimates", choices=("identified", "all", "none"),
                   default="identified",
                   help="each run's severity with a 90 %% interval (docs/method.md 4.2): of the "
                        "identified fault (default), of every fault (the trend of every fault) "
                        "or none")
    p.add_argument("--onset-threshold", type=float, default=0.0,
                   help="the MMAE node's onset CUSUM threshold h in nats (docs/method.md 4.4, "
                        "E28); 0 (default): no onset detection")
    p.add_argument("--out", default="",
                   help="flight directory (default flight_<time> in $HUMS_DATA_DIR, else ./bags)")
    p.add_argument("--domain-id", type=DOMAIN_ID, default=None,
                   help="ROS_DOMAIN_ID 0..232 (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--namespace", type=ros_namespace, default="",
                   help=NAMESPACE_HELP + "; every node started with -r __ns:=NS")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], dest="ros_args",
                   metavar="ARGS", help="the rest of the command line, after --ros-args, passed "
                   "to every node after its params files (e.g. --ros-args -p use_sim_time:=true; "
                   "one node's: -r hums_mmae:__node:=eco_mmae); must come last")
    p.add_argument("--no-recorder", action="store_true", help="do not record a bag")
    p.add_argument("--mute", nargs="*", default=[], help="fault injection: silent streams "
                                                         "(e.g. hub accel_wing_tip tacho)")
    p.add_argument("--publish-probabilities", default=True, action=argparse.BooleanOptionalAction,
                   help="publish /hums/mmae/probabilities every sample")
    p.add_argument("--probabilities-every", type=number(int, 1, 1024), default=1, metavar="K",
                   help="publish the probabilities of every K-th sample of a run only (the MMAE "
                        "node's probabilities_every; default 1: every sample)")
    p.add_argument("--intake-period", type=number(float, 0, 0.1), default=None, metavar="S",
                   help="the MMAE node's intake_period_s: read the sensor queues every S "
                        "seconds (default: the node's params file, a batched intake; 0: a "
                        "wake-up per sample, the lowest latency, more CPU)")
    p.add_argument("--ignore-verdict", "--fly-all", dest="fly_all", action="store_true",
                   help="a recording flight: fly every run of --runs whatever the ground "
                        "station's verdict (still made and recorded, it ends nothing). The "
                        "healthy recording that hums calibrate BAGS learns from "
                        "(docs/calibration.md), and benchmarks; without it a flight ends at the "
                        "verdict (--fly-all: the old name)")
    p.add_argument("--timing", action="store_true", help="latency audit: the truth and MMAE "
                   "nodes write per-sample wall times under summaries/ (hums bench --ros)")
    p.add_argument("--quiet", action="store_true", help="no per-revolution lines")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--timeout", type=POSITIVE, default=600.0, help="give up after this many s")
    p.add_argument("--cpu-latency-us", type=number(int, 0), default=None, metavar="US",
                   help="hold the kernel's CPU-latency request (/dev/cpu_dma_latency, needs root) "
                        "at US microseconds while the flight runs: idle CPUs then do not sleep "
                        "deeper than they can wake from in US (0: they poll, as cyclictest "
                        "does). Takes the idle CPUs' wake-up time out of the sample latency; "
                        "costs power / host CPU while held. Default: leave the machine as is")


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 directory (or a flight directory from `hums fly`)")
    p.add_argument("--rate", type=NON_NEGATIVE, default=1.0,
                   help="time scale: 1 = original timing, 2 = twice as fast, 0 = as fast as possible")
    p.add_argument("--topics", nargs="+", default=None,
                   help="topics to replay (default: the bag's HUMS system topics)")
    p.add_argument("--sensors-only", action="store_true",
                   help="replay only the sensor topics and the tacho (feed a fresh MMAE node)")
    p.add_argument("--wait-subscribers", type=number(int, 0), default=1,
                   help="wait until every replayed topic has this many subscribers (0 = do not)")
    p.add_argument("--discovery-timeout", type=NON_NEGATIVE, default=10.0,
                   help="seconds to wait for the subscribers before replaying anyway")
    p.add_argument("--namespace", type=ros_namespace, default="",
                   help="republish every HUMS topic under this namespace (/NS/hums/...), "
                        "whatever namespace the bag was recorded in (default: as recorded)")
    p.add_argument("--clock", type=POSITIVE, nargs="?", const=40.0, default=None, metavar="HZ",
                   help="publish /clock from the bag's time at HZ per wall second (default 40, "
                        "as ros2 bag play --clock): nodes run with use_sim_time:=true follow "
                        "the bag's time")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def add_monitor_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=NON_NEGATIVE, default=0.0,
                   help="stop after this many seconds (0 = until Ctrl-C)")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve every topic to Foxglove over a WebSocket on 127.0.0.1")
    p.add_argument("--port", type=PORT, default=8765, help="Foxglove WebSocket port")
    p.add_argument("--refresh", type=POSITIVE, default=4.0, help="screen refresh rate (Hz)")
    p.add_argument("--domain-id", type=DOMAIN_ID, default=None,
                   help="ROS_DOMAIN_ID to watch, 0..232 (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--namespace", type=ros_namespace, default="",
                   help="the aircraft to watch: " + NAMESPACE_HELP)
    p.add_argument("--json", action="store_true",
                   help="no drawing: print the final state as JSON (with --duration)")


def add_analyze_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 directory or a flight directory from `hums fly`")
    p.add_argument("--out", required=True, help="output directory for plots and the report")
    p.add_argument("--no-plots", action="store_true", help="only the report, no PNG plots")
    p.add_argument("--calibration", default=None, metavar="CAL.json",
                   help="also re-run the bank with this `hums calibrate` file (or, with "
                        "'none', without the calibration the flight was flown with) and report "
                        "the calibration's effect on every run's verdict")
    p.add_argument("--flown-calibration", default=None, metavar="CAL.json",
                   help="the calibration the flight was flown with, when it is neither a packaged "
                        "file nor in the flight's directory (a path recorded in the bag is shown, "
                        "never opened as it is; its sha256 is checked)")
    p.add_argument("--rotor-params", default=None, metavar="ROTOR.yaml",
                   help="the rotor parameters file the flight's bank was built from, when the "
                        "bag names one that is neither packaged nor in the flight's directory")
    p.add_argument("--compare-bank", default=None,
                   choices=("blind", "disturbance_aware", "none"),
                   help="also re-run the recorded runs with this bank and set its verdicts beside "
                        "the flown bank's: blind = the paper's filters (design rotor speed, white "
                        "gusts), disturbance_aware = the tacho-measured rotor speed as known inputs "
                        "(E16, from the bag's tacho and stamps) and the gust's shaping states "
                        "(E18); default: the other of the two (a compared bank that cannot be "
                        "built is skipped and said why); none: no comparison")
    p.add_argument("--compare-calibration", default=None, metavar="CAL.json",
                   help="the compared bank's `hums calibrate` file, made for that bank (its "
                        "gust states need one that learnt them); 'same_runs': one made for it "
                        "from the flown calibration's healthy runs (simulated again, or its "
                        "bags), as the flown one was; 'none': uncalibrated; default: same_runs "
                        "when the flight was flown calibrated, else none")
    p.add_argument("--severity", action="store_true",
                   help="each detected run's severity of its identified fault with a 90 %% "
                        "interval (docs/method.md 4.2, E21-E23: the fault's severity sub-bank, "
                        "built like the flown bank, over 0 .. 2 x the bank's change), computed "
                        "here from the bag's data (the first use builds the grid's models)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
