"""The soak benchmark's flight watcher (bench/soak.py): its output is read while the flight
runs, so a long flight's JSON larger than a pipe cannot block it, and the nodes' memory is
sampled through the flight."""

import json
import sys

from hums_mmae.bench import soak


def test_a_flight_json_larger_than_a_pipe_comes_through_whole(tmp_path):
    """The first 30-minute soak hung at its end: `hums fly` blocked writing its ~150 KiB JSON
    into a 64 KiB pipe that nobody read until it exited."""
    record = {"decisions": [{"run": i, "identified": "lag_damper" * 3} for i in range(8000)]}
    script = tmp_path / "fake_fly.py"
    script.write_text(
        "import json, sys, time\n"
        "print('[fly] flying', file=sys.stderr, flush=True)\n"
        "time.sleep(0.5)\n"
        f"sys.stdout.write(json.dumps({record!r}))\n")
    assert len(json.dumps(record)) > 4 * 65536
    stdout, stderr, code, series = soak.watch_flight([sys.executable, str(script)], None,
                                                     sample_period_s=0.1)
    assert code == 0 and "[fly] flying" in stderr
    assert json.loads(stdout) == record
    assert series == {}  # the fake flight has no node processes to sample


def test_rss_slope_needs_a_flight_of_some_length():
    assert soak.slope_per_min([0.0, 1.0], [1.0, 2.0]) is None
    t = [0.0, 30.0, 60.0, 90.0, 120.0]
    assert abs(soak.slope_per_min(t, [100.0 + 0.5 * x / 60 for x in t]) - 0.5) < 1e-9
