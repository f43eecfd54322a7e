"""`hums bench --soak MINUTES`: a long flight at 1x with every sensor, for what only time shows.

The flight runs as `hums fly` in a child process (the same launcher, nodes and bag); this process
samples every node's resident memory from /proc while it flies, then reads the flight's own
record. Reported (JSON):

- messages lost per topic (published by the nodes - recorded in the bag, flight.json);
- RSS per node (MiB): at the start of the flight, at the end, and its slope over the flight
  (least squares, MiB per minute: a leak shows as a slope that does not fall with time);
- bag size (MiB) and its write rate (MiB/s over the flight);
- late samples of the truth (its published-late count and max lateness), the MMAE node's
  latency p50 / p99 and its rejected inputs;
- the ground-station store's size.

Not a test: the figures depend on the machine and its load; run it on a quiet machine.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NODE_MODULES = {"truth": "hums_truth.truth_node", "mmae": "hums_mmae.nodes.mmae_node",
                "ground_station": "hums_mmae.nodes.ground_station_node",
                "recorder": "hums_mmae.tools.recorder"}
PAGE_MIB = os.sysconf("SC_PAGE_SIZE") / 2**20


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


def _rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * PAGE_MIB
    except (OSError, IndexError, ValueError):
        return None


def _node_pids(launcher_pid: int) -> dict:
    out = {}
    for c in _children(launcher_pid):
        try:
            cmd = open(f"/proc/{c}/cmdline", "rb").read().decode(errors="replace")
        except OSError:
            continue
        for name, mod in NODE_MODULES.items():
            if mod in cmd:
                out[name] = c
    return out


def run_duration_s(samples_per_rev: int = 128, revs_per_run: int = 5) -> float:
    """Wall time of one single run at 1x: the rotor speed from the rotor parameters."""
    from hums_truth.params import RotorParams

    return revs_per_run * 2 * math.pi / RotorParams.load().rotor_speed


def slope_per_min(t_s, v) -> float | None:
    if len(t_s) < 3 or t_s[-1] - t_s[0] < 10:
        return None
    return float(np.polyfit(np.asarray(t_s) / 60.0, np.asarray(v), 1)[0])


def watch_flight(cmd, env, sample_period_s: float = 2.0):
    """Run the flight command ``cmd`` and sample the RSS of its nodes every ``sample_period_s``
    once it prints "[fly] flying". Returns (stdout, stderr, exit code, {node: [(t_s, MiB)]}).

    stdout is read while the flight runs, not after: a long flight's JSON (~150 KiB after
    70 min) is more than a pipe holds, and `hums fly` blocked writing it while the soak waited
    for it to exit (the first 30-minute soak hung so, at its end)."""
    import threading

    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    flying = threading.Event()  # "[fly] flying": every node is up, the first sample goes out
    err_lines: list = []
    out_chunks: list = []

    def read_stderr():
        for line in p.stderr:
            err_lines.append(line)
            if line.startswith("[fly] flying"):
                flying.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    out_reader = threading.Thread(target=lambda: out_chunks.append(p.stdout.read()), daemon=True)
    reader.start()
    out_reader.start()
    series: dict[str, list] = {}
    t_fly = None
    while p.poll() is None:
        if flying.is_set():  # the RSS of the flight itself, not of the nodes' start-up
            now = time.monotonic()
            t_fly = t_fly or now
            for name, pid in _node_pids(p.pid).items():
                rss = _rss_mib(pid)
                if rss is not None:
                    series.setdefault(name, []).append((now - t_fly, rss))
        time.sleep(sample_period_s if flying.is_set() else 0.2)
    out_reader.join(60)
    reader.join(5)
    return "".join(out_chunks), "".join(err_lines), p.returncode, series


def soak_domain_id(domain_id: int | None = None) -> int:
    """The soak's ROS domain: the one given, else $ROS_DOMAIN_ID (validated as every command
    does), else 57 (issue 28.5d: it was always 57)."""
    if domain_id is not None:
        return int(domain_id)
    if os.environ.get("ROS_DOMAIN_ID", "") == "":
        return 57
    from hums_runtime import environment

    environment.ensure_ros_env()  # ParameterError (one line) for a bad ROS_DOMAIN_ID
    return int(os.environ["ROS_DOMAIN_ID"])


def soak(minutes: float, out: Path | None = None, domain_id: int | None = None,
         sample_period_s: float = 2.0) -> dict:
    domain_id = soak_domain_id(domain_id)
    runs = max(1, int(math.ceil(minutes * 60 / run_duration_s())))
    work = Path(out) if out else Path(tempfile.mkdtemp(prefix="hums_soak_"))
    flight = work / "flight"
    cmd = [sys.executable, "-P", "-m", "hums_mmae.cli", "fly", "--sensors", "tip", "hub", "accel",
           "--rtf", "1", "--runs", str(runs), "--fly-all", "--quiet", "--json", "--out",
           str(flight), "--domain-id", str(domain_id),
           "--timeout", str(minutes * 60 * 2 + 600)]
    from hums_runtime import environment

    stdout, stderr, returncode, series = watch_flight(cmd, environment.localhost_env(domain_id),
                                                      sample_period_s)
    try:
        res = json.loads(stdout)
    except ValueError:
        return {"error": f"hums fly exited {returncode}: {stderr[-2000:]}"}
    # a flight that failed (e.g. not finished within its timeout) reports no flight_s: the
    # flight then lasted as long as the nodes were sampled flying
    flight_s = res.get("flight_s") or max((t for pts in series.values() for t, _ in pts),
                                          default=0.0)
    bag = flight / "bag"
    bag_bytes = sum(f.stat().st_size for f in bag.iterdir()) if bag.exists() else 0
    store = flight / "ground_station.sqlite"
    summaries = flight / "summaries"

    def summary(name):
        try:
            return json.loads((summaries / f"{name}.json").read_text())
        except (OSError, ValueError):
            return {}

    truth, mmae = summary("truth"), summary("mmae")
    rss = {}
    for name, pts in series.items():
        # only the samples while the truth flew (the start-up and the stop are not the soak)
        flying = [(t, v) for t, v in pts if t <= flight_s] or pts
        t, v = zip(*flying)
        rss[name] = {"start_mib": v[0], "end_mib": v[-1], "max_mib": max(v),
                     "slope_mib_per_min": slope_per_min(t, v), "samples": len(v)}
    return {
        "minutes_asked": minutes, "runs": runs, "exit_code": returncode,
        "domain_id": domain_id,
        "status": res.get("status"), "flight_s": flight_s, "flight_dir": str(flight),
        "sensors": ["tip", "hub", "accel"], "real_time_factor": 1.0,
        "messages_lost_per_topic": res.get("lost_messages"),
        "recorded_not_published": res.get("recorded_not_published"),
        "messages_published": {t: c.get("published") for t, c in res.get("topics", {}).items()},
        "rss": rss,
        "bag_mib": bag_bytes / 2**20,
        "bag_write_rate_mib_s": bag_bytes / 2**20 / flight_s if flight_s else None,
        "truth_late_samples": truth.get("late samples"),
        "truth_max_lateness_ms": truth.get("max lateness"),
        "truth_achieved_rtf": truth.get("achieved real-time factor"),
        "mmae_latency_ms": mmae.get("latency_ms"), "mmae_rejected": mmae.get("rejected"),
        "mmae_samples_processed": mmae.get("samples_processed"),
        "ground_station_store_kib": store.stat().st_size / 1024 if store.exists() else None,
        "cpu_percent_during_flight": res.get("cpu_percent_during_flight"),
    }
