"""ROS 2 subcommands of `hums`: fly, replay, monitor, analyze.

The main CLI (hums_mmae.cli) calls ``register(subparsers)``; each subcommand sets ``func`` to a
callable taking the parsed args and returning the exit code. Heavy imports (rclpy, matplotlib)
happen only when a subcommand runs, so `hums --help` stays fast.
"""

from __future__ import annotations


def _fly(args):
    from . import fly

    return fly.run(args)


def _replay(args):
    from . import replay

    return replay.run(args)


def _monitor(args):
    from . import monitor

    return monitor.run(args)


def _analyze(args):
    from . import analyze

    return analyze.run(args)


def register(subparsers) -> None:
    from . import analyze, fly, monitor, replay

    p = subparsers.add_parser(
        "fly", help="simulated flight of the ROS 2 system (truth, MMAE, ground station, "
        "recorder): per-revolution decisions, the final verdict, a bag under bags/",
        description="Launch ros_ws/launch/hums_flight.py: truth -> MMAE -> ground station, "
        "everything recorded. --json prints the verdict, the decisions, the bag path and per "
        "topic the messages published and recorded.")
    fly.add_arguments(p)
    p.set_defaults(func=_fly)

    p = subparsers.add_parser(
        "replay", help="republish a recorded flight (raw bytes, original timing)",
        description=replay.__doc__.split("\n\n")[0])
    replay.add_arguments(p)
    p.set_defaults(func=_replay)

    p = subparsers.add_parser(
        "monitor", help="live terminal dashboard of a running system (optionally Foxglove "
        "WebSocket on 127.0.0.1)", description=monitor.__doc__.split("\n\n")[0])
    monitor.add_arguments(p)
    p.set_defaults(func=_monitor)

    p = subparsers.add_parser(
        "analyze", help="offline analysis of a recorded flight: re-run the bank, compare with "
        "the recorded probabilities, plots and a short report",
        description=analyze.__doc__.split("\n\n")[0])
    analyze.add_arguments(p)
    p.set_defaults(func=_analyze)
