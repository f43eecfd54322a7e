"""`hums fly`: a simulated flight through the launch script ros_ws/launch/hums_flight.py.

The launch script is the example users copy; this module only finds and runs it, so `hums fly`
and `python ros_ws/launch/hums_flight.py` are the same thing.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from hums_runtime import environment

SCRIPT = "hums_flight.py"


def launch_script_path() -> Path:
    """share/hums_mmae/launch/hums_flight.py: installed by hums_mmae's data_files (colcon),
    linked by scripts/setup.sh (the venv), or the source package's launch/ (a link to
    ros_ws/launch); see environment.package_share."""
    path = environment.package_share("hums_mmae") / "launch" / SCRIPT
    if not path.is_file():
        raise FileNotFoundError(f"launch script {SCRIPT} not found at {path}")
    return path


def load_launch_script():
    path = launch_script_path()
    spec = importlib.util.spec_from_file_location("hums_flight_launch", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(args) -> int:
    mod = load_launch_script()
    log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if args.json else print
    if args.json:
        args.quiet = True
    try:
        r = mod.fly(args, log=log)
    except mod.LaunchError as e:
        print(f"hums fly: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(r, indent=1, default=str))
    else:
        mod.print_result(r)
    if r["exit_code"]:
        print(f"hums fly: {r.get('error')}", file=sys.stderr)
    return int(r["exit_code"])


def main(argv=None) -> int:
    """`python -m hums_mmae.tools.fly ...` is `hums fly ...`: the same options
    (options.add_fly_arguments), without importing hums_mmae.cli (issue 28.14: cli -> commands ->
    tools.fly -> cli was an import circle)."""
    from hums_mmae.tools import options

    p = options.HumsParser(prog="hums fly", description=__doc__.split("\n\n")[0])
    options.add_fly_arguments(p)
    return run(p.parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
