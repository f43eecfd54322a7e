"""`hums bench --ros --json`: speed of the ROS 2 pipeline (issue 4 section 5).

Flies the real system (truth, MMAE, ground station, recorder as processes) through the launch
script and measures, from the bag and the node summaries:

* ``all_sensors``: the largest real-time factor (of a ladder) the pipeline with every sensor
  (tip + hub + 3 accelerometers, 128 samples/rev) sustains: every published message recorded,
  every sample turned into probabilities, and the MMAE node keeping up (its last sample done
  within 100 ms of the truth's last publish; each trial flies at least 7 s of wall time, so the
  10000-deep queues cannot hide a node that falls behind);
* ``pipeline_tip_max_rtf``: the same for the tip set (whole pipeline);
* ``mmae_tip_max_rtf``: the MMAE node alone: the tip flight recorded at 1x replayed into a fresh
  MMAE node at a ladder of rates; ok = every message received, every sample processed, done
  within 100 ms of the replay's end, the replay itself at >= 0.9 of the rate;
* ``latency_1x``: sample-to-probability latency p50 / p99 at 1x, all sensors, over
  HUMS_BENCH_LATENCY_REPEATS = 3 flights of HUMS_BENCH_LATENCY_RUNS = 40 runs (37 s each: long
  enough that the page cache writes the bag back inside the flight and that the rare stalls of
  a longer flight show; the 8-run flights measured before hid both, and had no simulation worker
  at all). The first flight in
  full, the p99 of each: the goal is on their median, ``p99_below_5ms_every_flight`` says whether
  every one was below. Latency = the recorder's receive time of each probability message minus
  the sample's stamp (at 1x the truth stamps a sample with its scheduled wall-clock publish time),
  plus the MMAE node's internal latency. These flights fly the MMAE node's per-sample wake-up
  (``intake_period_s`` 0, ``latency_flights_intake_period_s``): the goal is the pipeline's
  transport latency; the node's default batched intake adds a designed wait of up to a
  period, measured by `hums bench --node`; ``latency_legs`` (``--timing`` records of the truth and
  MMAE nodes: where the time goes) and ``machine_stalls`` (``stall_probe``: how often and how long
  the CPUs themselves went missing during the flight, and how many of the samples later than
  5 ms overlap such a stall);
* ``latency_1x_cpu_latency_0us``: the same flights once more, interleaved with those above, with
  the kernel's CPU-latency request held at 0 us (``cpu_latency``: idle CPUs poll instead of
  halting, as cyclictest sets it; needs root, ``request`` says whether it was held;
  HUMS_BENCH_CPU_LATENCY=off skips them). The difference between the two is what the idle
  virtual CPUs' wake-up time costs the latency; goals ``p99_below_5ms_cpu_latency_0us`` and
  ``p99_below_5ms_every_flight_cpu_latency_0us`` (None when not measured);
  ``machine_wakeups_idle``: before those flights, 10 s (HUMS_BENCH_WAKEUP_PROBE_S) of
  ``stall_probe`` at 0.5 ms on the idle machine in each setting (gaps per CPU-minute by
  length): the wake-up latency itself;
* CPU per node (kernel rusage of each process / flight wall time, in % of one core).

Options come from the parsed args when present (``ros_ladder``, ``ros_tip_ladder``,
``ros_runs``) so the main CLI's ``bench`` parser needs nothing extra; environment variables
HUMS_BENCH_LADDER / HUMS_BENCH_TIP_LADDER (comma-separated factors) override the ladders;
HUMS_BENCH_WORKDIR keeps every flight (bag, logs, timing records) in that directory.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from hums_mmae.bench import stall_probe
from hums_mmae.tools import bagio
from hums_runtime import system_topics

ALL = ["tip", "hub", "accel"]
LATENCY_INTAKE_S = 0.0  # the latency flights' intake_period_s: a wake-up per sample


def _ladder(args, attr, env, default):
    v = getattr(args, attr, None) or os.environ.get(env)
    if isinstance(v, str):
        v = [float(x) for x in v.split(",") if x.strip()]
    return list(v) if v else list(default)


def _options(sensors, rtf, runs, out, domain):
    from hums_mmae.tools.fly import load_launch_script

    mod = load_launch_script()
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    o = p.parse_args([])
    o.sensors, o.rtf, o.runs, o.out = list(sensors), float(rtf), int(runs), str(out)
    o.domain_id, o.quiet, o.fly_all = domain, True, True
    o.timing = True
    o.p_fa, o.p_d = 0.05, 0.9
    return mod, o


def _prob_receive_times(bag) -> dict:
    """{sample stamp (ns): recorder receive time (ns)} of every probability message."""
    out = {}
    for m in bagio.read_bag(bag, [system_topics.PROB_TOPIC]):
        msg = bagio.deserialize(m.raw, m.type_name)
        out[int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)] = \
            m.log_time_ns
    return out


def _pct(a) -> dict:
    a = np.asarray(a, dtype=float)
    if not a.size:
        return {"n": 0}
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)),
            "p90_ms": float(np.percentile(a, 90)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}


def latency_from_bag(bag, t0_ns: int, rtf: float, recv: dict | None = None) -> dict:
    """Recorder receive time of each probability message minus the sample's publish time; with
    the worst p99 over 10 s windows of the flight (a stall shows there, not in the p50)."""
    recv = _prob_receive_times(bag) if recv is None else recv
    stamps = np.array(sorted(recv), dtype=np.int64)
    lat = np.array([(recv[s] - (t0_ns + (s - t0_ns) / rtf)) / 1e6 for s in stamps])
    res = _pct(lat)
    if lat.size:
        window = (stamps - stamps[0]) // 10_000_000_000
        p99s = [float(np.percentile(lat[window == w], 99)) for w in np.unique(window)]
        res.update({"windows_10s": len(p99s), "worst_window_p99_ms": max(p99s)})
    return res


def decision_latency_from_bag(bag, t0_ns: int, rtf: float) -> dict:
    """Recorder receive time of each revolution decision minus the publish time of the
    revolution's last sample (the decision's stamp): what the ground station waits for."""
    lat = []
    for m in bagio.read_bag(bag, [system_topics.DECISION_TOPIC]):
        msg = bagio.deserialize(m.raw, m.type_name)
        s = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        lat.append((m.log_time_ns - (t0_ns + (s - t0_ns) / rtf)) / 1e6)
    return _pct(lat)


def latency_legs(bag, summaries: Path, recv: dict | None = None) -> dict:
    """Sample-to-probability latency split into its legs, from the per-sample wall times the
    truth and MMAE nodes record (``--timing``) and the recorder's receive times, joined on the
    sample stamp (all CLOCK_REALTIME, ms):

    * ``truth_pacing``: the sample's due time -> its last sensor message published (the
      simulator's own jitter; a flight computer's acquisition would not have it);
    * ``transport_and_alignment``: published -> complete in the MMAE node;
    * ``bank_and_publish``: complete -> probabilities published by the MMAE node;
    * ``delivery``: published -> received by the recorder;
    * ``published_to_probability``: the sample's last message on the wire -> its probabilities
      received, i.e. the pipeline's own latency;
    * ``due_to_probability``: the same from the due time (what ``latency_from_bag`` measures);
    * ``due_to_probability_published``: due -> the MMAE node has published the probabilities
      (without the recorder's own receive delay; the recorder runs as a background process).
    """
    from hums_sensors import timing

    tp, mp = summaries / "truth_timing.npy", summaries / "mmae_timing.npy"
    if not (tp.exists() and mp.exists()):
        return {"error": "no timing records (fly with --timing)"}
    tr, mm = timing.load(tp), timing.load(mp)
    recv = _prob_receive_times(bag) if recv is None else recv
    t_idx = {int(s): i for i, s in enumerate(tr["stamp_ns"])}
    rows = []
    for j, s in enumerate(mm["stamp_ns"]):
        i = t_idx.get(int(s))
        if i is None or int(s) not in recv:
            continue
        rows.append((tr["due_wall_ns"][i], tr["published_wall_ns"][i], mm["complete_wall_ns"][j],
                     mm["published_wall_ns"][j], recv[int(s)]))
    if not rows:
        return {"error": "no sample in all three records"}
    a = np.asarray(rows, dtype=np.int64)
    due, pub, done, prob, rec = (a[:, k] for k in range(5))
    ms = 1e-6
    return {"samples_joined": int(a.shape[0]),
            "truth_pacing": _pct((pub - due) * ms),
            "transport_and_alignment": _pct((done - pub) * ms),
            "bank_and_publish": _pct((prob - done) * ms),
            "delivery": _pct((rec - prob) * ms),
            "published_to_probability": _pct((rec - pub) * ms),
            "due_to_probability_published": _pct((prob - due) * ms),
            "due_to_probability": _pct((rec - due) * ms)}


def _lag_at_end_ms(summaries: Path, mmae_sum: dict):
    """The MMAE node's last processed sample minus the truth's last publish (wall clock, ms)."""
    from hums_sensors import timing

    tp = summaries / "truth_timing.npy"
    if not (tp.exists() and mmae_sum.get("last_sample_wall_ns")):
        return None
    published = timing.load(tp)["published_wall_ns"]
    return (int(mmae_sum["last_sample_wall_ns"]) - int(published.max())) / 1e6 \
        if published.size else None


def trial(sensors, rtf, runs, work: Path, domain: int, latency: bool = False,
          tag: str = "", cpu_latency_us: int | None = None, options: dict | None = None) -> dict:
    """One flight; ``options``: `hums fly` options set on top (e.g. probabilities_every)."""
    import json

    out = work / f"{'+'.join(sensors)}_{rtf:g}x{tag}"
    mod, o = _options(sensors, rtf, runs, out, domain)
    o.cpu_latency_us = cpu_latency_us  # None: the machine as it is
    for key, value in (options or {}).items():
        setattr(o, key, value)
    os.sync()  # the earlier trials' bags go to disk now, not as write-back inside this flight
    probes = stall_probe.Probes() if latency else None  # is the machine itself stalling?
    t = time.monotonic()
    try:
        r = mod.fly(o, log=lambda *a, **k: None)
    finally:
        stalls = probes.results() if probes else None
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
           "cpu_percent_of_one_core_own_process": r.get("cpu_percent_during_flight_own_process",
                                                         {}),
           "cpu_s": {n: v.get("cpu_s") for n, v in nodes.items()},
           "mmae_internal_latency_ms": mmae_sum.get("latency_ms"),
           "messages_recorded": sum((v.get("recorded") or 0) for v in topics.values())}
    if "cpu_latency_request" in r:
        res["cpu_latency_request"] = r["cpu_latency_request"]
    # sustained, not absorbed by the queues: the MMAE node's last sample within 100 ms of the
    # truth's last publish (a node that falls behind drains a backlog after the flight)
    res["mmae_lag_at_end_ms"] = _lag_at_end_ms(out / "summaries", mmae_sum)
    ok = (r["exit_code"] == 0 and not lost and samples > 0 and processed == samples
          and (res["achieved_rtf"] or 0) >= 0.9 * rtf
          and res["mmae_lag_at_end_ms"] is not None and res["mmae_lag_at_end_ms"] <= 100.0)
    res["ok"] = bool(ok)
    if latency and r.get("bag"):
        t0 = (truth_sum.get("config") or {}).get("t0_ns", 0)
        recv = _prob_receive_times(r["bag"])  # read once for both
        res["latency_sample_to_probability"] = latency_from_bag(r["bag"], t0, rtf, recv)
        res["latency_sample_to_decision"] = decision_latency_from_bag(r["bag"], t0, rtf)
        res["latency_legs"] = latency_legs(r["bag"], out / "summaries", recv)
        res["machine_stalls"] = stall_probe.summarize(stalls or [])
        res["machine_stalls"]["gaps_wall_ns_ms"] = sorted(  # when (end, ns) and how long (ms)
            [g[0], round(g[1], 2)] for r in stalls or [] for g in r["gaps"])[:500]
        res["late_samples_vs_machine_stalls"] = _late_vs_stalls(out / "summaries", recv,
                                                                stalls or [])
    return res


def _late_vs_stalls(summaries: Path, recv: dict, stalls: list) -> dict:
    """stall_probe.attribute on the flight: due time (truth timing) -> probability received."""
    from hums_sensors import timing

    tp = summaries / "truth_timing.npy"
    if not tp.exists() or not stalls:
        return {"error": "no timing records or no stall probe"}
    tr = timing.load(tp)
    rows = [(d, (recv[int(s)] - d) / 1e6) for s, d in zip(tr["stamp_ns"], tr["due_wall_ns"])
            if int(s) in recv]
    due, lat = zip(*rows) if rows else ((), ())
    return stall_probe.attribute(due, lat, stalls)


def mmae_replay_trial(bag, rate: float, work: Path, domain: int) -> dict:
    """The MMAE node alone: the sensor topics and tacho of a recorded flight replayed at
    ``rate`` into a fresh MMAE node (the truth node is not the limit here)."""
    import json
    import subprocess
    import sys

    from hums_mmae.tools.launcher import Launcher, NodeSpec

    cfg = json.loads(next(m for m in bagio.load_messages(bag, [system_topics.MMAE_CONFIG_TOPIC])[
        system_topics.MMAE_CONFIG_TOPIC])[1].data)
    topics = [t for t in bagio.bag_info(bag).topics
              if (t.startswith(system_topics.SENSOR_PREFIX) and bagio.bag_info(bag).counts[t]) or
              t == system_topics.TACHO_TOPIC]
    out = work / f"mmae_replay_{rate:g}x"
    launcher = Launcher(out, domain)
    params = {k: v for k, v in cfg["params"].items() if k not in ("summary_path",)}
    params.update({"summary_path": str(out / "mmae.json"), "min_subscribers": 0,
                   "sensor_timeout_s": 5.0})
    try:
        launcher.start(NodeSpec("mmae", "hums_mmae.nodes.mmae_node", params, None, 900))
        launcher.wait_ready("mmae")
        cpu0 = launcher.cpu_snapshot()
        r = subprocess.run([sys.executable, "-m", "hums_mmae.tools.replay", str(bag), "--rate",
                            str(rate), "--topics", *topics, "--json"], env=launcher.env,
                           capture_output=True, text=True, timeout=600)
        t_end = time.time_ns()
        if r.returncode != 0:
            raise RuntimeError(f"replay failed: {r.stderr[-2000:]}")
        rep = json.loads(r.stdout)
        time.sleep(0.5)
        cpu1 = launcher.cpu_snapshot()
        launcher.stop("mmae")
    finally:
        launcher.close()
    s = json.loads((out / "mmae.json").read_text())
    info = bagio.bag_info(bag)
    span = max(info.end_ns - info.start_ns, 1) / 1e9
    tip_sent = sum(n for t, n in rep["published"].items() if t.startswith(system_topics.SENSOR_PREFIX))
    # the sensor messages only: the node counts the tacho's pulses and its pre-roll history
    # pulses (tacho, tacho_history) apart
    received = sum(n for k, n in s["received"].items() if not k.startswith("tacho"))
    n_samples = info.counts.get(system_topics.PROB_TOPIC, 0)
    t_end = rep.get("end_wall_ns", t_end)  # the replay's last publish
    lag_ms = (s.get("last_sample_wall_ns", 0) - t_end) / 1e6
    res = {"rate": rate, "messages_replayed": tip_sent, "messages_received": received,
           "samples": n_samples, "samples_processed": s["samples_processed"],
           "replay_s": rep["duration_s"], "achieved_rate": None,
           "processing_lag_after_replay_ms": lag_ms,
           "samples_per_s": s["samples_processed"] / max(rep["duration_s"], 1e-9),
           "cpu_percent": (100.0 * (cpu1["mmae"] - cpu0["mmae"]) / max(rep["duration_s"], 1e-9)
                           if cpu0.get("mmae") is not None and cpu1.get("mmae") is not None
                           else None),
           "rejected": s["rejected"]}
    # the replayed data span from the first sensor message to the last, at the asked rate
    sens = [m.log_time_ns for m in bagio.read_bag(bag, topics)]
    if sens:
        data_s = (max(sens) - min(sens)) / 1e9
        res["achieved_rate"] = data_s / max(rep["duration_s"], 1e-9)
        span = data_s
    res["data_span_s"] = span
    # how fast the node got through the data: span / (its last sample - the replay's start)
    busy_s = (s.get("last_sample_wall_ns", 0) - rep.get("start_wall_ns", t_end)) / 1e9
    res["mmae_processing_factor"] = span / busy_s if busy_s > 0 else None
    res["cpu_us_per_sample"] = ((cpu1["mmae"] - cpu0["mmae"]) * 1e6 / max(n_samples, 1)
                                if cpu0.get("mmae") is not None and cpu1.get("mmae") is not None
                                else None)
    res.pop("cpu_percent", None)
    res["ok"] = bool(received == tip_sent and s["samples_processed"] == n_samples
                     and lag_ms < 100.0 and (res["achieved_rate"] or 0) >= 0.9 * rate)
    return res


def machine_wakeups(seconds: float = 5.0, cpu_latency_us: int | None = None) -> dict:
    """The idle machine's wake-up latency profile (``stall_probe`` at 0.5 ms on every CPU,
    ``gap_histogram``), optionally with the CPU-latency request held (``cpu_latency``)."""
    from hums_runtime.cpu_latency import CpuLatencyRequest

    req = CpuLatencyRequest(cpu_latency_us).acquire() if cpu_latency_us is not None else None
    try:
        probes = stall_probe.Probes(max_seconds=seconds + 30.0, period_ms=0.5, threshold_ms=0.5)
        time.sleep(seconds)
        res = stall_probe.gap_histogram(probes.results())
        if req is not None:
            res["cpu_latency_request"] = req.status()  # while held: its effective bound
        return res
    finally:
        if req is not None:
            req.release()


def _latency_summary(trials: list[dict]) -> dict:
    """p50 / p99 per latency flight (those that flew clean) and their medians."""
    flights = [t for t in trials if t["ok"] and t.get("latency_sample_to_probability", {}).get("n")]
    lat = [t["latency_sample_to_probability"] for t in flights]
    p99s, p50s = [v["p99_ms"] for v in lat], [v["p50_ms"] for v in lat]
    return {"flights": len(flights), "flights_failed": len(trials) - len(flights),
            "p99_ms_per_flight": p99s, "p50_ms_per_flight": p50s,
            "p99_ms_median": float(np.median(p99s)) if p99s else None,
            "p50_ms_median": float(np.median(p50s)) if p50s else None,
            "worst_window_p99_ms_per_flight": [v.get("worst_window_p99_ms") for v in lat],
            "machine_stalls_per_flight": [t.get("machine_stalls") for t in flights],
            "late_vs_stalls_per_flight": [t.get("late_samples_vs_machine_stalls")
                                          for t in flights]}


def ros_bench(args=None) -> dict:
    args = args or argparse.Namespace()
    ladder = _ladder(args, "ros_ladder", "HUMS_BENCH_LADDER", [1, 2, 3, 5])
    tip_ladder = _ladder(args, "ros_tip_ladder", "HUMS_BENCH_TIP_LADDER", [1, 5, 10, 20])
    # 8 runs at 1x = 5120 samples per sensor: a p99 over ~50 samples, not a handful
    runs_1x = int(getattr(args, "ros_runs", 0) or os.environ.get("HUMS_BENCH_RUNS", 8))
    domain = int(os.environ.get("HUMS_BENCH_DOMAIN", 150 + os.getpid() % 50))
    t_start = time.monotonic()
    result = {"machine": {"cpus": os.cpu_count()}, "samples_per_rev": 128,
              "runs_per_trial_at_1x": runs_1x, "trials": []}
    keep = os.environ.get("HUMS_BENCH_WORKDIR")  # keep every flight there for inspection
    with tempfile.TemporaryDirectory(prefix="hums_bench_ros_") as tmp:
        work = Path(keep) if keep else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        result["workdir"] = str(work) if keep else None

        def ladder_run(sensors, factors):
            best = None
            for rtf in factors:
                runs = max(runs_1x, int(round(runs_1x * rtf)))  # >= 7 s of wall time
                tr = trial(sensors, rtf, runs, work, domain)
                result["trials"].append(tr)
                if not tr["ok"]:
                    break
                best = rtf
            return best

        result["all_sensors_max_rtf"] = ladder_run(ALL, ladder)
        result["pipeline_tip_max_rtf"] = ladder_run(["tip"], tip_ladder)
        # the MMAE node alone on the tip set: a recorded tip flight replayed ever faster
        src = work / "tip_1x" / "bag"
        result["mmae_tip_replay"] = []
        best = None
        if src.exists():
            for rate in _ladder(args, "ros_replay_ladder", "HUMS_BENCH_REPLAY_LADDER",
                                [5, 10, 20, 40]):
                tr = mmae_replay_trial(src, rate, work, domain)
                result["mmae_tip_replay"].append(tr)
                if not tr["ok"]:
                    break
                best = rate
        result["mmae_tip_max_rtf"] = best
        factors = [t["mmae_processing_factor"] for t in result["mmae_tip_replay"]
                   if t.get("mmae_processing_factor") and t["messages_received"] ==
                   t["messages_replayed"] and t["samples_processed"] == t["samples"]]
        result["mmae_tip_processing_factor_max"] = max(factors) if factors else None
        # the latency flights: a p99 moves by +-1 ms from flight to flight on 2 cores, so the
        # goal is judged on the median of several. Each repeat flies the machine as it is and,
        # when HUMS_BENCH_CPU_LATENCY is not "off", once more with the CPU-latency request held
        # at 0 us (cpu_latency.py: idle CPUs poll instead of halting), interleaved, so that the
        # machine's drift over the minutes of the benchmark hits both alike
        repeats = int(os.environ.get("HUMS_BENCH_LATENCY_REPEATS", 3))
        runs_latency = int(os.environ.get("HUMS_BENCH_LATENCY_RUNS", 40))
        pinned = os.environ.get("HUMS_BENCH_CPU_LATENCY", "on") != "off"
        result["latency_flights"] = {"flights": repeats, "runs_per_flight": runs_latency,
                                     "also_with_cpu_latency_0us": pinned}
        probe_s = float(os.environ.get("HUMS_BENCH_WAKEUP_PROBE_S", 10.0))
        if repeats and probe_s > 0:  # what the two settings do to the idle machine's wake-ups
            result["machine_wakeups_idle"] = {"as_is": machine_wakeups(probe_s)}
            if pinned:
                result["machine_wakeups_idle"]["cpu_latency_0us"] = machine_wakeups(
                    probe_s, cpu_latency_us=0)
        # the goal (p99 < 5 ms) is the pipeline's transport latency: flown with the MMAE
        # node's per-sample wake-up, not its default batched intake, whose designed wait of up
        # to a period (docs/mmae.md "The MMAE node's cost") `hums bench --node` measures
        result["latency_flights_intake_period_s"] = LATENCY_INTAKE_S
        per_sample = {"intake_period": LATENCY_INTAKE_S}
        for k in range(repeats if result["all_sensors_max_rtf"] else 0):
            tr = trial(ALL, 1.0, runs_latency, work, domain, latency=True, tag=f"_latency{k}",
                       options=per_sample)
            tr["latency_flight"] = k
            result["trials"].append(tr)
            if pinned:
                tr = trial(ALL, 1.0, runs_latency, work, domain, latency=True,
                           tag=f"_latency{k}_cpu0us", cpu_latency_us=0, options=per_sample)
                tr["latency_flight"] = k
                result["trials"].append(tr)
                if not (tr.get("cpu_latency_request") or {}).get("held"):
                    pinned = False  # not allowed here (needs root): said once, not re-tried
    as_is = [t for t in result["trials"] if "latency_flight" in t and "cpu_latency_request"
             not in t]
    held = [t for t in result["trials"] if "latency_flight" in t
            and (t.get("cpu_latency_request") or {}).get("held")]
    summary = _latency_summary(as_is)
    p99s = summary["p99_ms_per_flight"]
    result["latency_1x_p99_ms_per_flight"] = p99s
    result["latency_1x_p99_ms_median"] = summary["p99_ms_median"]
    result["latency_1x_p50_ms_median"] = summary["p50_ms_median"]
    # what the machine did meanwhile (stall_probe): per flight, and how many late samples overlap
    result["latency_1x_machine_stalls_per_flight"] = summary["machine_stalls_per_flight"]
    result["latency_1x_late_vs_stalls_per_flight"] = summary["late_vs_stalls_per_flight"]
    one = as_is[0] if as_is else None
    if one:
        result["latency_1x_all_sensors"] = one.get("latency_sample_to_probability")
        result["latency_legs_1x_all_sensors"] = one.get("latency_legs")
        result["mmae_internal_latency_1x_ms"] = one.get("mmae_internal_latency_ms")
        result["cpu_percent_1x_all_sensors"] = one["cpu_percent_of_one_core_during_flight"]
    tried = [t for t in result["trials"] if "cpu_latency_request" in t]
    pinned_summary = _latency_summary(held)
    if held:
        pinned_summary["latency_legs_first_flight"] = held[0].get("latency_legs")
        pinned_summary["cpu_percent_first_flight"] = \
            held[0]["cpu_percent_of_one_core_during_flight"]
    pinned_summary["request"] = tried[0]["cpu_latency_request"] if tried else None
    result["latency_1x_cpu_latency_0us"] = pinned_summary
    p99s_pinned = pinned_summary["p99_ms_per_flight"]
    result["goals"] = {
        "all_sensors_1x": bool(result["all_sensors_max_rtf"] and result["all_sensors_max_rtf"] >= 1),
        "mmae_tip_5x": bool(result["mmae_tip_max_rtf"] and result["mmae_tip_max_rtf"] >= 5),
        "p99_below_5ms": bool(p99s and float(np.median(p99s)) < 5.0),  # median of the flights
        "p99_below_5ms_every_flight": bool(p99s and max(p99s) < 5.0),
        # the same with the idle CPUs' wake-up time taken out (None: not measured)
        "p99_below_5ms_cpu_latency_0us": bool(np.median(p99s_pinned) < 5.0)
        if p99s_pinned else None,
        "p99_below_5ms_every_flight_cpu_latency_0us": bool(max(p99s_pinned) < 5.0)
        if p99s_pinned else None}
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
