"""The command-line options of the operator tools (fly, replay, monitor, analyze).

Only argparse here: `hums --help` builds every subcommand's parser without importing rclpy,
matplotlib or the models. The launch script ros_ws/launch/hums_flight.py takes its options from
``add_fly_arguments``, so `hums fly` and the script accept the same flags.
"""

from __future__ import annotations

import argparse

# What a plain `hums fly` flies: a clearly detectable fault on the tip sensors.
FLY_DEFAULTS = {
    "fault": "lag_damper", "level": 3, "blade": 0, "sensors": ["tip"], "tip_sigma": 1e-3,
    "hub_sigma": 1000.0, "accel_sigma_g": 0.007, "samples_per_rev": 128, "bank_level": 3,
    "hypotheses": "level", "rtf": 1.0, "runs": 0, "seed": 0, "p_fa": 0.05, "p_d": 0.9,
    "target_p_fa": 0.05, "target_p_d": 0.95, "calibration": "", "experiment": "flight",
}


def add_fly_arguments(p: argparse.ArgumentParser) -> None:
    d = FLY_DEFAULTS
    p.add_argument("--fault", default=d["fault"],
                   choices=("none", "pitch_link", "lag_damper", "pitch_bearing", "moisture"),
                   help="true fault flown (default: %(default)s)")
    p.add_argument("--level", type=int, default=d["level"], help="true damage level 1..5")
    p.add_argument("--blade", type=int, default=d["blade"], choices=(0, 1), help="faulty blade")
    p.add_argument("--sensors", nargs="+", default=d["sensors"], choices=("tip", "hub", "accel"),
                   help="sensor groups flown and used by the bank")
    p.add_argument("--tip-sigma", type=float, default=d["tip_sigma"], help="tip noise (m, rad)")
    p.add_argument("--hub-sigma", type=float, default=d["hub_sigma"], help="hub noise (N, N m)")
    p.add_argument("--accel-sigma-g", type=float, default=d["accel_sigma_g"],
                   help="accelerometer noise (g)")
    p.add_argument("--samples-per-rev", type=int, default=d["samples_per_rev"])
    p.add_argument("--bank-level", type=int, default=d["bank_level"],
                   help="damage level of the bank's damaged hypotheses")
    p.add_argument("--hypotheses", default=d["hypotheses"], choices=("level", "case3"))
    p.add_argument("--rtf", type=float, default=d["rtf"],
                   help="real-time factor: 1 = wall-clock pace, larger = faster")
    p.add_argument("--runs", type=int, default=d["runs"],
                   help="single runs to fly (0 = the N of the ground-station design)")
    p.add_argument("--seed", type=int, default=d["seed"])
    p.add_argument("--p-fa", type=float, default=d["p_fa"], help="single-run p_FA for the design")
    p.add_argument("--p-d", type=float, default=d["p_d"], help="single-run p_D for the design")
    p.add_argument("--target-p-fa", type=float, default=d["target_p_fa"])
    p.add_argument("--target-p-d", type=float, default=d["target_p_d"])
    p.add_argument("--calibration", default=d["calibration"],
                   help="Monte-Carlo result JSON with the single-run p_FA / p_D")
    p.add_argument("--experiment", default=d["experiment"], help="ground-station experiment name")
    p.add_argument("--db", default="", help="ground-station SQLite store (default: in the flight "
                                            "directory, i.e. a fresh count per flight)")
    p.add_argument("--new-store", action="store_true",
                   help="--db may be an existing empty file: start a new store in it (without "
                        "this, an empty or foreign file is an error)")
    p.add_argument("--out", default="", help="flight directory (default bags/flight_<time>)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--no-recorder", action="store_true", help="do not record a bag")
    p.add_argument("--mute", nargs="*", default=[], help="fault injection: silent streams "
                                                         "(e.g. hub accel_wing_tip tacho)")
    p.add_argument("--publish-probabilities", default=True, action=argparse.BooleanOptionalAction)
    p.add_argument("--fly-all", action="store_true",
                   help="fly every planned run even after the verdict is complete (benchmarks)")
    p.add_argument("--timing", action="store_true", help="latency audit: the truth and MMAE "
                   "nodes write per-sample wall times under summaries/ (hums bench --ros)")
    p.add_argument("--quiet", action="store_true", help="no per-revolution lines")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--timeout", type=float, default=600.0, help="give up after this many s")
    p.add_argument("--cpu-latency-us", type=int, default=None, metavar="US",
                   help="hold the kernel's CPU-latency request (/dev/cpu_dma_latency, needs root) "
                        "at US microseconds while the flight runs: idle CPUs then do not sleep "
                        "deeper than they can wake from in US (0: they poll, as cyclictest "
                        "does). Takes the idle CPUs' wake-up time out of the sample latency; "
                        "costs power / host CPU while held. Default: leave the machine as is")


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 directory (or a flight directory from `hums fly`)")
    p.add_argument("--rate", type=float, default=1.0,
                   help="time scale: 1 = original timing, 2 = twice as fast, 0 = as fast as possible")
    p.add_argument("--topics", nargs="+", default=None,
                   help="topics to replay (default: all topics of the bag)")
    p.add_argument("--sensors-only", action="store_true",
                   help="replay only the sensor topics and the tacho (feed a fresh MMAE node)")
    p.add_argument("--wait-subscribers", type=int, default=1,
                   help="wait until every replayed topic has this many subscribers (0 = do not)")
    p.add_argument("--discovery-timeout", type=float, default=10.0,
                   help="seconds to wait for the subscribers before replaying anyway")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def add_monitor_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds (0 = until Ctrl-C)")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve every topic to Foxglove over a WebSocket on 127.0.0.1")
    p.add_argument("--port", type=int, default=8765, help="Foxglove WebSocket port")
    p.add_argument("--refresh", type=float, default=4.0, help="screen refresh rate (Hz)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID to watch")
    p.add_argument("--json", action="store_true",
                   help="no drawing: print the final state as JSON (with --duration)")


def add_analyze_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 directory or a flight directory from `hums fly`")
    p.add_argument("--out", required=True, help="output directory for plots and the report")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
