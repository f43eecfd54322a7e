"""A flight launched the way ``hums fly`` launches it: for the tests that then kill or signal
part of it (test_signals.py, test_e2e.py: the installed launch script, 40 runs at 1x, every
run flown, started and read until its second revolution is reported), and a whole recording
flight read back as its JSON (``fly_json``)."""

import json
import subprocess
import sys
import time
from pathlib import Path

from hums_mmae.tools import fly
from hums_runtime import environment

LAUNCH = fly.launch_script_path()  # the installed one (share/hums_mmae/launch), as `hums fly` runs it


def start_flight(out: Path, domain_id: int, timeout_s: float = 300.0):
    """The launcher process, once it has printed ``rev 2:`` (every node up and streaming), and
    the lines it printed until then."""
    p = subprocess.Popen([sys.executable, str(LAUNCH), "--runs", "40", "--rtf", "1", "--out",
                          str(out), "--domain-id", str(domain_id), "--fly-all"],
                         env=environment.localhost_env(domain_id),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    t_end = time.monotonic() + timeout_s
    for line in p.stdout:
        lines.append(line)
        if "rev 2:" in line or time.monotonic() > t_end:
            break
    assert any("rev 2:" in x for x in lines), lines
    return p, lines


def fly_json(out: Path, domain_id: int, *options: str, timeout_s: float = 600.0) -> dict:
    """A recording flight (every run flown, quiet) of the installed launch script with
    ``options`` (sensors, truth, rtf, fault, runs, ...) into ``out``; its --json result."""
    r = subprocess.run([sys.executable, str(LAUNCH), "--fly-all", "--quiet", "--out", str(out),
                        "--domain-id", str(domain_id), "--json", *options],  # --ros-args last
                       env=environment.localhost_env(domain_id), capture_output=True, text=True,
                       timeout=timeout_s)
    assert r.returncode == 0, r.stderr[-4000:]
    return json.loads(r.stdout)
