"""`hums bench --startup`: how long a user waits, measured the way a user starts things.

- ``help_s``: `hums --help` as a new process (the shell wrapper of .venv/bin/hums, the
  interpreter, the parser), wall time, several times;
- ``first_sample_s``: `hums fly --runs 1 --sensors tip hub accel --timing` from the command (the
  wall clock just before the process is started) to the truth's first published sample (its
  ``--timing`` record, CLOCK_REALTIME like this process), with a warm model cache: one
  flight first warms it (reported apart as ``first_flight_cold_cache_s``, which includes it if
  the cache was empty).

- ``stop_s``: a node started alone and left waiting for its subscribers (``min_subscribers``
  that never come: the MMAE node with its bank built, the ground station), SIGTERM, the time to
  its exit (issue 29: a node stops within a second whatever it is doing); the node tests check
  that it stops at once rather than after its wait, this measures how fast.

Goals (issue 17): first sample < 3 s with a warm model cache, `hums --help` < 0.5 s; (issue 29)
stop < 1 s. Not a test: run it on a quiet machine; the spread over the repeats is reported.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hums_runtime import environment


def _hums() -> list[str]:
    wrapper = Path(sys.prefix) / "bin" / "hums"
    return [str(wrapper)] if wrapper.exists() else [sys.executable, "-m", "hums_mmae.cli"]


def _spread(xs: list) -> dict:
    a = np.asarray([x for x in xs if x is not None], dtype=float)
    if not a.size:
        return {"n": 0}
    return {"n": int(a.size), "min": float(a.min()), "median": float(np.median(a)),
            "max": float(a.max()), "all": [round(float(x), 3) for x in a]}


def time_help(repeats: int = 5) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([*_hums(), "--help"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       check=True)
        out.append(time.perf_counter() - t0)
    return out


def time_first_sample(out: Path, domain_id: int) -> dict:
    """One `hums fly --runs 1` with every sensor: command -> first published sample (s)."""
    from hums_sensors import timing

    cmd = [*_hums(), "fly", "--runs", "1", "--sensors", "tip", "hub", "accel", "--timing",
           "--quiet", "--json", "--out", str(out), "--domain-id", str(domain_id)]
    t0_ns = time.time_ns()
    p = subprocess.run(cmd, env=environment.localhost_env(domain_id), capture_output=True,
                       text=True, timeout=600)
    rec = out / "summaries" / "truth_timing.npy"
    if p.returncode != 0 or not rec.exists():
        return {"exit_code": p.returncode, "error": (p.stderr or "no timing record")[-400:]}
    published = timing.load(rec)["published_wall_ns"]
    return {"exit_code": 0, "first_sample_s": (int(published.min()) - t0_ns) / 1e9,
            "flight_exit_s": (time.time_ns() - t0_ns) / 1e9}


# the line each node logs when it waits for the subscribers of its outputs
WAITING_LINES = {"hums_mmae.nodes.mmae_node": "waiting for 3 subscribers",
                 "hums_mmae.nodes.ground_station_node": "waiting for 3 subscribers"}


def time_stop(module: str, domain_id: int, workdir: Path, timeout_s: float = 120.0) -> dict:
    """``module`` started with min_subscribers 3 (no one subscribes), SIGTERM once it logs its
    wait: signal -> exit [s] and the exit status."""
    import select

    args = [sys.executable, "-P", "-m", module, "--ros-args", "-p", "min_subscribers:=3"]
    if module.endswith("ground_station_node"):
        args += ["-p", f"db_path:={workdir / 'gs.sqlite'}", "-p", "verdict_mode:=n_of_nd",
                 "-p", "n_runs:=3", "-p", "n_detect:=2"]
    p = subprocess.Popen(args, env=environment.localhost_env(domain_id), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, bufsize=1)
    seen, end = "", time.monotonic() + timeout_s
    try:
        while WAITING_LINES[module] not in seen:
            if time.monotonic() > end or p.poll() is not None:
                return {"error": f"{module} never waited: {seen[-400:]}"}
            ready, _, _ = select.select([p.stdout], [], [], 0.5)
            if ready:
                seen += p.stdout.readline()
        t0 = time.perf_counter()
        p.send_signal(signal.SIGTERM)
        code = p.wait(30)
        return {"stop_s": time.perf_counter() - t0, "exit_code": code}
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def bench_startup(repeats: int = 3, domain_id: int | None = None) -> dict:
    domain = int(domain_id if domain_id is not None
                 else os.environ.get("HUMS_BENCH_DOMAIN", 150 + os.getpid() % 50))
    load = [round(x, 2) for x in os.getloadavg()]
    helps = time_help(max(repeats, 5))
    with tempfile.TemporaryDirectory(prefix="hums_startup_") as tmp:
        cold = time_first_sample(Path(tmp) / "warm_up", domain)
        warm = [time_first_sample(Path(tmp) / f"flight{i}", domain) for i in range(repeats)]
        stops = {m.rsplit(".", 1)[-1]: [time_stop(m, domain, Path(tmp) / f"stop{i}")
                                        for i in range(repeats)] for m in WAITING_LINES}
    return {"load_average_before": load,
            "help_s": _spread(helps),
            "first_flight_cold_cache_s": cold.get("first_sample_s"),
            "first_sample_s": _spread([w.get("first_sample_s") for w in warm]),
            "stop_s": {node: _spread([x.get("stop_s") for x in xs]) for node, xs in stops.items()},
            "errors": [w["error"] for w in [cold, *warm, *sum(stops.values(), [])]
                       if w.get("error")] + [f"{node} exit {x['exit_code']}" for node, xs in
                                              stops.items() for x in xs if x.get("exit_code")],
            "goals": {"first_sample_s": "< 3 (warm model cache)", "help_s": "< 0.5",
                      "stop_s": "< 1"},
            "stop_goal_met_median": all(_spread([x.get("stop_s") for x in xs]).get(
                "median", 1e9) < 1.0 for xs in stops.values()),
            "help_goal_met_median": bool(helps) and float(np.median(helps)) < 0.5,
            "first_sample_goal_met_median": _spread(
                [w.get("first_sample_s") for w in warm]).get("median", 1e9) < 3.0}
