"""`hums bench --ros --json`: speed of the ROS 2 pipeline (issue 4 section 5).

Flies the real system (truth, MMAE, ground station, recorder as processes) through the launch
script and measures, from the bag and the node summaries:

* ``all_sensors``: the largest real-time factor (of a ladder) at which the pipeline with every
  sensor (tip + hub + 3 accelerometers, 128 samples/rev) records every published message and
  the MMAE node turns every sample into probabilities (zero lost);
* ``mmae_tip``: the same for the tip set (the MMAE node's own limit);
* ``latency_1x``: sample-to-probability latency p50 / p99 at 1x, all sensors: the recorder's
  receive time of each probability message minus the sample's stamp (at 1x the truth stamps a
  sample with its scheduled wall-clock publish time), plus the MMAE node's internal latency;
* CPU per node (kernel rusage of each process / flight wall time, in % of one core).

Options come from the parsed args when present (``ros_ladder``, ``ros_tip_ladder``,
``ros_runs``) so the main CLI's ``bench`` parser needs nothing extra; environment variables
HUMS_BENCH_LADDER / HUMS_BENCH_TIP_LADDER (comma-separated factors) override the ladders.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from . import bagio
from . import ros_common as rc

ALL = ["tip", "hub", "accel"]


def _ladder(args, attr, env, default):
    v = getattr(args, attr, None) or os.environ.get(env)
    if isinstance(v, str):
        v = [float(x) for x in v.split(",") if x.strip()]
    return list(v) if v else list(default)


def _options(sensors, rtf, runs, out, domain):
    from .fly import load_launch_script

    mod = load_launch_script()
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    o = p.parse_args([])
    o.sensors, o.rtf, o.runs, o.out = list(sensors), float(rtf), int(runs), str(out)
    o.domain_id, o.quiet, o.fly_all = domain, True, True
    o.p_fa, o.p_d = 0.05, 0.9
    return mod, o


def latency_from_bag(bag, t0_ns: int, rtf: float) -> dict:
    """Recorder receive time of each probability message minus the sample's publish time."""
    lat = []
    for m in bagio.read_bag(bag, [rc.PROB_TOPIC]):
        msg = bagio.deserialize(m.raw, m.type_name)
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        pub_wall = t0_ns + (stamp - t0_ns) / rtf
        lat.append((m.log_time_ns - pub_wall) / 1e6)
    if not lat:
        return {"n": 0}
    a = np.asarray(lat)
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)),
            "p90_ms": float(np.percentile(a, 90)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}


def trial(sensors, rtf, runs, work: Path, domain: int, latency: bool = False) -> dict:
    import json

    out = work / f"{'+'.join(sensors)}_{rtf:g}x"
    mod, o = _options(sensors, rtf, runs, out, domain)
    t = time.monotonic()
    r = mod.fly(o, log=lambda *a, **k: None)
    wall = time.monotonic() - t
    topics = r.get("topics", {})
    lost = {k: v for k, v in (r.get("lost_messages") or {}).items()}
    truth_sum = json.loads((out / "summaries" / "truth.json").read_text()) \
        if (out / "summaries" / "truth.json").exists() else {}
    mmae_sum = json.loads((out / "summaries" / "mmae.json").read_text()) \
        if (out / "summaries" / "mmae.json").exists() else {}
    samples = truth_sum.get("samples", 0)
    processed = mmae_sum.get("samples_processed", 0)
    flight_s = r.get("flight_s") or wall
    nodes = r.get("nodes", {})
    cpu = r.get("cpu_percent_during_flight", {})
    res = {"sensors": sensors, "rtf": rtf, "runs": runs, "exit_code": r["exit_code"],
           "error": r.get("error"), "samples": samples, "mmae_processed": processed,
           "lost_messages": lost, "rejected": mmae_sum.get("rejected", {}),
           "achieved_rtf": truth_sum.get("achieved real-time factor"),
           "late_samples": truth_sum.get("late samples"),
           "flight_s": flight_s, "cpu_percent_of_one_core_during_flight": cpu,
           "cpu_s": {n: v.get("cpu_s") for n, v in nodes.items()},
           "mmae_internal_latency_ms": mmae_sum.get("latency_ms"),
           "messages_recorded": sum((v.get("recorded") or 0) for v in topics.values())}
    ok = (r["exit_code"] == 0 and not lost and samples > 0 and processed == samples
          and (res["achieved_rtf"] or 0) >= 0.9 * rtf)
    res["ok"] = bool(ok)
    if latency and r.get("bag"):
        t0 = (truth_sum.get("config") or {}).get("t0_ns", 0)
        res["latency_sample_to_probability"] = latency_from_bag(r["bag"], t0, rtf)
    return res


def ros_bench(args=None) -> dict:
    args = args or argparse.Namespace()
    ladder = _ladder(args, "ros_ladder", "HUMS_BENCH_LADDER", [1, 2, 3, 5])
    tip_ladder = _ladder(args, "ros_tip_ladder", "HUMS_BENCH_TIP_LADDER", [1, 5, 10, 20])
    runs_1x = int(getattr(args, "ros_runs", 0) or os.environ.get("HUMS_BENCH_RUNS", 4))
    domain = int(os.environ.get("HUMS_BENCH_DOMAIN", 150 + os.getpid() % 50))
    t_start = time.monotonic()
    result = {"machine": {"cpus": os.cpu_count()}, "samples_per_rev": 128,
              "runs_per_trial_at_1x": runs_1x, "trials": []}
    with tempfile.TemporaryDirectory(prefix="hums_bench_ros_") as tmp:
        work = Path(tmp)

        def ladder_run(sensors, factors, latency_at_1x=False):
            best = None
            for rtf in factors:
                runs = max(runs_1x, int(round(runs_1x * rtf / 2)))
                tr = trial(sensors, rtf, runs, work, domain,
                           latency=latency_at_1x and rtf == 1)
                result["trials"].append(tr)
                if not tr["ok"]:
                    break
                best = rtf
            return best

        result["all_sensors_max_rtf"] = ladder_run(ALL, ladder, latency_at_1x=True)
        result["mmae_tip_max_rtf"] = ladder_run(["tip"], tip_ladder)
    one = next((t for t in result["trials"] if t["sensors"] == ALL and t["rtf"] == 1), None)
    if one:
        result["latency_1x_all_sensors"] = one.get("latency_sample_to_probability")
        result["mmae_internal_latency_1x_ms"] = one.get("mmae_internal_latency_ms")
        result["cpu_percent_1x_all_sensors"] = one["cpu_percent_of_one_core_during_flight"]
    result["goals"] = {
        "all_sensors_1x": bool(result["all_sensors_max_rtf"] and result["all_sensors_max_rtf"] >= 1),
        "mmae_tip_5x": bool(result["mmae_tip_max_rtf"] and result["mmae_tip_max_rtf"] >= 5),
        "p99_below_5ms": bool(one and (one.get("latency_sample_to_probability") or {}).get(
            "p99_ms", 1e9) < 5.0)}
    result["bench_s"] = time.monotonic() - t_start
    return result


def main(argv=None) -> int:
    import json

    p = argparse.ArgumentParser(prog="hums bench --ros")
    p.add_argument("--ros-ladder", type=str, default=None)
    p.add_argument("--ros-tip-ladder", type=str, default=None)
    p.add_argument("--ros-runs", type=int, default=0)
    print(json.dumps(ros_bench(p.parse_args(argv)), indent=1))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
