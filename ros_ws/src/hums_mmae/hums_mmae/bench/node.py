"""`hums bench --node`: the MMAE node's per-sample cost, layer by layer, side by side in one run.

On the same recorded truth (every sensor: tip + hub + 3 accelerometers, 128 samples/rev, the
node's default bank), per sample, the minimum and median over ``repeats``:

Each as ``cpu_us_per_sample`` (this process's CPU time: the figure on a loaded machine) and
``wall_us_per_sample``:

* ``batch``: ``FilterBank.run`` on one run (the study's path);
* ``live_step``: ``FilterBank.step`` sample by sample on the same run (the node's
  bank call, compiled: core/live_step.py; its results are the batch's to rounding,
  ``live_step_max_abs_log_prob_diff_from_batch`` over the run, tests/core/test_core_live_step.py);
* ``node_callbacks``: the MMAE node itself (an rclpy node in this process) at its defaults
  (the batched intake, ``intake_period_s`` = DEFAULT_INTAKE_S), fed the serialized CDR bytes
  the truth publishes (tacho pulses included) as its intake takes them (``_intake_block``: a
  period's messages of every stream at a time, the aligner's block path): decoding,
  alignment, the bank, decisions, diagnostics bookkeeping and the serialized probability
  publish, everything the node does per sample except the executor's wake-ups and the rmw
  takes of the sensor messages (those are in the flights' CPU figures), with a cProfile;
* ``node_callbacks_per_sample_wakeup``: the same node with ``intake_period_s`` = 0, the old
  default (the sample's last stream executed, the others taken with it: ``_on_last_stream``),
  with its own cProfile; ``batched_intake_over_per_sample_callbacks_median`` their ratio;
* ``node_callbacks_without_probabilities``: the defaults with ``publish_probabilities`` off:
  what the per-sample probability message costs (docs/mmae.md "The MMAE node's cost");
* ``node_callbacks_intake_<P>ms``: the batched intake at the other periods of
  TRADE_OFF_PERIODS_S;
* ``profile``: the top functions of a cProfile of the node callbacks.
* E37 (decision 'innovation_tsa', docs/method.md section 4): the same bank calibrated on
  E37_CALIBRATION_RUNS healthy runs of the truth (core Q / R kept, the periodic baseline and
  E37's statistics learnt), fed the same messages with decision 'argmax' and
  'innovation_tsa' on that one calibration, interleaved repeat by repeat
  (``node_callbacks_calibrated_argmax``, ``node_callbacks_innovation_tsa``,
  ``innovation_tsa_over_argmax_median``: what keeping the run's innovation average and
  deciding by it costs the node per sample); and the node's OnlineMMAE alone on the same
  samples with both decisions (``online_mmae_calibrated_argmax``,
  ``online_mmae_innovation_tsa``, ``online_mmae_innovation_tsa_over_argmax_median``). E37's
  decision at a run's end (E36's whitening, a few triangular solves of the features' order,
  m (2H + 1)) is BLAS: the flown node has one BLAS thread (hums_runtime.environment), and so
  has this process under `hums bench --node` (cli.main sets it before numpy's import; an
  environment that sets the variables keeps its own; ``setup.blas_thread_env`` records them).
  Measured 2026-12-24 on the loaded 2-core machine, load 6-7: OnlineMMAE 25.1 -> 30.3 us a
  sample with OPENBLAS_NUM_THREADS=1, 28.8 -> 70.0 with OpenBLAS's threads.

With ``flights`` > 0 it also flies the real system (bench/flights.trial) that many times at 1x
with every sensor for each of flight_variants() (``hums bench --node --flight-variants``: some
of them), interleaved (flight 1 of each, then flight 2 of each, ...): the node's defaults, the
old default (a wake-up per sample), the batched intake at the other periods of
TRADE_OFF_PERIODS_S, probabilities of every 16th sample only and the defaults without the
severity estimates: the MMAE node's CPU (kernel rusage of its process tree / flight wall time,
% of one core; split into the node's own process and its severity worker), every message
recorded,
the sample-to-probability and sample-to-decision latency p50 / p99 of each flight with their
spread, and each variant's CPU ratio to the per-sample wake-up's flight of the same round.
``summary`` (first in the JSON) states the defaults' CPU and p99 latencies and the goal.
The machine's load (os.getloadavg) is stated next to every absolute figure.
"""

from __future__ import annotations

import cProfile
import io
import os
import pstats
import statistics
import time

import numpy as np

from hums_runtime.environment import BLAS_THREAD_VARS

ALL = ("tip", "hub", "accel")


def _default(name: str):
    """A node parameter's default, read from PARAMS (never typed twice)."""
    from hums_mmae.nodes.mmae_params import PARAMS

    return next(q.default for q in PARAMS if q.name == name)


def _params(**over) -> dict:
    """The node's defaults with every sensor (and ``over``)."""
    from hums_mmae.nodes.mmae_params import PARAMS

    p = {q.name: q.default for q in PARAMS}
    p.update({"sensors": list(ALL)}, **over)
    return p


def _ros_args(over: dict) -> list:
    args = ["--ros-args"]
    for k, v in over.items():
        v = "[" + ",".join(v) + "]" if isinstance(v, (list, tuple)) else str(v).lower() \
            if isinstance(v, bool) else v
        args += ["-p", f"{k}:={v}"]
    return args


def _load() -> list:
    return [round(x, 2) for x in os.getloadavg()]


def _stats(times_s, n_samples) -> dict:
    us = [1e6 * t / n_samples for t in times_s]
    return {"min": min(us), "median": statistics.median(us), "max": max(us)}


def _clocks():
    """(wall, this process's CPU) seconds: on a loaded machine the CPU time is the figure (the
    wall time also counts the waits for a core)."""
    return time.perf_counter(), time.process_time()


def _since(start) -> tuple:
    wall, cpu = _clocks()
    return wall - start[0], cpu - start[1]


def _timings(pairs, n_samples) -> dict:
    return {"cpu_us_per_sample": _stats([c for _, c in pairs], n_samples),
            "wall_us_per_sample": _stats([w for w, _ in pairs], n_samples)}


def _truth(setup, runs: int, seed: int = 0):
    from hums_mmae.core.bank_setup import true_fault
    from hums_truth.rigid.truth import simulate_truth

    return simulate_truth(setup.params(), true_fault("pitch_link", 3), setup.sensors,
                          n_runs=runs, n_revs=5, samples_per_rev=setup.samples_per_rev, seed=seed)


def _messages(codec, rec, t0_ns: int, dt_ns: float, revs_per_run: int):
    """The truth's messages of the flight, in publishing order: ("tacho", TachoPulse) at each
    revolution start, then (stream index, CDR bytes) per stream and sample."""
    from hums_sensors.messages import TachoPulse

    n_runs, n_samples, _ = rec.z.shape
    n = n_samples // revs_per_run
    out = []
    for r in range(n_runs):
        for i in range(n_samples):
            k = r * n_samples + i
            stamp = t0_ns + int(round(k * dt_ns))
            if i % n == 0:
                rev = i // n
                out.append(("tacho", TachoPulse(stamp, r, rev, r * revs_per_run + rev, k, n,
                                                revs_per_run, 2e9 * np.pi / (dt_ns * n))))
            z = rec.z[r, i]
            for j, s in enumerate(codec.streams):
                out.append((j, s.to_cdr(z[s.indices], stamp)))
    return out


def _feed_batched(node, messages, samples_per_intake: int) -> tuple:
    """The node's batched intake (intake_period_s): the streams' messages of
    ``samples_per_intake`` samples at a time through ``_intake_block``, the tacho pulses
    through their callback as they come; returns (wall, CPU) seconds taken."""
    n_streams = len(node.codec.streams)
    queued = [[] for _ in range(n_streams)]
    intake = node._intake_block
    per = samples_per_intake * n_streams
    count = 0
    start = _clocks()
    for key, m in messages:
        if key == "tacho":
            node._add_pulse(m, time.monotonic())
            continue
        queued[key].append((m, 0))
        count += 1
        if count % per == 0:
            intake(queued, time.monotonic(), time.time_ns())
            queued = [[] for _ in range(n_streams)]
    intake(queued, time.monotonic(), time.time_ns())
    return _since(start)


def _feed(node, messages) -> tuple:
    """Every message through the node's own callbacks as its executor has them: the tacho's,
    and per sample the last stream's (``_on_last_stream``) with the messages its wake-up takes
    from the other streams' queues (here from lists: the rmw takes are not in the figure);
    returns (wall, CPU) seconds taken."""
    last = len(node.codec.streams) - 1
    handle = node._sensor_cb(node.codec.streams[last], trigger=False)
    on_last = node._on_last_stream
    queued = [[] for _ in range(last)]
    start = _clocks()
    for key, m in messages:
        if key == "tacho":
            node._add_pulse(m, time.monotonic())
        elif key == last:
            node._awake()
            on_last(queued, m, handle)
            queued = [[] for _ in range(last)]
        else:
            queued[key].append(m)
    return _since(start)


def _node_callbacks(messages, n_samples, repeats, over, profile=False) -> dict:
    """The MMAE node (parameters: every sensor plus ``over``) fed ``messages`` ``repeats``
    times, a fresh node each time (and once more under cProfile); with an ``intake_period_s``
    > 0 (``over``'s or the default) through its batched intake, that period's samples at a
    time at 1x, else through the per-sample wake-up's callbacks."""
    import contextlib

    import rclpy

    from hums_mmae.nodes.mmae_node import MMAENode
    from hums_runtime.environment import ensure_ros_env

    ensure_ros_env()
    times, prof = [], None
    rclpy.init(args=_ros_args({"sensors": list(ALL), **over}))
    period = over.get("intake_period_s", _default("intake_period_s"))

    def feed(node):
        if not period:
            return _feed(node, messages)
        rate = node.setup.params().rotor_speed * node.p["samples_per_rev"] / (2 * np.pi)
        return _feed_batched(node, messages, max(1, round(period * rate)))
    try:
        for rep in range(repeats + (1 if profile else 0)):
            with contextlib.redirect_stdout(io.StringIO()):  # its HUMS_READY line: not our JSON
                node = MMAENode()
                node.build()   # what node_main does: the bank, then the outputs and inputs
                node.ready()
            if getattr(node, "severity", None) is not None:
                # the per-sample cost, not the severity worker's start-up beside it (a process
                # starting and importing for ~1 s, counted by the flights)
                node.severity.wait_started(60.0)
            try:
                if profile and rep == repeats:
                    prof = cProfile.Profile()
                    prof.enable()
                    feed(node)
                    prof.disable()
                else:
                    times.append(feed(node))
                processed = node.processed
                published = node.published
            finally:
                if getattr(node, "severity", None) is not None:
                    # its severity worker stopped with it: left running, each repeat's worker
                    # (a process building its sub-bank on the first estimate) burnt the
                    # cores beside the next repeats' timings
                    node.severity.close()
                node.inputs.destroy_node()
                node.destroy_node()
    finally:
        rclpy.shutdown()
    out = {**_timings(times, n_samples), "samples_processed": processed,
           "samples": n_samples, "published": published}
    if prof is not None:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(30)
        out["profile"] = [ln for ln in s.getvalue().splitlines() if ln.strip()][:42]
    return out


E37_CALIBRATION_RUNS = 19   # the fewest that set E37's threshold at the default p_FA 0.05


def _e37_calibration(setup, path) -> None:
    """A calibration of the bench's bank with E37's statistics (hums calibrate --decision
    innovation_tsa on E37_CALIBRATION_RUNS healthy runs of the ideal truth, without the noise
    search: the bench times the decision, not the calibration), written to ``path``."""
    import dataclasses

    from hums_mmae.core.calibration import DEFAULT_HARMONICS
    from hums_mmae.tools.calibrate import calibrate_runs
    from hums_truth.rigid.truth import simulate_truth

    setup = dataclasses.replace(setup, decision="innovation_tsa")
    rec = simulate_truth(setup.params(), None, setup.sensors, n_runs=E37_CALIBRATION_RUNS,
                         n_revs=_default("revs_per_run"), samples_per_rev=setup.samples_per_rev,
                         seed=37)
    cal = calibrate_runs(setup, rec.z, {"source": "simulated", "bench": "hums bench --node"},
                         DEFAULT_HARMONICS, fit_noise=False)
    cal.save(path)


def _online_mmae(setup, z, gains, evidence, repeats) -> list:
    """(wall, CPU) seconds of OnlineMMAE.process over the runs z (runs, samples, m), the node's
    bank and per-sample bookkeeping without ROS, ``repeats`` times."""
    from hums_mmae.nodes.align import OnlineMMAE, ReadySample

    bank = setup.bank(gains)
    bank.prepare_live()
    n_runs, n, _ = z.shape
    revs = _default("revs_per_run")
    per_rev = n // revs
    samples = [ReadySample(int(i * 1e6), i, i // n, (i % n) // per_rev, i % per_rev,
                           z[i // n, i % n], (), 0.0) for i in range(n_runs * n)]
    out = []
    for _ in range(repeats):
        online = OnlineMMAE(bank, per_rev, revs, evidence=evidence)
        start = _clocks()
        for rs in samples:
            online.process(rs, 1e6)
        out.append(_since(start))
    return out


def _e37_layers(setup, p, rec, messages, total, repeats) -> dict:
    """The E37 layers (module docstring), argmax and innovation_tsa on one calibration."""
    import dataclasses
    import tempfile
    from pathlib import Path

    out = {}
    with tempfile.TemporaryDirectory(prefix="hums-bench-e37-") as tmp:
        cal = str(Path(tmp) / "e37.json")
        t = time.perf_counter()
        _e37_calibration(setup, cal)
        out["e37_calibration_s"] = time.perf_counter() - t
        calibrated = dataclasses.replace(setup, calibration_path=cal)
        e37 = dataclasses.replace(calibrated, decision="innovation_tsa")
        rule = e37.evidence_decision(e37.calibration())
        argmax, tsa = [], []
        for _ in range(repeats):   # interleaved: the machine's drift hits both alike
            argmax += _online_mmae(calibrated, rec.z, p["gains"], None, 1)
            tsa += _online_mmae(e37, rec.z, p["gains"], rule, 1)
        out["online_mmae_calibrated_argmax"] = _timings(argmax, total)
        out["online_mmae_innovation_tsa"] = _timings(tsa, total)
        out["online_mmae_innovation_tsa_over_argmax_median"] = (
            out["online_mmae_innovation_tsa"]["cpu_us_per_sample"]["median"]
            / out["online_mmae_calibrated_argmax"]["cpu_us_per_sample"]["median"])
        runs_a, runs_t = [], []
        for _ in range(repeats):
            runs_a.append(_node_callbacks(messages, total, 1, {"calibration_path": cal}))
            runs_t.append(_node_callbacks(messages, total, 1, {
                "calibration_path": cal, "decision": "innovation_tsa"}))

        def merged(parts):
            cpu = [x["cpu_us_per_sample"]["median"] for x in parts]
            wall = [x["wall_us_per_sample"]["median"] for x in parts]
            return {"cpu_us_per_sample": {"min": min(cpu), "median": statistics.median(cpu),
                                          "max": max(cpu)},
                    "wall_us_per_sample": {"min": min(wall), "median": statistics.median(wall),
                                           "max": max(wall)},
                    "samples_processed": parts[-1]["samples_processed"], "samples": total}
        out["node_callbacks_calibrated_argmax"] = merged(runs_a)
        out["node_callbacks_innovation_tsa"] = merged(runs_t)
        out["innovation_tsa_over_argmax_median"] = (
            out["node_callbacks_innovation_tsa"]["cpu_us_per_sample"]["median"]
            / out["node_callbacks_calibrated_argmax"]["cpu_us_per_sample"]["median"])
        out["innovation_tsa_over_argmax_per_repeat"] = [
            t["cpu_us_per_sample"]["median"] / a["cpu_us_per_sample"]["median"]
            for a, t in zip(runs_a, runs_t)]
    return out


def bench_node(runs: int = 4, repeats: int = 3, flights: int = 0, flight_runs: int = 20,
               variants=None) -> dict:
    """The layers, and with ``flights`` the flights of ``variants`` (names of flight_variants;
    None: all of them)."""
    from hums_mmae.nodes.mmae_params import bank_setup
    from hums_sensors import messages as sm

    if flights:
        variants = flight_variants(variants)  # an unknown name: refused before any layer
    load0 = _load()
    p = _params()
    setup = bank_setup(p)
    bank = setup.bank(p["gains"])
    rec = _truth(setup, runs)
    z1 = rec.z[:1]
    n = z1.shape[1]
    batch, live = [], []
    for _ in range(repeats):  # interleaved: the machine's drift hits both alike
        start = _clocks()
        hist = bank.run(z1, store_residuals=False)
        batch.append(_since(start))
        bank.reset(1, 0)
        start = _clocks()
        step = bank.step
        for i in range(n):
            step(z1[:, i], i % bank.n_phases)
        live.append(_since(start))
    bank.reset(1, 0)  # untimed: the live step against the batch over the whole run
    live_log_prob = np.stack([bank.step(z1[:, i], i % bank.n_phases).log_prob[0]
                              for i in range(n)])
    diff = float(np.abs(live_log_prob - hist.log_prob[0]).max())
    codec = sm.SensorCodec.from_sensor_set(setup.sensors)
    dt_ns = 2e9 * np.pi / (setup.params().rotor_speed * p["samples_per_rev"])
    messages = _messages(codec, rec, 1_000_000_000, dt_ns, p["revs_per_run"])
    total = rec.z.shape[0] * rec.z.shape[1]
    res = {"setup": {"sensors": list(ALL), "streams": len(codec.streams),
                     "channels": int(z1.shape[2]), "hypotheses": len(bank.names),
                     "states": int(bank._x.shape[-1]), "samples_per_run": n,
                     "runs_fed_to_the_node": int(rec.z.shape[0]), "repeats": repeats,
                     # the in-process layers' BLAS threads (the flown node's: 1; cli.main)
                     "blas_thread_env": {v: os.environ.get(v) for v in BLAS_THREAD_VARS}},
           "batch": _timings(batch, n), "live_step": _timings(live, n),
           "live_step_max_abs_log_prob_diff_from_batch": diff}
    res["live_over_batch_min"] = (res["live_step"]["cpu_us_per_sample"]["min"]
                                  / res["batch"]["cpu_us_per_sample"]["min"])
    default_s = _default("intake_period_s")
    res["node_callbacks"] = _node_callbacks(messages, total, repeats, {}, profile=True)
    res["node_callbacks_per_sample_wakeup"] = _node_callbacks(
        messages, total, repeats, {"intake_period_s": 0.0}, profile=True)
    res["node_callbacks_without_probabilities"] = _node_callbacks(
        messages, total, repeats, {"publish_probabilities": False})
    for period in TRADE_OFF_PERIODS_S:
        if period != default_s:
            res[f"node_callbacks_intake_{1e3 * period:g}ms"] = _node_callbacks(
                messages, total, repeats, {"intake_period_s": period})
    res.update(_e37_layers(setup, p, rec, messages, total, repeats))
    res["node_callbacks_over_batch_min"] = (res["node_callbacks"]["cpu_us_per_sample"]["min"]
                                            / res["batch"]["cpu_us_per_sample"]["min"])
    res["batched_intake_over_per_sample_callbacks_median"] = (
        res["node_callbacks"]["cpu_us_per_sample"]["median"]
        / res["node_callbacks_per_sample_wakeup"]["cpu_us_per_sample"]["median"])
    res["load_average_1_5_15_min"] = [load0, _load()]
    res["goals"] = {"live_step_within_3x_of_batch": res["live_over_batch_min"] <= 3.0,
                    # issue 27: the node's per-sample step at most 2x today's, E37 included
                    "innovation_tsa_within_2x_of_argmax":
                        res["innovation_tsa_over_argmax_median"] <= 2.0}
    summary = {"intake_period_s": default_s}
    if flights:
        figures = flight_figures(flights, flight_runs, variants)
        res["flights_1x_all_sensors"] = figures["defaults"]
        for name in variants:
            if name != "defaults":
                res[f"flights_1x_all_sensors_{name}"] = figures[name]
        cpu = figures["defaults"]["mmae_cpu_percent_per_flight"]
        res["goals"]["mmae_cpu_at_most_25_percent_median"] = bool(
            cpu and statistics.median(cpu) <= GOAL_CPU_PERCENT)
        for name in variants:  # side by side in one run: each variant's CPU over the old default's
            alt = figures[name]["mmae_cpu_percent_per_flight"]
            if name != "per_sample_wakeup" and "per_sample_wakeup" in figures:
                res[f"{name}_cpu_ratio_to_per_sample_wakeup"] = _ratios(
                    figures[name]["flights"], figures["per_sample_wakeup"]["flights"])
            if name != "defaults":
                res["goals"][f"mmae_cpu_at_most_25_percent_median_{name}"] = bool(
                    alt and statistics.median(alt) <= GOAL_CPU_PERCENT)
        d = figures["defaults"]
        summary.update({
            "flights": flights, "runs_per_flight": flight_runs,
            "mmae_cpu_percent": d["mmae_cpu_percent"],
            "mmae_cpu_us_per_sample": d["mmae_cpu_us_per_sample"],
            "mmae_cpu_percent_per_sample_wakeup": (figures.get("per_sample_wakeup") or {}).get(
                "mmae_cpu_percent"),
            "mmae_own_process_cpu_percent": d["mmae_own_process_cpu_percent"],
            "mmae_severity_worker_cpu_percent": d["mmae_severity_worker_cpu_percent"],
            "mmae_cpu_percent_severity_estimates_none": (
                figures.get("severity_estimates_none") or {}).get("mmae_cpu_percent"),
            "cpu_ratio_to_per_sample_wakeup": res.get(
                "defaults_cpu_ratio_to_per_sample_wakeup"),
            "probability_latency_p99_ms": d["latency_p99_ms"],
            "decision_latency_p99_ms": d["decision_latency_p99_ms"],
            "goal_cpu_percent": GOAL_CPU_PERCENT,
            "goal_met": res["goals"]["mmae_cpu_at_most_25_percent_median"],
            "load_average_before_each_flight": [f["load_before"] for f in d["flights"]]})
    return {"summary": summary, **res}


# The issue-28.15 goal: the MMAE node's CPU at its defaults, 1x, every sensor (% of one core).
GOAL_CPU_PERCENT = 25.0
# The intake periods whose CPU / latency trade-off chose the default (docs/mmae.md "The MMAE
# node's cost"); the default is flown as "defaults", the others beside it.
TRADE_OFF_PERIODS_S = (0.005, 0.01, 0.02)
PROPOSAL_EVERY = 16  # probabilities of every 16th sample only (probabilities_every)


def _ratios(alt: list, old: list) -> dict | None:
    """Per round (the two flights flown one after the other): the variant's MMAE CPU per
    processed sample over the per-sample wake-up's, with their spread."""
    r = [a["mmae_cpu_us_per_sample"] / b["mmae_cpu_us_per_sample"] for a, b in zip(alt, old)
         if a.get("mmae_cpu_us_per_sample") and b.get("mmae_cpu_us_per_sample")]
    return {"per_round": r, "min": min(r), "median": statistics.median(r),
            "max": max(r)} if r else None


def flight_variants(names=None) -> dict:
    """name -> `hums fly` options of the flights side by side: the node's defaults, the old
    default (a wake-up per sample, intake_period_s 0), the trade-off's other periods,
    probabilities of every 16th sample at the defaults, and the defaults without the severity
    estimates (severity_estimates none: the node without its severity worker, E21-E23).
    ``names``: only these (the defaults always, first); an unknown name is a ParameterError."""
    from hums_mmae.core.errors import ParameterError

    default_s = _default("intake_period_s")
    out = {"defaults": {}, "per_sample_wakeup": {"intake_period": 0.0}}
    for period in TRADE_OFF_PERIODS_S:
        if period != default_s:
            out[f"intake_{1e3 * period:g}ms"] = {"intake_period": period}
    out[f"probabilities_every_{PROPOSAL_EVERY}"] = {"probabilities_every": PROPOSAL_EVERY}
    out["severity_estimates_none"] = {"severity_estimates": "none"}
    if names is None:
        return out
    unknown = [n for n in names if n not in out]
    if unknown:
        raise ParameterError(f"flight variant(s) {', '.join(unknown)}: known {', '.join(out)}")
    return {n: out[n] for n in ["defaults", *[n for n in names if n != "defaults"]]}


def flight_figures(flights: int, runs: int, variants=None) -> dict:
    """``flights`` real flights at 1x with every sensor for each of ``variants`` (name ->
    `hums fly` options; default flight_variants()), interleaved (flight 1 of each, then
    flight 2 of each, ...): MMAE CPU, losses, latency per variant."""
    import tempfile
    from pathlib import Path

    variants = flight_variants() if variants is None else variants
    domain = int(os.environ.get("HUMS_BENCH_DOMAIN", 150 + os.getpid() % 50))
    per = {k: [] for k in variants}
    with tempfile.TemporaryDirectory(prefix="hums_bench_node_") as tmp:
        for i in range(flights):
            for name, options in variants.items():
                per[name].append(_flight(runs, Path(tmp), domain, f"_node{i}_{name}", options))
    return {k: _flight_summary(v, runs) for k, v in per.items()}


def _flight(runs, tmp, domain, tag, options) -> dict:
    from hums_mmae.bench import flights as fl

    load = _load()
    tr = fl.trial(list(ALL), 1.0, runs, tmp, domain, latency=True, tag=tag, options=options)
    lat = tr.get("latency_sample_to_probability") or {}
    dec = tr.get("latency_sample_to_decision") or {}
    cpu = tr["cpu_percent_of_one_core_during_flight"]
    own = (tr.get("cpu_percent_of_one_core_own_process") or {}).get("mmae")
    # the node's CPU per sample it processed: on a loaded machine a node that fell behind
    # stretches the flight, so its % of a core understates what it needs; this does not
    per_sample = (cpu["mmae"] * 1e4 * tr["flight_s"] / tr["mmae_processed"]
                  if cpu.get("mmae") is not None and tr["mmae_processed"] else None)
    return {"ok": tr["ok"], "load_before": load, "options": options,
            "cpu_percent": cpu, "mmae_cpu_us_per_sample": per_sample,
            # the node's process alone, and its descendants: the severity worker (E21-E23)
            "mmae_own_process_cpu_percent": own,
            "mmae_severity_worker_cpu_percent": (cpu["mmae"] - own if own is not None
                                                 and cpu.get("mmae") is not None else None),
            "lost_messages": tr["lost_messages"], "samples": tr["samples"],
            "mmae_processed": tr["mmae_processed"], "rejected": tr.get("rejected"),
            "latency_p50_ms": lat.get("p50_ms"), "latency_p99_ms": lat.get("p99_ms"),
            "decision_latency_p50_ms": dec.get("p50_ms"),
            "decision_latency_p99_ms": dec.get("p99_ms"),
            "decision_latency_max_ms": dec.get("max_ms"), "decisions": dec.get("n"),
            "mmae_internal_latency_ms": tr.get("mmae_internal_latency_ms"),
            "bank_and_publish_ms": (tr.get("latency_legs") or {}).get("bank_and_publish")}


def _flight_summary(per: list, runs: int) -> dict:
    cpu = [f["cpu_percent"].get("mmae") for f in per if f["cpu_percent"].get("mmae") is not None]
    p50 = [f["latency_p50_ms"] for f in per if f["latency_p50_ms"] is not None]
    p99 = [f["latency_p99_ms"] for f in per if f["latency_p99_ms"] is not None]
    d99 = [f["decision_latency_p99_ms"] for f in per if f.get("decision_latency_p99_ms")
           is not None]

    def spread(v):
        return {"min": min(v), "median": statistics.median(v), "max": max(v)} if v else None

    us = [f["mmae_cpu_us_per_sample"] for f in per if f.get("mmae_cpu_us_per_sample")]
    own = [f["mmae_own_process_cpu_percent"] for f in per
           if f.get("mmae_own_process_cpu_percent") is not None]
    worker = [f["mmae_severity_worker_cpu_percent"] for f in per
              if f.get("mmae_severity_worker_cpu_percent") is not None]
    return {"flights": per, "runs_per_flight": runs,
            "mmae_cpu_percent_per_flight": cpu, "mmae_cpu_percent": spread(cpu),
            "mmae_cpu_us_per_sample_per_flight": us, "mmae_cpu_us_per_sample": spread(us),
            "mmae_own_process_cpu_percent": spread(own),
            "mmae_severity_worker_cpu_percent": spread(worker),
            "latency_p50_ms": spread(p50), "latency_p99_ms": spread(p99),
            "decision_latency_p99_ms": spread(d99),
            "no_loss_every_flight": all(f["ok"] and not f["lost_messages"] for f in per)}
