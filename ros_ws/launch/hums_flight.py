#!/usr/bin/env python3
"""HUMS simulated flight: truth node -> MMAE node -> ground station, every topic recorded.

This is the launch script to copy for your own set-ups (there is no `ros2 launch` here: it is
plain Python on top of hums_mmae.tools.launcher). It

1. starts the recorder, the ground station, the MMAE node and the truth node, each as a process
   with its params file (<package>/config/*.params.yaml) plus the overrides below, all at once;
2. waits for discovery before data flows: every node prints HUMS_READY only after its own
   outputs have their subscribers (`min_subscribers`: the recorder, and for the truth node the
   MMAE node too), so no sample is published before the bank and the bag can receive it;
3. prints every per-revolution decision and the ground station's verdict as they arrive;
4. ends when the verdict is complete (or all runs are flown), stops the nodes in order
   (truth, MMAE, ground station, then the recorder, which finalizes the bag) and
5. exits non-zero with a clear message when any node dies (exit 1) or does not come up (exit 2).

    .venv/bin/python ros_ws/launch/hums_flight.py --fault lag_damper --level 3 --sensors tip
    ros_ws/launch/hums_flight.py --runs 3     # the same: any python re-runs it in the venv
    hums fly --json            # the same, through the hums CLI

Output: a flight directory flight_<date>_<time>/ in $HUMS_DATA_DIR (default: bags/ under the current
directory) with bag/ (rosbag2, MCAP), logs/<node>.log, summaries/<node>.json, ground_station.sqlite
and flight.json. Installed by hums_mmae as share/hums_mmae/launch/hums_flight.py.
"""

from __future__ import annotations

import json
import os
import sys
import time
from datetime import datetime
from pathlib import Path

try:  # run by a python without the project's packages (plain `python hums_flight.py`, ./): the
    import hums_mmae  # noqa: F401 - workspace's venv runs it instead
except ModuleNotFoundError:
    _venv = Path(__file__).resolve().parents[2] / ".venv"
    _venv_python = _venv / "bin" / "python"
    if _venv_python.exists() and Path(sys.prefix).resolve() != _venv.resolve():
        os.execv(str(_venv_python), [str(_venv_python), str(Path(__file__).resolve()),
                                     *sys.argv[1:]])
    sys.exit("hums_flight.py: the HUMS packages are not importable here: run `make setup` in "
             "the workspace, then `.venv/bin/python ros_ws/launch/hums_flight.py` (or `hums fly`)")

from hums_mmae.tools import bagio
from hums_mmae.tools.launcher import Interrupted, Launcher, LaunchError, NodeDied, NodeSpec

# the flags of `hums fly` and of this script (add your own in main() below)
from hums_mmae.tools.options import HumsParser, with_demo
from hums_mmae.tools.options import add_fly_arguments as add_arguments
from hums_runtime import environment, jsonio, parameters, system_topics
from hums_runtime.cpu_latency import CpuLatencyRequest


def _params_file(pkg, name):
    return environment.params_file_path(pkg, name)


def calibration_files(path: str) -> tuple[str, str]:
    """--calibration -> (the MMAE node's calibration_path, the ground station's Monte-Carlo file).

    A `hums calibrate` file calibrates the bank, and its Monte-Carlo figures of the calibrated
    bank (single-run p_FA / p_D, when it has them) design the ground station's experiment; any
    other JSON is a Monte-Carlo result for the ground station only (docs/calibration.md)."""
    if not path:
        return "", ""
    from hums_mmae.nodes import ground_station_store

    try:
        path = environment.resolve_package_uri(path)
    except FileNotFoundError as e:
        raise LaunchError(f"--calibration: {e}") from None
    from hums_mmae.tools import flight_checks

    try:  # a baseline calibration or a Monte-Carlo result; anything else refused (issue 28.5)
        kind = flight_checks.classify(path)
    except flight_checks.CheckError as e:
        raise LaunchError(str(e)) from None
    if kind != "baseline":
        return "", path
    return path, path if ground_station_store.has_monte_carlo(path) else ""


VERDICT_MAX_RUNS = 20   # runs a sequential / identity flight flies at most (without --runs)


def verdict_settings(o) -> tuple[str, str]:
    """(verdict mode, verdict design file) of the flight (issue 30, docs/method.md 6.1-6.3):
    --verdict-mode auto is sequential when there is a verdict design (--verdict-design, the
    demo's shipped one), else the paper's n_of_nd; sequential / identity need the design."""
    mode = getattr(o, "verdict_mode", "auto")
    path = getattr(o, "verdict_design", "") or ""
    if path:
        try:
            path = str(environment.resolve_package_uri(path))
        except FileNotFoundError as e:
            raise LaunchError(f"--verdict-design: {e}") from None
    elif getattr(o, "calibration", ""):   # a calibration carrying its healthy statistics'
        path = calibration_design(o.calibration)   # verdict design (hums calibrate BAGS)
    if path:   # read before any node starts: a bad file fails in a second, not at the end
        from hums_mmae.core.errors import ParameterError as DesignError
        from hums_mmae.core.sequential import VerdictDesign

        try:
            design = VerdictDesign.load(path)
        except DesignError as e:
            raise LaunchError(f"--verdict-design: {e}") from None
        revs = getattr(o, "revs", design.revs_per_run)
        if design.revs_per_run != revs:
            raise LaunchError(f"--verdict-design {path}: learnt on {design.revs_per_run}-"
                              f"revolution runs, this flight's are of {revs} (--revs)")
    if mode == "auto":
        mode = "sequential" if path else "n_of_nd"
    if mode != "n_of_nd" and not path:
        raise LaunchError(f"--verdict-mode {mode} needs --verdict-design FILE (hums study "
                          "sequential writes design_<bank>.json)")
    return mode, path


def calibration_design(calibration: str) -> str:
    """The calibration's path when it carries a verdict design (its healthy statistics, learnt
    from the recorded runs by hums calibrate BAGS: core/sequential.embedded_design), else ""."""
    from hums_mmae.core.sequential import embedded_design

    bank_cal = calibration_files(calibration)[0]
    if not bank_cal:
        return ""
    try:
        data = json.loads(Path(bank_cal).read_text())
    except (OSError, ValueError):
        return ""   # calibration_files read it already: not reached
    return bank_cal if embedded_design(data) is not None else ""


def verdict_params(o, gs_calibration: str, n_runs: int) -> dict:
    mode, path = verdict_settings(o)
    if mode == "n_of_nd":
        return {"verdict_mode": mode, "design_file": gs_calibration}
    return {"verdict_mode": mode, "design_file": path, "max_runs": int(n_runs),
            "alpha": float(getattr(o, "alpha", 0.01)), "beta": float(getattr(o, "beta", 0.01))}


def system(o, flight: Path, n_runs: int) -> dict:
    """The four nodes of the system with their parameters (edit here for your own set-up)."""
    bank_calibration, gs_calibration = calibration_files(o.calibration)
    sensors = list(dict.fromkeys(o.sensors))
    noise = {"tip_sigma": o.tip_sigma, "hub_sigma": o.hub_sigma, "accel_sigma_g": o.accel_sigma_g}
    summaries = flight / "summaries"
    rec_on = not o.no_recorder
    nodes = {}
    if rec_on:
        nodes["recorder"] = NodeSpec("recorder", "hums_mmae.tools.recorder", {
            "bag_path": str(flight / "bag"), "summary_path": str(summaries / "recorder.json")},
            _params_file("hums_mmae", "recorder.params.yaml"), 60,
            cpu_policy="background",  # off the latency path: see ros_launch.NodeSpec
            params_module="hums_mmae.tools.recorder_params")
    nodes["ground_station"] = NodeSpec("ground_station", "hums_mmae.nodes.ground_station_node", {
        "experiment": o.experiment, "db_path": o.db or str(flight / "ground_station.sqlite"),
        "new_store": bool(getattr(o, "new_store", False)),
        # issue 30: the verdict mode and its design (verdict_settings)
        **verdict_params(o, gs_calibration, n_runs),
        "design_fault": o.design_fault, "p_fa": o.p_fa, "p_d": o.p_d,
        "target_p_fa": o.target_p_fa, "target_p_d": o.target_p_d,
        "revs_per_run": o.revs,   # --revs: the single run's length, the same in every node
        "min_subscribers": 1 if rec_on else 0,
        "summary_path": str(summaries / "ground_station.json")},
        _params_file("hums_mmae", "ground_station.params.yaml"), 60, cpu_policy="background",
        params_module="hums_mmae.nodes.ground_station_params")
    nodes["mmae"] = NodeSpec("mmae", "hums_mmae.nodes.mmae_node", {
        "sensors": sensors, **noise, "level": o.bank_level, "hypotheses": o.hypotheses,
        "samples_per_rev": o.samples_per_rev, "min_subscribers": 1 if rec_on else 0,
        "revs_per_run": o.revs, "calibration_path": bank_calibration,
        # E16: the measured rotor speed as the filters' known inputs (--known-inputs)
        "known_inputs": getattr(o, "known_inputs", "none"),
        **({} if getattr(o, "speed_source", None) is None
           else {"speed_source": o.speed_source}),
        # E17/E18: the gust's shaping states in every filter (--gust-model); their intensity
        # and scale the calibration's unless --gust-sigma / --gust-length give them (0: not)
        "gust_model": getattr(o, "gust_model", "none"),
        **({} if getattr(o, "gust_sigma", None) is None
           else {"gust_sigma_w": o.gust_sigma, "gust_length_m": o.gust_length or 0.0}),
        # E30: each run's filters start from their response to the tacho history before it;
        # E31: the run's verdict by its evidence at a design p_FA (--warm-start-revs,
        # --decision, --design-p-fa; the calibration must have been made for them)
        "warm_start_revs": int(getattr(o, "warm_start_revs", 0)),
        "decision": getattr(o, "decision", "argmax"),
        "design_p_fa": float(getattr(o, "design_p_fa", 0.05)),
        "publish_probabilities": o.publish_probabilities,
        "probabilities_every": o.probabilities_every,
        **({} if getattr(o, "intake_period", None) is None
           else {"intake_period_s": o.intake_period}),
        # at high real-time factors a late stream is still in the DDS queue, not lost
        "sensor_timeout_s": max(0.5, 1.0 / max(o.rtf, 1e-3)),
        # issues 31, 32: the severity per run, the trend's hour meter, the onset CUSUM
        "severity_estimates": getattr(o, "severity_estimates", "identified"),
        "flight_hours": float(getattr(o, "flight_hours", -1.0)),
        "onset_threshold": float(getattr(o, "onset_threshold", 0.0)),
        "summary_path": str(summaries / "mmae.json"),
        "timing_path": str(summaries / "mmae_timing.npy") if o.timing else ""},
        _params_file("hums_mmae", "mmae.params.yaml"), 900,
        params_module="hums_mmae.nodes.mmae_params")
    nodes["truth"] = NodeSpec("truth", "hums_truth.truth_node", {
        "fault": o.fault, "level": o.level, "faulty_blade": o.blade, "sensors": sensors, **noise,
        "samples_per_rev": o.samples_per_rev, "revs_per_run": o.revs, "n_runs": n_runs,
        "seed": o.seed, "truth": o.truth, "aircraft": o.aircraft,
        "real_time_factor": o.rtf, "min_subscribers": 2 if rec_on else 1,
        "mute_streams": list(o.mute) or [""],
        "summary_path": str(summaries / "truth.json"),
        "timing_path": str(summaries / "truth_timing.npy") if o.timing else ""},
        _params_file("hums_truth", "truth.params.yaml"), 900,
        params_module="hums_truth.truth_params",
        # its n_runs flown, it exits 0: a short flight can end while the launcher still waits
        # for another node's ready line (CI, 3 runs at 4x: "node 'truth' died (exit code 0)")
        exits_when_done=n_runs > 0)
    return nodes


class Watcher:
    """The launcher's own rclpy node: decisions and verdicts as they arrive."""

    def __init__(self, domain_id: int, quiet: bool, out=sys.stdout, namespace: str = ""):
        import rclpy

        from hums_interfaces.msg import GroundStationVerdict, RevolutionDecision

        environment.ensure_ros_env()
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        # in the aircraft's namespace: its decisions and verdict (issue 29.2)
        self.node = rclpy.create_node("hums_launcher", context=self.ctx,
                                      namespace=namespace or None)
        from rclpy.executors import SingleThreadedExecutor

        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.decisions, self.verdict = [], None
        self.quiet, self.out = quiet, out
        self.node.create_subscription(RevolutionDecision,
                                      system_topics.ros_name(system_topics.DECISION_TOPIC),
                                      self._dec, system_topics.qos("latched"))
        self.node.create_subscription(GroundStationVerdict,
                                      system_topics.ros_name(system_topics.VERDICT_TOPIC),
                                      self._ver, system_topics.qos("verdict"))

    def _dec(self, m):
        q = list(m.fitness)
        d = {"run": m.run, "revolution": m.revolution + 1, "identified": m.identified_name,
             "q": q[m.identified_index] if q else None, "detected": m.detected, "final": m.final,
             "fitness": dict(zip(m.hypothesis_names, q)),
             "samples_rejected": m.samples_rejected}
        self.decisions.append(d)
        if not self.quiet:
            print(f"run {m.run} rev {m.revolution + 1}: {m.identified_name:14s} q={d['q']:.3f}"
                  + ("  <- single-run verdict: " + ("DAMAGE" if m.detected else "no damage")
                     if m.final else ""), file=self.out, flush=True)

    def _ver(self, m):
        self.verdict = {"N": m.n_runs_required, "n_D": m.n_detect_threshold,
                        "runs_counted": m.runs_counted, "detections": m.detections,
                        "decision": m.decision_name, "complete": m.complete,
                        "design_P_FA": m.design_p_fa, "design_P_D": m.design_p_d,
                        "single_run_p_fa": m.single_run_p_fa, "single_run_p_d": m.single_run_p_d,
                        "calibration": m.calibration_source,
                        "last_identified": m.last_identified_name,
                        "verdict_mode": m.verdict_mode, "fault": m.fault_name,
                        "runs_used": m.runs_used, "alpha": m.alpha, "beta": m.beta,
                        "n_of_nd_N": m.n_of_nd_runs_required,
                        "n_of_nd_n_D": m.n_of_nd_threshold, "text": m.verdict_text}
        if not self.quiet and m.runs_counted and m.verdict_mode not in ("", "n_of_nd"):
            print(f"ground station: {m.verdict_text}"
                  f"{' (complete)' if m.complete else ''}", file=self.out, flush=True)
        elif not self.quiet and m.runs_counted:
            print(f"ground station: {m.detections}/{m.runs_counted} runs detected damage "
                  f"(N={m.n_runs_required}, n_D={m.n_detect_threshold}) -> "
                  f"{m.decision_name.upper()}{' (complete)' if m.complete else ''}",
                  file=self.out, flush=True)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while True:
            self.ex.spin_once(timeout_sec=0.02)
            if time.monotonic() >= end:
                break

    def close(self):
        self.ex.remove_node(self.node)
        self.node.destroy_node()
        self.ex.shutdown()
        self.rclpy.shutdown(context=self.ctx)


def check_parameters(nodes: dict) -> None:
    """Validate every node's parameters (params file + overrides) before anything starts."""
    import importlib

    for spec in nodes.values():
        mod = importlib.import_module(spec.params_module or spec.module)
        values = {}
        if spec.params_file:
            node_name = getattr(mod, "NODE_NAME", spec.name)
            values.update(parameters.load_params_yaml(spec.params_file, node_name))
        values.update(spec.params)
        try:
            parameters.validate_params(mod.PARAMS, values)
        except parameters.ParameterError as e:
            raise LaunchError(f"node {spec.name!r}: {e}") from None


def check_calibration(spec) -> None:
    """A calibration for another bank (channels, sensors, samples per rev, rotor) fails here,
    naming what differs, before any node starts; so does a gust model (E18) with neither its
    figures nor a calibration that learnt them."""
    from hums_mmae.nodes import mmae_params

    values = parameters.load_params_yaml(spec.params_file, mmae_params.NODE_NAME) \
        if spec.params_file else {}
    values.update(spec.params)
    gust = values.get("gust_model", "none") != "none"
    decision = values.get("decision", "argmax")
    evidence = decision in ("evidence", "innovation_tsa")   # E31's or E37's learnt statistics
    try:
        setup = mmae_params.bank_setup(parameters.validate_params(mmae_params.PARAMS, values))
    except ValueError as e:
        raise LaunchError(f"node 'mmae': {e}") from None
    if not spec.params.get("calibration_path") and not gust and not evidence:
        return setup
    try:
        cal = setup.calibration()
    except ValueError as e:
        raise LaunchError(f"--calibration: {e}") from None
    if evidence:   # E31 / E37 read the healthy statistics the calibration learnt
        try:
            cal_set = setup.calibration_set()
            for c in [None] if cal_set is None else cal_set.calibrations:
                rule = setup.evidence_decision(c)
                if decision == "innovation_tsa" and \
                        abs(rule.design_p_fa - setup.design_p_fa) > 1e-12:
                    raise ValueError(f"the calibration's E37 threshold is for design p_FA "
                                     f"{rule.design_p_fa:g}, --design-p-fa is "
                                     f"{setup.design_p_fa:g}")
        except ValueError as e:
            raise LaunchError(f"--decision {decision}: {e}") from None
    if gust:
        try:
            setup.gust(cal)
        except ValueError as e:
            raise LaunchError(f"--gust-model {values['gust_model']}: {e}") from None
    return setup


def check_flight_calibration(o, setup, log) -> list:
    """Before any node starts (issue 28.5, 28.7): the ground station's Monte-Carlo figures read
    and its design made; a Monte-Carlo result given to --calibration said (the bank flies
    uncalibrated); the calibration's aircraft, truth and hypotheses against the flight's,
    refused unless --accept-calibration-mismatch (then printed, and returned for flight.json)."""
    from hums_mmae.tools import flight_checks

    bank_cal, gs_cal = calibration_files(o.calibration)
    if o.calibration and not bank_cal:
        log(f"[fly] --calibration {o.calibration}: a Monte-Carlo result, not a baseline "
            "calibration: it designs the ground station's test only, the bank flies "
            "uncalibrated")
    try:
        if gs_cal:
            flight_checks.check_design(gs_cal, o.design_fault, o.target_p_fa, o.target_p_d)
        found = flight_checks.mismatches(bank_cal, setup.names, o.truth, o.aircraft,
                                         flight_checks.hypothesis_labels(setup)) \
            if bank_cal else []
    except (flight_checks.CheckError, ValueError) as e:
        raise LaunchError(str(e)) from None
    if found and not getattr(o, "accept_calibration_mismatch", False):
        raise LaunchError(f"--calibration {o.calibration}: {'; '.join(found)}: refused "
                          "(--accept-calibration-mismatch flies it anyway, flagged)")
    for m in found:
        log(f"[fly] WARNING: --calibration {o.calibration}: {m} (flown anyway: "
            "--accept-calibration-mismatch)")
    return found


def check_design_source(o, log) -> bool:
    """Issue 28.9: what the ground station designs its test from, said, never a silent default.
    A calibrated bank whose calibration carries no healthy statistics (no Monte-Carlo figures,
    no verdict design) with the default --p-fa / --p-d is refused: the defaults' healthy p_FA
    is not the calibrated bank's (0.84 on the realistic aircraft 7: a healthy aircraft got
    DAMAGE). --design-from-defaults flies it anyway, said loudly (returns True, flight.json
    design_from_defaults). --design-fault with nothing it could choose from is refused; with a
    sequential / identity verdict, which tests every fault, it is said to be unused."""
    from hums_mmae.tools.options import DEMO, FLY_DEFAULTS

    bank_cal, gs_cal = calibration_files(o.calibration)
    mode = verdict_settings(o)[0]
    if o.design_fault and mode != "n_of_nd" \
            and not (getattr(o, "demo", False) and o.design_fault == DEMO["design_fault"]):
        log(f"[fly] WARNING: --design-fault {o.design_fault}: not used: the {mode} verdict "
            "tests every fault of its design (it sizes the n_of_nd verdict only)")
    if mode != "n_of_nd" or gs_cal:
        return False
    if o.design_fault:
        raise LaunchError(f"--design-fault {o.design_fault}: the ground station designs from "
                          "--p-fa / --p-d here, which name no fault (it needs a --calibration "
                          "with damaged Monte-Carlo cells or healthy statistics)")
    defaults = (o.p_fa, o.p_d) == (FLY_DEFAULTS["p_fa"], FLY_DEFAULTS["p_d"])
    if not (bank_cal and defaults):
        return False
    why = (f"--calibration {o.calibration} carries no healthy statistics (hums calibrate BAGS "
           "learns them from the recorded runs; --simulate with --monte-carlo RUNS), so the "
           f"ground station would design from the defaults p_FA {o.p_fa:g} / p_D {o.p_d:g}, "
           "which are not this calibrated bank's")
    if not o.design_from_defaults:
        raise LaunchError(f"{why}: refused (give --p-fa / --p-d, or --design-from-defaults)")
    log(f"[fly] WARNING: {why}: designing from them anyway (--design-from-defaults)")
    return True


def _design_runs(o) -> tuple[int, int]:
    from hums_mmae.nodes import ground_station_store

    gs_calibration = calibration_files(o.calibration)[1]
    if gs_calibration:
        p_fa, p_d, _ = ground_station_store.read_calibration(gs_calibration,
                                                             o.design_fault)
    else:
        p_fa, p_d = o.p_fa, o.p_d
    d = ground_station_store.make_design(p_fa, p_d, o.target_p_fa, o.target_p_d)
    return d.n_required, d.n_threshold


def _design(o) -> tuple[int, int]:
    try:
        return _design_runs(o)
    except ValueError as e:
        raise LaunchError(f"ground-station design: {e}") from None


def fly(o, log=print) -> dict:
    """Run one flight; returns the result (also written to <flight>/flight.json)."""
    o = with_demo(o)
    flight = Path(o.out) if o.out else (environment.data_dir() /
                                        datetime.now().strftime("flight_%Y%m%d_%H%M%S"))
    if flight.exists() and any(flight.iterdir()):
        raise LaunchError(f"flight directory {flight} exists and is not empty")
    # the N-of-n_D design (E12, E13: ~0.4 s of CPU, scipy.special) gives the truth its number of
    # runs; with --runs only the report needs it, and it is made after the flight (made while
    # the nodes start, it held up the truth: 1 s on the 2 cores the four start-ups share)
    n_design = nd = None
    if not o.runs:
        n_design, nd = _design(o) if verdict_settings(o)[0] == "n_of_nd" else \
            (VERDICT_MAX_RUNS, 0)   # sequential / identity: until the verdict, at most this
    n_runs = o.runs or n_design
    cpu_latency = None
    if getattr(o, "cpu_latency_us", None) is not None:
        try:
            cpu_latency = CpuLatencyRequest(o.cpu_latency_us)
        except ValueError as e:
            raise LaunchError(f"--cpu-latency-us: {e}") from None
    nodes = system(o, flight, n_runs)
    for spec in nodes.values():  # --namespace, --ros-args: every node (issue 29.2, 29.9)
        spec.namespace, spec.ros_args = o.namespace, tuple(o.ros_args)
    # the calibration (its kind, design, provenance) and a bad option fail here, in a second
    mismatch = check_flight_calibration(o, check_calibration(nodes["mmae"]), log)
    if nodes["mmae"].params["warm_start_revs"] and o.truth != "ideal":
        # E30 reads the tacho before each run; the truth node's runs are independent
        # acquisitions laid end to end (each its own governor phase and pre-run history), so
        # that tacho is the previous run's (docs/method.md 2.1, measured there)
        log("[fly] note: --warm-start-revs on the simulated truth: its runs are independent "
            "acquisitions laid end to end, so the tacho before a run is the previous run's, not "
            "that run's own history; the filters start from the wrong forced response "
            "(docs/method.md 2.1)")
    from_defaults = check_design_source(o, log)
    check_parameters(nodes)
    flight.mkdir(parents=True, exist_ok=True)
    launcher = Launcher(flight, o.domain_id)
    result = {"flight_dir": str(flight), "bag": str(flight / "bag") if "recorder" in nodes else None,
              "domain_id": launcher.domain_id, "namespace": o.namespace or "/",
              "runs_planned": n_runs, "revs_per_run": o.revs,
              "recording": bool(o.fly_all),   # --ignore-verdict: every run, whatever the verdict
              "design": {"N": n_design, "n_D": nd}, "status": "starting",
              "bank_calibration": nodes["mmae"].params["calibration_path"] or None,
              "bank_known_inputs": nodes["mmae"].params["known_inputs"],
              "bank_gust_model": nodes["mmae"].params["gust_model"],
              "bank_warm_start_revs": nodes["mmae"].params["warm_start_revs"],     # E30
              "bank_decision": nodes["mmae"].params["decision"],                   # E31
              "bank_design_p_fa": nodes["mmae"].params["design_p_fa"],
              "calibration_mismatch": mismatch or None,
              "design_from_defaults": from_defaults,   # --design-from-defaults (issue 28.9)
              "truth": {"fidelity": o.truth, "aircraft": o.aircraft}}
    watcher = None
    t0 = time.monotonic()
    error = None
    restore_signals = launcher.handle_signals()  # SIGINT / SIGTERM: the orderly stop below
    if cpu_latency is not None:
        cpu_latency.acquire()
        result["cpu_latency_request"] = cpu_latency.status()
        if not cpu_latency.held:
            log(f"[fly] warning: CPU latency request not held: "
                f"{result['cpu_latency_request']['reason']}")
    try:
        # every node starts at once: their start-ups (imports, models, the bank) overlap, and
        # no data flows before its consumers are there, because each node waits for its own
        # subscribers (step 2): the truth for the MMAE node's and the recorder's inputs, which
        # the MMAE node creates only once its outputs reach the recorder; the ground station
        # gets the decisions it missed from their transient-local history
        for name in ("recorder", "ground_station", "mmae", "truth"):
            if name in nodes:
                launcher.start(nodes[name])
        flown = "the ideal truth (the filters' own model)" if o.truth == "ideal" else \
            f"the {o.truth} truth of aircraft {o.aircraft}"
        log(f"[fly] nodes started as {started_as(launcher)}"
            + (f", in namespace {o.namespace}" if o.namespace else ""))
        result["started_as"] = {n: p.how for n, p in launcher.procs.items()}
        log(f"[fly] flight directory {flight} (ROS_DOMAIN_ID={launcher.domain_id}); "
            f"true case {o.fault} level {o.level} on {'+'.join(o.sensors)}, {flown}, "
            f"{n_runs} runs at {o.rtf:g}x")
        watcher = Watcher(launcher.domain_id, o.quiet, namespace=o.namespace)
        if "recorder" in nodes:
            launcher.wait_ready("recorder")
        launcher.wait_ready("ground_station")
        log("[fly] building the filter bank (cached after the first time)...")
        launcher.wait_ready("mmae")
        launcher.wait_ready("truth")
        log("[fly] flying")
        truth = launcher.procs["truth"]
        t_fly = time.monotonic()
        cpu0, own0 = launcher.cpu_snapshot(), launcher.cpu_snapshot(own=True)
        done_at = None
        verdict_seen = False
        while True:
            watcher.spin(0.05)
            launcher.check_interrupt()
            v = watcher.verdict
            if v and v["complete"] and not o.fly_all:
                result["status"] = "verdict complete"
                if o.runs and v["runs_counted"] < o.runs:  # --runs asked for more: say why not
                    log(f"[fly] the verdict is complete after {v['runs_counted']} of the "
                        f"{o.runs} runs: the flight ends here (--ignore-verdict flies them all, "
                        "e.g. a healthy recording for hums calibrate)")
                break
            if v and v["complete"] and o.fly_all and not verdict_seen:
                verdict_seen = True   # a recording: the verdict ends nothing
                log(f"[fly] verdict complete after {v['runs_counted']} runs; flying on "
                    f"(--ignore-verdict: all {n_runs} runs are recorded)")
            if truth.poll() is not None:
                if truth.code != 0:
                    raise_died = NodeDied("truth", truth.code, truth.tail())
                    raise raise_died
                done_at = done_at or time.monotonic()
                flown = truth_runs(flight)
                finals = sum(1 for d in watcher.decisions if d["final"])
                if finals >= flown or (v and v["runs_counted"] >= flown) \
                        or time.monotonic() - done_at > 10:
                    result["status"] = "all runs flown"
                    break
            for name, p in launcher.procs.items():
                if name != "truth" and p.poll() is not None:
                    raise NodeDied(name, p.code, p.tail())
            if time.monotonic() - t0 > o.timeout:
                raise LaunchError(f"flight did not finish within {o.timeout:.0f} s")
        result["flight_s"] = time.monotonic() - t_fly
        cpu1, own1 = launcher.cpu_snapshot(), launcher.cpu_snapshot(own=True)
        # CPU per node while the flight ran, in % of one core (truth: until it finished)
        for n, p in launcher.procs.items():  # a node that already exited: its final rusage
            if n not in cpu1 and p.poll() is not None and p.cpu_s is not None:
                cpu1[n] = p.cpu_s
        result["cpu_percent_during_flight"] = {
            n: 100.0 * (cpu1[n] - cpu0[n]) / result["flight_s"]
            for n in cpu0 if n in cpu1 and cpu0[n] is not None and cpu1[n] is not None}
        # the node's own process alone (its tree above): the MMAE node's severity worker
        # (nodes/severity_worker.py) is the difference
        result["cpu_percent_during_flight_own_process"] = {
            n: 100.0 * (own1[n] - own0[n]) / result["flight_s"]
            for n in own0 if n in own1 and own0[n] is not None and own1[n] is not None}
        stop_in_order(launcher, watcher)
        for name, p in launcher.procs.items():
            if p.code not in (0,):
                raise NodeDied(name, p.code, p.tail())
        if n_design is None and verdict_settings(o)[0] == "n_of_nd":  # --runs: for the report
            n_design, nd = _design(o)
            result["design"] = {"N": n_design, "n_D": nd}
        undecided = undecided_runs(flight, watcher.decisions, watcher.verdict)
        if result["status"] == "all runs flown" and undecided:
            # flown but not decided (e.g. inputs rejected): not a successful flight
            raise LaunchError(f"{undecided} of {truth_runs(flight)} flown runs got no final "
                              "decision from the MMAE node; its rejections are in "
                              f"{flight / 'summaries' / 'mmae.json'}")
    except Interrupted as e:  # Ctrl-C / SIGTERM: the truth stops, the others drain, the bag
        error = e                # is finalized; a second signal kills them (launcher)
        result["status"] = "interrupted"
        result["error"] = str(e)
        log(f"[fly] {e}: stopping the nodes in order (a second signal kills them)")
        stop_in_order(launcher, watcher)
        result["escalated"] = launcher.escalated
    except (LaunchError, NodeDied) as e:
        error = e
        result["status"] = "failed"
        result["error"] = str(e)
        launcher.kill_all()
    finally:
        restore_signals()
        if watcher is not None:
            watcher.spin(0.1)
            result["decisions"] = watcher.decisions
            result["verdict"] = watcher.verdict
            watcher.close()
        launcher.close()
        if cpu_latency is not None:
            cpu_latency.release()
        result["nodes"] = launcher.report()
        result["elapsed_s"] = time.monotonic() - t0
    v = result.get("verdict") or {}
    if result["design"].get("N") is None and v.get("N"):
        # interrupted before the report's design: the N and n_D the ground station flew with
        # (issue 28.13: null in flight.json after SIGINT, though the console printed them)
        result["design"] = {"N": v["N"], "n_D": v.get("n_D")}
    result["topics"] = topic_counts(flight, "recorder" in nodes)
    result["lost_messages"], result["recorded_not_published"] = lost_messages(result["topics"])
    result["degraded_samples"] = degraded = degraded_samples(flight)
    result["severity_trend"] = severity_trend(flight)
    why = degraded_error(degraded, getattr(o, "mute", None))
    if error is None and why:  # the bank ran on part of its channels: said, and exit 3
        result["status"], result["error"] = "degraded", why
    jsonio.write_json_atomic(flight / "flight.json", result)
    if isinstance(error, Interrupted):
        result["exit_code"] = 128 + error.signum  # the shell's convention (130, 143)
    elif error is not None:
        result["exit_code"] = 2 if "not ready" in str(error) else 1
    else:
        result["exit_code"] = 3 if result["status"] == "degraded" else 0
    return result


# issue 28.5c: more than this share of the processed samples incomplete (a stream released
# without, sensor_timeout_s late) or missing (predict-only gaps) is a degraded flight (exit 3)
DEGRADED_FRACTION = 0.01


def degraded_error(degraded: dict | None, mute=None) -> str | None:
    """The error of a degraded flight (more than DEGRADED_FRACTION of its samples incomplete
    or missing), None otherwise or when streams were muted on purpose (--mute)."""
    if not degraded or degraded["fraction"] <= DEGRADED_FRACTION or [m for m in mute or [] if m]:
        return None
    return (f"the bank was degraded: {degraded['incomplete']} of {degraded['processed']} "
            f"samples incomplete and {degraded['missing']} missing "
            f"({100 * degraded['fraction']:.1f} %, limit {100 * DEGRADED_FRACTION:g} %; overload "
            "or a late stream); the verdict stands on them")


def started_as(launcher) -> str:
    """How the nodes were started, for the log: the overlay's installed executables or the
    venv's python -m (launcher.node_command)."""
    hows = {p.how.split(" ", 2)[0] for p in launcher.procs.values()}
    if hows == {"installed"}:
        return (f"the installed executables of the sourced overlay "
                f"({', '.join(p.how.split(' ', 2)[2] for p in launcher.procs.values())})")
    if hows == {"python"}:
        return f"python -m modules of {sys.executable} (no colcon overlay sourced)"
    return "; ".join(f"{n}: {p.how}" for n, p in launcher.procs.items())


def severity_trend(flight: Path) -> dict | None:
    """The ground station's trend lines per fault and its maintenance advisories (docs/method.md
    4.3: its summary's report lines), None without its summary."""
    try:
        s = json.loads((flight / "summaries" / "ground_station.json").read_text())
    except (OSError, ValueError):
        return None
    trend = s.get("trend")
    if trend is None and isinstance(s.get("fleet"), dict):   # a fleet's: per aircraft
        return {ns: {"trend": {f: t["text"] for f, t in (st.get("trend") or {}).items()},
                     "advisories": st.get("advisories", [])} for ns, st in s["fleet"].items()}
    return {"trend": {f: t["text"] for f, t in (trend or {}).items()},
            "advisories": s.get("advisories", [])}


def degraded_samples(flight: Path) -> dict | None:
    """{'processed', 'incomplete', 'missing', 'fraction'} from the MMAE node's summary (None
    without one)."""
    try:
        s = json.loads((flight / "summaries" / "mmae.json").read_text())
    except (OSError, ValueError):
        return None
    rej = s.get("rejected") or {}
    processed = int(s.get("samples_processed") or 0)
    inc, miss = int(rej.get("incomplete_sample", 0)), int(rej.get("missing_sample", 0))
    return {"processed": processed, "incomplete": inc, "missing": miss,
            "fraction": (inc + miss) / processed if processed else 0.0}


def lost_messages(topics: dict) -> tuple[dict, dict]:
    """(lost, extra): per topic, messages the nodes published that the bag lacks (published -
    recorded, never below zero), and messages the bag has that no node of this flight counted
    (another publisher on the domain: hums replay, a test, a second system), with that reason.
    Nothing is dropped on purpose: the recorder records every system topic, and each node waits
    for its last messages to be acknowledged before it exits."""
    lost, extra = {}, {}
    for t, c in topics.items():
        pub, rec = c.get("published"), c.get("recorded")
        if pub is None or rec is None:
            continue
        if pub > rec:
            lost[t] = pub - rec
        elif rec > pub:
            extra[t] = {"count": rec - pub, "why": "published by a process of the domain that "
                        "is not a node of this flight (no summary counts it)"}
    return lost, extra


def stop_in_order(launcher, watcher) -> None:
    """Truth first, then the MMAE node, then the ground station (they drain their queues and
    write their summaries), the recorder last (it finalizes the bag)."""
    if "truth" in launcher.procs:
        launcher.procs["truth"].expected_exit = True
        launcher.stop("truth")
    if watcher is not None:
        watcher.spin(0.3)
    # the MMAE node before the ground station: what it publishes while it stops (the runs'
    # severity estimates still being computed, docs/method.md 4.2) reaches the ground station
    if "mmae" in launcher.procs:
        launcher.stop("mmae")
        if watcher is not None:
            watcher.spin(0.3)
    if "ground_station" in launcher.procs:
        launcher.stop("ground_station")
    if "recorder" in launcher.procs:
        time.sleep(0.3)  # the last diagnostics and verdicts reach the bag
        launcher.stop("recorder")


def undecided_runs(flight: Path, decisions: list, verdict: dict | None = None) -> int:
    """Runs the truth flew that got no final decision. The runs the ground station counted had
    theirs too: in a short flight its verdict can reach the launcher before the last final
    decisions do (two topics, no order between them), and the loop above stops on it."""
    decided = sum(1 for d in decisions if d["final"])
    if verdict:
        decided = max(decided, verdict["runs_counted"])
    return max(0, truth_runs(flight) - decided)


def truth_runs(flight: Path) -> int:
    try:
        return int(json.loads((flight / "summaries" / "truth.json").read_text())["runs"])
    except (OSError, ValueError, KeyError):
        return 0


def topic_counts(flight: Path, recorded: bool) -> dict:
    """topic -> {'published': n, 'recorded': n} from the node summaries and the bag."""
    pub: dict = {}
    for f in sorted((flight / "summaries").glob("*.json")):
        try:
            s = json.loads(f.read_text())
        except ValueError:
            continue
        for t, n in (s.get("published") or {}).items():
            pub[t] = pub.get(t, 0) + int(n)
    rec = {}
    if recorded and (flight / "bag").exists():
        try:
            # a flight in a namespace records /NS/hums/...: counted under the contract names
            # the nodes' summaries use (issue 29.2)
            rec = {system_topics.contract_name(t): n
                   for t, n in bagio.bag_info(flight / "bag").counts.items()}
        except Exception as e:  # noqa: BLE001 - report, the flight result still stands
            rec = {"_error": str(e)}
    out = {}
    for t in sorted(set(pub) | set(rec) - {"_error"}):
        if pub.get(t) or rec.get(t):  # topics of sensors not flown stay out
            out[t] = {"published": pub.get(t), "recorded": rec.get(t)}
    return out


def print_result(r: dict, out=sys.stdout) -> None:
    v = r.get("verdict") or {}
    print("", file=out)
    if r["exit_code"]:
        print(f"FLIGHT {'DEGRADED' if r.get('status') == 'degraded' else 'FAILED'}: "
              f"{r.get('error')}", file=out)
    if v and v.get("verdict_mode") not in (None, "", "n_of_nd"):
        print(f"VERDICT: {v['text']}", file=out)
        print(f"verdict: {v['verdict_mode']} test on each run's evidence (E19, E20), alpha="
              f"{v['alpha']:g}, beta={v['beta']:g}, design {v.get('calibration')}", file=out)
    elif v:
        print(f"VERDICT: {v['decision'].upper()} - {v['detections']} of {v['runs_counted']} runs "
              f"detected damage (N={v['N']}, n_D={v['n_D']}; design P_FA={v['design_P_FA']:.3g}, "
              f"P_D={v['design_P_D']:.3g})"
              + (f"; last run identified {v['last_identified']}" if v.get("last_identified")
                 else ""), file=out)
        print(f"design figures: single-run p_FA={v['single_run_p_fa']:.3g}, "
              f"p_D={v['single_run_p_d']:.3g} from {v.get('calibration') or 'the --p-fa / --p-d options'}",
              file=out)
    tr = r.get("severity_trend") or {}   # one aircraft's (a fleet's is per namespace)
    for text in tr.get("advisories", []):
        print(f"MAINTENANCE ADVISORY: {text}", file=out)
    for text in (tr.get("trend") or {}).values():   # docs/method.md 4.3
        if text not in tr.get("advisories", []):
            print(f"severity trend: {text}", file=out)
    t = r.get("truth") or {}
    if t.get("fidelity", "ideal") != "ideal":
        print(f"truth: {t['fidelity']}, aircraft {t['aircraft']} (not the filters' model)", file=out)
    bank = [x for x, on in (("known inputs: the tacho-measured rotor speed (E16)",
                             r.get("bank_known_inputs", "none") != "none"),
                            ("gust shaping states: Dryden (E18)",
                             r.get("bank_gust_model", "none") != "none"),
                            (f"warm start from {r.get('bank_warm_start_revs')} revolutions of "
                             "tacho (E30)", bool(r.get("bank_warm_start_revs"))),
                            (f"evidence decision at design p_FA {r.get('bank_design_p_fa')} (E31)",
                             r.get("bank_decision", "argmax") == "evidence")) if on]
    if r.get("bank_calibration") or bank:
        print("bank: " + "; ".join(([f"calibrated baseline {r['bank_calibration']}"]
                                    if r.get("bank_calibration") else []) + bank), file=out)
    if r.get("bag"):
        print(f"bag: {r['bag']}", file=out)
    lost = r.get("lost_messages") or {}
    print("lost messages: " + (", ".join(f"{t}: {n}" for t, n in lost.items()) if lost
                               else "none"), file=out)
    d = r.get("degraded_samples")
    if d and (d["incomplete"] or d["missing"]):
        print(f"degraded samples: {d['incomplete']} of {d['processed']} incomplete, "
              f"{d['missing']} missing ({100 * d['fraction']:.1f} %)"
              + (" DEGRADED" if r.get("status") == "degraded" else ""), file=out)
    for t, e in (r.get("recorded_not_published") or {}).items():
        print(f"recorded but not published by this flight: {t}: {e['count']} ({e['why']})",
              file=out)


def main(argv=None) -> int:
    p = HumsParser(prog="hums_flight.py", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    o = p.parse_args(argv)
    quiet_log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if o.json else print
    if o.json:
        o.quiet = True
    try:
        r = fly(o, log=quiet_log)
    except LaunchError as e:
        print(f"hums fly: {e}", file=sys.stderr)
        return 2
    if o.json:
        print(json.dumps(r, indent=1, default=str))
    else:
        print_result(r)
    if r["exit_code"]:
        print(f"hums fly: {r.get('error')}", file=sys.stderr)
    return r["exit_code"]


if __name__ == "__main__":
    sys.exit(main())
