"""Ground-station node: final single-run decisions -> the N-of-n_D verdict (E12, E13).

Subscribes to /hums/mmae/decision (transient-local, so a restarted ground station receives the
recent history again) and counts every decision with final=True once, in an embedded SQLite
store (hums_mmae.nodes.ground_station_store): a restart resumes the count without losing or double-counting a
run. N and n_D are designed from single-run p_FA / p_D (a Monte-Carlo calibration file for the
active sensor set and noise, or the parameters) for the required P_FA / P_D, or given directly.
Publishes /hums/ground_station/verdict (hums_interfaces/GroundStationVerdict, transient-local)
after every counted run and at start-up, and 'hums_ground_station: verdict' on /diagnostics
(OK while pending or no damage, ERROR when damage is declared).
A final decision flagged by the MMAE node as having no baseline for its run's flight regime
(identified_index -1, identified_name 'no_baseline_for_regime': docs/method.md 4.1) was not made:
it is neither stored nor counted, only counted apart ('no baseline for regime', WARN).
Verdict modes (parameter verdict_mode; docs/method.md 6.1-6.3, issue 30): ``n_of_nd`` is the
above. ``sequential`` (the default) and ``identity`` read /hums/mmae/run_evidence instead (each
run's summed log-likelihood ratios against the baseline, E19, and its identified model), keep it
in the store's evidence table (same no-double-counting rule) and decide with a verdict design
(design_file, `hums study sequential`): Wald's test per fault on the learnt per-run densities
(E20), or an N-of-n_D count per fault. The verdict names the fault, the runs used, the error
rates and what the N-of-n_D test would have needed at the same rates.
Parameters: ``PARAMS`` / config/ground_station.params.yaml; the old names calibration_file /
calibration_fault are an error naming design_file / design_fault.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

from rclpy.node import Node

from hums_interfaces.msg import GroundStationVerdict, RevolutionDecision, RunEvidence
from hums_mmae.core.innovation_average import NO_INNOVATION_AVERAGE
from hums_mmae.core.regimes import NO_BASELINE
from hums_mmae.nodes import ground_station_store
from hums_mmae.nodes.ground_station_params import NODE_NAME, PARAMS, check_renamed  # noqa: F401
from hums_runtime import diagnostics, discovery, environment, fastlog, jsonio, node_main, parameters, system_topics
from hums_runtime.naming import status_prefix
from hums_runtime.sim_time import periodic
from hums_sensors import messages as sm


def verdict_design_from_params(p):
    """The verdict design of the sequential / identity modes (core/sequential.py)."""
    from hums_mmae.core.errors import ParameterError as CoreParameterError
    from hums_mmae.core.sequential import VerdictDesign

    if not p["design_file"]:
        raise parameters.ParameterError(
            f"verdict_mode {p['verdict_mode']!r} needs a verdict design: parameter 'design_file' "
            "(hums study sequential writes design_<bank>.json), or verdict_mode 'n_of_nd'")
    try:
        d = VerdictDesign.load(p["design_file"])
    except CoreParameterError as e:
        raise parameters.ParameterError(f"parameter 'design_file': {e}") from None
    if d.revs_per_run != p["revs_per_run"]:
        raise parameters.ParameterError(
            f"parameter 'design_file': {p['design_file']} was learnt on {d.revs_per_run}-"
            f"revolution runs, the runs decided are of {p['revs_per_run']} (parameter "
            "'revs_per_run')")
    return d


def store_design_for(p, vdesign, test) -> ground_station_store.Design:
    """The store's experiment row of a sequential / identity verdict: N the run budget, the
    error rates as P_FA = alpha, P_D = 1 - beta, the source naming mode and file."""
    n = p["max_runs"] if p["verdict_mode"] == "sequential" else (test.n_required or 1)
    return ground_station_store.Design(
        int(n), 0, vdesign.rate("baseline"), min(vdesign.rate(f) for f in vdesign.faults),
        p["alpha"], 1.0 - p["beta"], f"{p['verdict_mode']}: {p['design_file']}", p["alpha"],
        1.0 - p["beta"], True)


def design_from_params(p) -> ground_station_store.Design:
    if p["design_file"]:
        try:
            revs = ground_station_store.calibration_run_revs(p["design_file"])
        except ValueError as e:
            raise parameters.ParameterError(f"parameter 'design_file': {e}") from None
        if revs != p["revs_per_run"]:   # p_FA / p_D of one run length do not size another's test
            raise parameters.ParameterError(
                f"parameter 'design_file': {p['design_file']} has the single-run p_FA / "
                f"p_D of {revs}-revolution runs, the decisions counted are of "
                f"{p['revs_per_run']}-revolution runs (parameter 'revs_per_run')")
        try:
            p_fa, p_d, source = ground_station_store.read_calibration(p["design_file"],
                                                                      p["design_fault"])
        except ValueError as e:
            raise parameters.ParameterError(f"parameter 'design_file': {e}") from None
    else:
        p_fa, p_d, source = p["p_fa"], p["p_d"], "parameters"
    if (p["n_runs"] > 0) != (p["n_detect"] > 0):
        raise parameters.ParameterError("parameters 'n_runs' and 'n_detect' must be given together "
                                "(both > 0) or not at all")
    try:
        return ground_station_store.make_design(p_fa, p_d, p["target_p_fa"], p["target_p_d"], p["n_runs"],
                                    p["n_detect"], source, p["stop_early"])
    except ValueError as e:
        raise parameters.ParameterError(f"ground-station design: {e}") from None


def np_array(x):
    import numpy as np

    return np.asarray(x, dtype=float)


def is_final_of_run(revolution: int, revs_per_run: int) -> bool:
    """The verdict of a single run is the decision of its last revolution (0-based
    revs_per_run - 1; docs/method.md section 4)."""
    return int(revolution) == int(revs_per_run) - 1


def default_db() -> Path:
    return environment.data_dir() / "ground_station.sqlite"


class GroundStationNode(Node):
    node_name = NODE_NAME

    def __init__(self, shutdown=None, executor=None):
        super().__init__(NODE_NAME)
        self._stop = shutdown.requested.is_set if shutdown is not None else None
        check_renamed(getattr(self, "_parameter_overrides", {}) or {})
        p = self.p = parameters.declare_params(self, PARAMS)
        self.mode = p["verdict_mode"]
        self.vdesign = self.seq_proto = None
        if self.mode == "n_of_nd":
            design = design_from_params(p)
        else:
            from hums_mmae.core import sequential

            self.vdesign = verdict_design_from_params(p)
            self.seq_proto = sequential.make_test(self.vdesign, self.mode, p["alpha"], p["beta"],
                                                  p["max_runs"])
            nd = sequential.CountTest(self.vdesign, "n_of_nd", p["alpha"], p["beta"])
            self.n_of_nd_needs = nd.tests["damage"]   # (N, n_D, P_FA, P_D) or None
            design = store_design_for(p, self.vdesign, self.seq_proto)
        from hums_mmae.nodes import ground_station_pg

        self.store_cls = ground_station_pg.PostgresStore if ground_station_pg.is_url(p["db_path"]) \
            else ground_station_store.GroundStationStore   # a fleet server, or embedded SQLite
        self.design = design
        fleet = [ns for ns in p["fleet"] if ns]
        if fleet and p["aircraft"]:
            raise parameters.ParameterError(
                "parameters 'fleet' and 'aircraft': a fleet's runs are keyed by each aircraft's "
                "namespace; leave 'aircraft' empty")
        self.diag = diagnostics.Diagnostics(self, status_prefix(self),
                                            hardware_id="hums_ground_station",
                                            period_s=p["diagnostics_period_s"], stale_after_s=1e9)
        # one station per aircraft (issue 29.3): [''] = this node's own namespace
        self.stations = []
        try:
            for ns in fleet or [""]:
                self.stations.append(AircraftStation(self, ns))
        except BaseException:
            for s in self.stations:
                s.store.close()
            raise

    def ready(self) -> None:
        """After the constructor, with the node in node_main's executor (its parameters served,
        its periodic /diagnostics held until this returns: a status published before the
        recorder matched would be published and never recorded): the verdict's subscribers,
        then the subscriptions, the first verdict and the node's statuses."""
        p = self.p
        n = p["min_subscribers"]
        try:
            if n > 0:
                self.get_logger().info(f"waiting for {n} subscribers of the verdict")
            if n > 0 and not discovery.wait_for_matched(
                    self, self.executor,
                    [*((s.pub, n) for s in self.stations), (self.diag.pub, n)],
                    p["discovery_timeout_s"], "verdict subscribers", stop=self._stop):
                raise RuntimeError(f"discovery: the verdict topic did not reach "
                                   f"{p['min_subscribers']} subscribers within "
                                   f"{p['discovery_timeout_s']} s")
        except BaseException:  # stopped or failed before the start: finish() will not run
            for s in self.stations:
                s.store.close()
            raise
        self.log = fastlog.FastLog(self)  # per run, while data flows (see ros_common)
        for s in self.stations:
            s.start()
        periodic(self, p["diagnostics_period_s"], self._status)  # the node's clock (issue 29.3)
        print(f"HUMS_READY {NODE_NAME}", flush=True)

    def _status(self):
        for s in self.stations:
            s._status()

    def finish(self):
        for s in self.stations:
            s._status(s.verdict())
        self.diag.publish_final([s.pub for s in self.stations])
        stations = [s.summary() for s in self.stations]
        published = {k: n for st in stations for k, n in st.pop("published").items()}
        published[system_topics.DIAG_TOPIC] = self.diag.published
        if len(self.stations) == 1 and not self.stations[0].namespace:
            summary = {"node": NODE_NAME, **stations[0], "published": published}
        else:  # a fleet: one entry per aircraft, keyed by its namespace
            summary = {"node": NODE_NAME, "verdict_mode": self.mode,
                       "fleet": {st["namespace"]: st for st in stations}, "published": published,
                       "db": stations[0]["db"], "experiment": self.p["experiment"],
                       "store_schema_version": ground_station_store.SCHEMA_VERSION}
        if self.p["summary_path"]:
            jsonio.write_json_atomic(self.p["summary_path"], summary)
        for s in self.stations:
            s.store.close()
        time.sleep(0.1)


class _TaggedLog:
    """A FastLog whose lines name the aircraft (a fleet's ground station logs for several)."""

    def __init__(self, log, tag: str):
        self._log, self._tag = log, tag

    def info(self, message: str) -> None:
        self._log.info(f"{self._tag}: {message}")

    def warning(self, message: str) -> None:
        self._log.warning(f"{self._tag}: {message}")


class AircraftStation:
    """One aircraft's verdict (issue 29.3): its runs under its own key in the store, its final
    decisions or run evidence subscribed from its namespace, its verdict published there and
    its own 'verdict' status on /diagnostics. The ground station has one per entry of its
    'fleet' parameter, or one for its own namespace; nothing of one aircraft reaches another's
    count (each has its own subscription, store key and test)."""

    def __init__(self, node, namespace: str = ""):
        p = self.p = node.p
        self.node, self.namespace = node, namespace
        self.mode, self.vdesign, self.seq_proto = node.mode, node.vdesign, node.seq_proto
        self.n_of_nd_needs = getattr(node, "n_of_nd_needs", None)
        self.diag = node.diag
        if namespace:  # a fleet's aircraft: absolute names under its namespace
            ns = system_topics.namespace_of(namespace)
            self.namespace = ns
            self.aircraft = ns.strip("/").replace("/", ".")
            self.topic = lambda t: system_topics.in_namespace(t, ns)
            self.verdict_key = self.topic(system_topics.VERDICT_TOPIC)
            self.status_name = f"verdict {ns}"
        else:  # the aircraft of the node's namespace: relative names, as every node has them
            self.aircraft = p["aircraft"] or node.get_namespace().strip("/").replace("/", ".")
            self.topic = system_topics.ros_name
            self.verdict_key = system_topics.VERDICT_TOPIC
            self.status_name = "verdict"
        try:
            self.store = node.store_cls(
                p["db_path"] or default_db(), p["experiment"], node.design,
                new_store=p["new_store"], aircraft=self.aircraft)
        except ground_station_store.StoreError as e:  # exit 2, one line naming the file
            raise parameters.ParameterError(f"parameter 'db_path': {e}") from None
        self.counts = {"final decisions [count]": 0, "counted [count]": 0,
                       "duplicates ignored [count]": 0, "after completion [count]": 0,
                       "malformed [count]": 0, "other run length [count]": 0,
                       "no baseline for regime [count]": 0, "evidence [count]": 0,
                       "partial evidence [count]": 0,
                       "not decided, incomplete innovation average [count]": 0}
        self.published = {self.verdict_key: 0}
        self.pub = node.create_publisher(GroundStationVerdict,
                                         self.topic(system_topics.VERDICT_TOPIC),
                                         system_topics.qos("verdict"))
        self._init_trend()

    @property
    def log(self):
        return _TaggedLog(self.node.log, self.namespace) if self.namespace else self.node.log

    def start(self) -> None:
        """Subscribe (after the verdict's subscribers are there) and publish the verdict."""
        node, p = self.node, self.p
        if self.mode == "n_of_nd":
            self.sub = node.create_subscription(
                RevolutionDecision, self.topic(system_topics.DECISION_TOPIC), self._on_decision,
                system_topics.qos("latched"))
        else:   # the onsets first: a run's onset is published before its evidence
            from hums_interfaces.msg import OnsetEstimate

            self.onset_sub = node.create_subscription(
                OnsetEstimate, self.topic(system_topics.ONSET_TOPIC), self._on_onset,
                system_topics.qos("latched"))
            self.sub = node.create_subscription(
                RunEvidence, self.topic(system_topics.EVIDENCE_TOPIC), self._on_evidence,
                system_topics.qos("latched"))
        v = self.store.verdict()
        d = self.store.design
        who = f"aircraft {self.namespace}, " if self.namespace else ""
        if self.mode == "n_of_nd":
            node.get_logger().info(
                f"{who}experiment {p['experiment']!r}: N={d.n_required}, n_D={d.n_threshold} "
                f"(P_FA={d.design_p_fa:.4g}, P_D={d.design_p_d:.4g} from p_fa={d.p_fa:.4g}, "
                f"p_d={d.p_d:.4g}, {d.source}); "
                + (f"resumed with {v.runs_counted} runs, {v.detections} detections"
                   if self.store.resumed else "new")
                + f"; store {self.store.path} (experiment id {self.store.experiment_id})")
        else:
            v = self.seq_verdict()
            t = self.seq_proto   # the sequential test's thresholds: Wald's (E20) or E34's
            limits = (f", name a fault at {t.upper:.2f}, healthy at {t.lower:.2f} "
                      f"({t.threshold_method})" if self.mode == "sequential" else "")
            node.get_logger().info(
                f"{who}experiment {p['experiment']!r}: {self.mode} verdict, alpha={p['alpha']:g}, "
                f"beta={p['beta']:g}{limits}, faults {self.vdesign.faults} (design "
                f"{p['design_file']}); a run counts when its evidence sums "
                + (f"all {self.vdesign.samples_per_run} samples of a design run"
                   if self.vdesign.samples_per_run else "all its samples (the design does not "
                   "keep its samples per revolution)") + "; "
                + (f"resumed with {v['runs_counted']} runs" if self.store.resumed else "new")
                + f"; store {self.store.path} (experiment id {self.store.experiment_id})")
        self._publish(v)
        self._start_trend()

    def verdict(self):
        return self.store.verdict() if self.mode == "n_of_nd" else self.seq_verdict()

    def summary(self) -> dict:
        v = self.verdict()
        return {"namespace": self.namespace,
                "verdict": v.as_dict() if self.mode == "n_of_nd" else v,
                "verdict_mode": self.mode, "evidence": self.store.evidence(),
                "counts": dict(self.counts), "published": dict(self.published),
                "runs": self.store.runs(),
                "db": str(self.store.path), "experiment": self.p["experiment"],
                "aircraft": self.aircraft,
                "experiment_id": self.store.experiment_id, "store_id": self.store.store_id,
                "store_schema_version": ground_station_store.SCHEMA_VERSION,
                **self._trend_summary()}

    # ------------------------------------------------------------ severity trend (issue 31)
    def _init_trend(self) -> None:
        """The fault limits and trend settings (parameters), the advisory's publisher."""
        from hums_interfaces.msg import MaintenanceAdvisory
        from hums_mmae.nodes import ground_station_trend as gt

        self.limits = gt.limits_from_params(self.p)
        self.trend_settings = gt.settings_from_params(self.p)
        self.trend: dict = {}          # fault -> (flights, states), ground_station_trend.track
        self.advised: dict = {}        # fault -> (flights, hours) of the advisory last published
        self.trend_counts = {"severity estimates [count]": 0, "severity stored [count]": 0,
                             "severity duplicates [count]": 0,
                             "severity not estimated [count]": 0,
                             "severity malformed [count]": 0,
                             "severity of another aircraft [count]": 0,
                             "trend not computed [count]": 0}
        self.trend_errors: dict = {}   # fault -> why its trend could not be computed (latest)
        self.advisory_key = self.topic(system_topics.ADVISORY_TOPIC) if self.namespace \
            else system_topics.ADVISORY_TOPIC
        self.published[self.advisory_key] = 0
        self.adv_pub = self.node.create_publisher(
            MaintenanceAdvisory, self.topic(system_topics.ADVISORY_TOPIC),
            system_topics.qos("verdict"))

    def _start_trend(self) -> None:
        """Subscribe to the runs' severity estimates; the stored flights' trends (a restart
        publishes the advisories already raised again)."""
        from hums_interfaces.msg import SeverityEstimate

        self.sev_sub = self.node.create_subscription(
            SeverityEstimate, self.topic(system_topics.SEVERITY_TOPIC), self._on_severity,
            system_topics.qos("latched"))
        self._update_trend(None)

    def _on_severity(self, msg) -> None:
        """One run's severity estimate of one fault -> the store -> that fault's trend."""
        from hums_mmae.nodes.ground_station_store import SeverityRow

        c = self.trend_counts
        c["severity estimates [count]"] += 1
        if msg.flagged:
            c["severity not estimated [count]"] += 1
            return
        if msg.aircraft and self.aircraft and msg.aircraft != self.aircraft:
            c["severity of another aircraft [count]"] += 1
            self.log.warning(f"severity of aircraft {msg.aircraft!r} on {self.aircraft!r}'s "
                             "topic ignored")
            return
        try:
            grid = tuple(float(x) for x in msg.grid_changes)
            profile = tuple(float(x) for x in msg.log_likelihood_profile)
            hours = float(msg.flight_hours)
            ok = (msg.fault in self.limits and len(grid) >= 3 and len(grid) == len(profile)
                  and grid[0] == 0.0 and all(b > a for a, b in zip(grid, grid[1:]))
                  and all(math.isfinite(x) for x in profile)
                  and math.isfinite(msg.change) and math.isfinite(msg.change_sd)
                  and math.isfinite(msg.flight_elapsed_s) and not hours < 0)
        except Exception:  # noqa: BLE001
            ok = False
        if not ok:
            c["severity malformed [count]"] += 1
            self.log.warning(f"malformed severity estimate of run {msg.run} ignored")
            return
        row = SeverityRow(sm.time_to_ns(msg.header.stamp), int(msg.run), str(msg.fault),
                          str(msg.flight_id), hours if math.isfinite(hours) else None,
                          float(msg.flight_elapsed_s), bool(msg.identified), float(msg.change),
                          float(msg.change_sd), grid, profile, int(msg.first_sample),
                          int(msg.samples_used))
        if not self.store.add_severity(row):
            c["severity duplicates [count]"] += 1
            return
        c["severity stored [count]"] += 1
        self._update_trend(msg.fault)

    def _update_trend(self, fault) -> None:
        """The trend of ``fault`` (None: every stored fault) from the store (restart-safe, the
        same every time); an advisory published when raised and after every later flight."""
        from hums_mmae.nodes import ground_station_trend as gt

        rows = self.store.severity()
        for name in sorted({r.fault for r in rows} if fault is None else {fault}):
            # one fault at a time: a fault whose trend the core refuses (a profile it cannot
            # read, a setting it rejects) is reported on /diagnostics and in the summary, its
            # rows kept in the store, and the other faults' trends and the verdicts go on
            try:
                self.trend.update(gt.track([r for r in rows if r.fault == name], self.limits,
                                           self.trend_settings))
                self.trend_errors.pop(name, None)
            except (ValueError, ArithmeticError) as e:   # ParameterError, LinAlgError too
                self.trend_counts["trend not computed [count]"] += 1
                self.trend_errors[name] = f"{type(e).__name__}: {e}"
                self.log.warning(f"trend of {name} not computed: {e}")
        for name in ([fault] if fault is not None else list(self.trend)):
            if name not in self.trend:
                continue
            flights, states = self.trend[name]
            last = states[-1]
            key = (last.flights, last.hours)
            if gt.advisory_raised(flights, states) and self.advised.get(name) != key:
                self._publish_advisory(last, flights[-1].last_stamp_ns)
                self.advised[name] = key
        self._trend_status()

    def _publish_advisory(self, state, stamp_ns: int) -> None:
        from hums_interfaces.msg import MaintenanceAdvisory
        from hums_mmae.nodes import ground_station_trend as gt

        m = MaintenanceAdvisory()
        sm.ns_to_time(stamp_ns, m.header.stamp)
        m.header.frame_id = "ground_station"
        m.aircraft = self.aircraft
        for k, v in gt.advisory_fields(state).items():
            setattr(m, k, v)
        self.adv_pub.publish(m)
        self.published[self.advisory_key] += 1
        self.log.warning(f"MAINTENANCE ADVISORY: {m.text}")

    def _trend_lines(self) -> dict:
        """fault -> the report's line of its latest trend state (E24-E26)."""
        return {f: states[-1].text() for f, (_, states) in sorted(self.trend.items())}

    def _trend_status(self) -> None:
        from hums_mmae.nodes import ground_station_trend as gt

        raised = [f for f, (fl, st) in sorted(self.trend.items()) if gt.advisory_raised(fl, st)]
        lines = self._trend_lines()
        if raised:
            level, text = diagnostics.WARN, "advisory: " + "; ".join(lines[f] for f in raised)
        else:
            level = diagnostics.OK
            text = ("no advisory; " + "; ".join(lines.values())) if lines else \
                "no severity estimates yet"
        if self.trend_errors:
            level = diagnostics.ERROR
            text = "trend not computed: " + "; ".join(
                f"{f}: {why}" for f, why in sorted(self.trend_errors.items())) + "; " + text
        vals = {**self.trend_counts, "faults tracked [count]": len(self.trend),
                "advisories [count]": len(raised)}
        name = "trend" if not self.namespace else f"trend {self.namespace}"
        self.diag.set(name, level, text, vals)

    def _trend_summary(self) -> dict:
        """The summary's trend: per fault its flights and latest state, the advisories' lines
        (the report's), and the counts."""
        from hums_mmae.nodes import ground_station_trend as gt

        out = {}
        for f, (flights, states) in sorted(self.trend.items()):
            out[f] = {"flights": [{"flight_id": fl.flight_id, "hours": fl.hours,
                                   "runs": fl.runs, "identified_runs": fl.identified_runs,
                                   **fl.estimate.to_dict()} for fl in flights],
                      "state": states[-1].to_dict(), "text": states[-1].text(),
                      "advisory": gt.advisory_raised(flights, states)}
        return {"trend": out, "trend_counts": dict(self.trend_counts),
                "trend_errors": dict(self.trend_errors),
                "advisories": [v["text"] for v in out.values() if v["advisory"]],
                "limits": {f: {"change": c, "value": gt_physical(f, c)}
                           for f, c in self.limits.items()}}

    def _without_baseline(self, msg) -> bool:
        """A run the MMAE node had no baseline for (its flight regime, docs/method.md 4.1), or
        whose E37 average missed a phase for a missing channel (core/innovation_average.py):
        no decision was made, so it is neither a detection nor a healthy run of any verdict;
        counted apart (WARN), never stored."""
        if msg.identified_index == -1 and msg.identified_name == NO_BASELINE:
            self.counts["no baseline for regime [count]"] += 1
            self.log.warning(f"run {msg.run}: no baseline for its flight regime, not counted")
            return True
        if msg.identified_index == -1 and msg.identified_name == NO_INNOVATION_AVERAGE:
            self.counts["not decided, incomplete innovation average [count]"] += 1
            self.log.warning(f"run {msg.run}: not decided by the MMAE node (E37's average "
                             "missed a phase for a missing channel), not counted")
            return True
        return False

    def _on_decision(self, msg):
        if not msg.final:
            return
        self.counts["final decisions [count]"] += 1
        if self._without_baseline(msg):
            return
        try:
            names = list(msg.hypothesis_names)
            ok = (0 <= msg.identified_index < len(names)
                  and len(msg.fitness) == len(names)
                  and names[msg.identified_index] == msg.identified_name)
        except Exception:  # noqa: BLE001
            ok = False
        if not ok:
            self.counts["malformed [count]"] += 1
            self.log.warning(f"malformed final decision of run {msg.run} ignored")
            return
        if not is_final_of_run(msg.revolution, self.p["revs_per_run"]):
            self.counts["other run length [count]"] += 1
            self.log.warning(f"final decision of run {msg.run} at revolution {msg.revolution + 1}: "
                             f"not a {self.p['revs_per_run']}-revolution run (parameter "
                             "'revs_per_run'), ignored")
            return
        was_complete = self.store.verdict().complete
        new, counted = self.store.add_run(sm.time_to_ns(msg.header.stamp), msg.run,
                                          msg.identified_index, msg.identified_name,
                                          msg.detected, msg.fitness)
        if not new:
            self.counts["duplicates ignored [count]"] += 1
            return
        if not counted:
            self.counts["after completion [count]"] += 1
            return
        self.counts["counted [count]"] += 1
        v = self.store.verdict()
        self._publish(v)
        self.log.info(
            f"run {msg.run}: {msg.identified_name} ({'detected' if msg.detected else 'no damage'})"
            f" -> {v.runs_counted}/{v.design.n_required} runs, {v.detections} detections "
            f"(n_D={v.design.n_threshold}): {v.decision_name}"
            + (" COMPLETE" if v.complete and not was_complete else ""))

    def _on_evidence(self, msg):
        """sequential / identity: one run's evidence (E19) -> the store -> the verdict (E20)."""
        self.counts["evidence [count]"] += 1
        if self._without_baseline(msg):
            return
        try:
            names = list(msg.hypothesis_names)
            ratios = [float(x) for x in msg.log_likelihood_ratios]
            ok = (names == list(self.vdesign.names) and len(ratios) == len(names)
                  and all(math.isfinite(x) for x in ratios)
                  and 0 <= msg.identified_index < len(names)
                  and names[msg.identified_index] == msg.identified_name)
        except Exception:  # noqa: BLE001
            ok = False
        if not ok:
            self.counts["malformed [count]"] += 1
            self.log.warning(f"malformed (or another bank's) evidence of run {msg.run} ignored")
            return
        from hums_mmae.core.sequential import run_coverage

        before = self.seq_verdict()
        if not self.store.add_evidence(sm.time_to_ns(msg.header.stamp), msg.run,
                                       msg.identified_index, msg.identified_name, ratios,
                                       msg.samples_used, msg.samples_rejected):
            self.counts["duplicates ignored [count]"] += 1
            return
        # kept in the store, counted only when it covers a design run (docs/method.md 6.2)
        cover = run_coverage(self.vdesign, msg.samples_used, msg.samples_rejected)
        if not cover.counted:
            self.counts["partial evidence [count]"] += 1
            self.log.warning(cover.text(msg.run))
        if before["complete"]:
            v = self.seq_verdict()
            if v["text"] == before["text"]:   # a fault's onset may reopen it (issue 32)
                self.counts["after completion [count]"] += 1
                return
        if cover.counted:
            self.counts["counted [count]"] += 1
        v = self.seq_verdict()
        self._publish(v)
        self.log.info(f"run {msg.run}: {msg.identified_name} -> {v['text']}")

    def _on_onset(self, msg):
        """sequential / identity: a run's fault onset (issue 32; OnsetEstimate, final) -> the
        store; the verdict again when it changes it (the onset may come after its run's
        evidence: the verdict is replayed from the store, so the order does not matter)."""
        if not msg.final:   # the alarm as it happened: the run's final one carries the evidence
            return
        self.counts["onsets [count]"] = self.counts.get("onsets [count]", 0) + 1
        try:
            ratios = [float(x) for x in msg.log_likelihood_ratios]
            ok = (list(msg.hypothesis_names) == list(self.vdesign.names)
                  and len(ratios) == len(self.vdesign.names)
                  and all(math.isfinite(x) for x in ratios)
                  and msg.hypothesis in self.vdesign.faults)
        except Exception:  # noqa: BLE001
            ok = False
        if not ok:
            self.counts["malformed [count]"] += 1
            self.log.warning(f"malformed (or another bank's) onset of run {msg.run} ignored")
            return
        before = self.seq_verdict()
        if not self.store.add_onset(sm.time_to_ns(msg.header.stamp), msg.run, msg.hypothesis,
                                    msg.onset_revolution, sm.time_to_ns(msg.onset_stamp),
                                    msg.alarm_revolution, ratios, msg.samples_used):
            return
        self.log.info(f"run {msg.run}: onset of {msg.hypothesis} at revolution "
                      f"{msg.onset_revolution + 1}")
        v = self.seq_verdict()
        if v["text"] != before["text"]:
            self._publish(v)

    def seq_verdict(self) -> dict:
        """The sequential / identity verdict of the stored evidence, replayed in flight order
        through a fresh test (restart-safe, the same every time)."""
        from hums_mmae.core import sequential

        p = self.p
        rows = self.store.evidence()

        def fresh_test():
            if self.mode == "identity":
                return sequential.CountTest(self.vdesign, "identity", p["alpha"], p["beta"],
                                            self.seq_proto.tests)
            return sequential.make_test(self.vdesign, self.mode, p["alpha"], p["beta"],
                                        p["max_runs"])
        test = fresh_test()
        s = test.state()
        named = 0
        last = ("", 0)
        # issue 32: a fault's onset (a run with an alarm after one without) starts the test
        # again at its run, with that run's evidence from the onset on (the damaged part):
        # the healthy runs before it, and the run's own healthy revolutions, are not the
        # fault's; a verdict that already named a fault stands
        onsets, onset_from, alarmed = self.store.onsets(), None, False
        not_counted, last_counted = [], True
        for stamp, run, idx, name, ratios, used, rejected in rows:
            # a run whose evidence misses samples of a design run is kept, never counted
            # (docs/method.md 6.2); rows stored without the counts count as they did
            cover = None if used is None else \
                sequential.run_coverage(self.vdesign, used, rejected or 0)
            last_counted = cover is None or cover.counted
            if not last_counted:
                not_counted.append({"run": run, "stamp_ns": stamp, "samples_used": used,
                                    "samples_expected": cover.samples_expected,
                                    "text": cover.text(run)})
            onset = onsets.get((stamp, run))
            new_fault = (onset is not None and not alarmed
                         and onset.hypothesis in self.vdesign.faults)
            alarmed = onset is not None
            if new_fault and not (s.complete and s.outcome in self.vdesign.faults):
                test, onset_from = fresh_test(), onset
                s = test.state()
                if len(onset.log_likelihood_ratios) == len(ratios):
                    ratios = list(onset.log_likelihood_ratios)
            if s.complete or not last_counted:
                continue
            s = test.update(np_array(ratios), idx)
            named += int(idx != 0)
            last = (name, stamp)
        fault = s.outcome if s.outcome in self.vdesign.faults else ""
        decision = (ground_station_store.DAMAGE if fault else ground_station_store.NO_DAMAGE
                    if s.outcome == sequential.HEALTHY else ground_station_store.PENDING)
        name = {sequential.HEALTHY: "no_damage", sequential.UNDECIDED: "undecided",
                sequential.CONTINUE: "pending"}.get(s.outcome, "damage")
        nd = self.n_of_nd_needs
        rates = f"alpha={p['alpha']:g}, beta={p['beta']:g}"
        runs = f"{s.runs} run{'' if s.runs == 1 else 's'}"
        would = (f"N-of-n_D at the same rates would need N={nd[0]} runs (n_D={nd[1]})"
                 if nd else "N-of-n_D cannot reach these rates (single-run p_D <= p_FA)")
        if fault:
            text = f"{fault.upper()} after {runs} ({self.mode} test, {rates}); {would}"
        elif s.outcome == sequential.HEALTHY:
            text = f"HEALTHY after {runs} ({self.mode} test, {rates}); {would}"
        elif s.outcome == sequential.UNDECIDED:
            text = f"UNDECIDED after {runs} ({self.mode} test, {rates}): no fault named"
        else:
            text = f"pending after {runs} ({self.mode} test, {rates})"
        if not_counted:   # how many runs were flown, how many counted, and why not
            shown = ", ".join(f"run {r['run']} {r['samples_used']} of {r['samples_expected']}"
                              for r in not_counted[:3]) + (", ..." if len(not_counted) > 3
                                                           else "")
            text += (f"; {len(rows)} run{'' if len(rows) == 1 else 's'} flown, "
                     f"{len(rows) - len(not_counted)} counted (not counted, evidence over "
                     f"fewer samples than a design run: {shown})")
        if onset_from is not None:
            text += (f"; counted from the onset of {onset_from.hypothesis} in run "
                     f"{onset_from.run}, revolution {onset_from.onset_revolution + 1}")
        return {"mode": self.mode, "decision": decision, "decision_name": name,
                "complete": s.complete, "fault": fault, "runs_used": s.runs,
                "runs_counted": len(rows) - len(not_counted), "runs_flown": len(rows),
                "not_counted": not_counted, "last_run_counted": last_counted,
                "detections": named, "alpha": p["alpha"],
                "beta": p["beta"], "n_of_nd_N": nd[0] if nd else 0,
                "n_of_nd_n_D": nd[1] if nd else 0, "text": text, "state": s.as_dict(),
                "last_identified": last[0], "last_stamp_ns": last[1],
                "design_file": p["design_file"],
                "onset": None if onset_from is None else dataclasses.asdict(onset_from)}

    def _publish(self, v):
        if isinstance(v, dict):
            return self._publish_seq(v)
        m = GroundStationVerdict()
        if v.last_stamp_ns:
            sm.ns_to_time(v.last_stamp_ns, m.header.stamp)
        else:
            m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id = "ground_station"
        d = v.design
        m.n_runs_required, m.n_detect_threshold = d.n_required, d.n_threshold
        m.runs_counted, m.detections = v.runs_counted, v.detections
        m.decision, m.decision_name, m.complete = v.decision, v.decision_name, v.complete
        m.design_p_fa, m.design_p_d = float(d.design_p_fa), float(d.design_p_d)
        m.single_run_p_fa, m.single_run_p_d = float(d.p_fa), float(d.p_d)
        m.calibration_source = d.source
        m.last_identified_name = v.last_identified
        m.verdict_mode = "n_of_nd"
        m.runs_used = v.runs_counted
        m.n_of_nd_runs_required, m.n_of_nd_threshold = d.n_required, d.n_threshold
        m.verdict_text = (f"{v.decision_name.upper()}: {v.detections} of {v.runs_counted} runs "
                          f"detected damage (N={d.n_required}, n_D={d.n_threshold})")
        self.store.set_last_verdict(m.verdict_text)
        self.pub.publish(m)
        self.published[self.verdict_key] += 1
        self._status(v)

    def _publish_seq(self, v: dict):
        m = GroundStationVerdict()
        if v["last_stamp_ns"]:
            sm.ns_to_time(v["last_stamp_ns"], m.header.stamp)
        else:
            m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id = "ground_station"
        d = self.store.design
        m.n_runs_required, m.n_detect_threshold = d.n_required, 0
        m.runs_counted, m.detections = v["runs_counted"], v["detections"]
        m.decision, m.decision_name, m.complete = v["decision"], v["decision_name"], v["complete"]
        m.design_p_fa, m.design_p_d = float(v["alpha"]), 1.0 - float(v["beta"])
        m.single_run_p_fa, m.single_run_p_d = float(d.p_fa), float(d.p_d)
        m.calibration_source = v["design_file"]
        m.last_identified_name = v["last_identified"]
        m.verdict_mode, m.fault_name, m.runs_used = v["mode"], v["fault"], v["runs_used"]
        m.alpha, m.beta = float(v["alpha"]), float(v["beta"])
        m.n_of_nd_runs_required, m.n_of_nd_threshold = v["n_of_nd_N"], v["n_of_nd_n_D"]
        m.verdict_text = v["text"]
        self.store.set_last_verdict(v["text"])
        self.pub.publish(m)
        self.published[self.verdict_key] += 1
        self._status(v)

    def _status(self, v=None):
        if self.mode != "n_of_nd":
            return self._status_seq(v if isinstance(v, dict) else self.seq_verdict())
        v = v or self.store.verdict()
        level = diagnostics.ERROR if v.decision == ground_station_store.DAMAGE else diagnostics.OK
        if (self.counts["malformed [count]"] or self.counts["other run length [count]"]
                or self.counts["no baseline for regime [count]"]
                or self.counts["not decided, incomplete innovation average [count]"]) \
                and level == diagnostics.OK:
            level = diagnostics.WARN
        text = (f"{v.decision_name.upper()}: {v.detections} of {v.runs_counted} runs detected "
                f"damage (N={v.design.n_required}, n_D={v.design.n_threshold})"
                + (" - complete" if v.complete else ""))
        vals = {"runs counted [count]": v.runs_counted, "detections [count]": v.detections,
                "runs required N [count]": v.design.n_required,
                "detection threshold n_D [count]": v.design.n_threshold,
                "design P_FA [-]": v.design.design_p_fa, "design P_D [-]": v.design.design_p_d,
                "single-run p_FA [-]": v.design.p_fa, "single-run p_D [-]": v.design.p_d,
                **self.counts}
        self.diag.set(self.status_name, level, text, vals)

    def _status_seq(self, v: dict):
        level = diagnostics.ERROR if v["fault"] else diagnostics.OK
        if (self.counts["malformed [count]"] or self.counts["no baseline for regime [count]"]
                or self.counts["not decided, incomplete innovation average [count]"]
                or v["decision_name"] == "undecided") and level == diagnostics.OK:
            level = diagnostics.WARN
        vals = {"runs counted [count]": v["runs_counted"], "runs used [count]": v["runs_used"],
                "alpha [-]": v["alpha"], "beta [-]": v["beta"],
                "N-of-n_D runs needed [count]": v["n_of_nd_N"], **self.counts}
        self.diag.set(self.status_name, level, v["text"], vals)
        # the runs not counted (partial evidence): WARN while the latest run is one of them
        missed = v["not_counted"]
        if not v["last_run_counted"]:
            level, text = diagnostics.WARN, missed[-1]["text"]
        elif missed:
            level, text = diagnostics.OK, (f"latest run counted; {len(missed)} of "
                                           f"{v['runs_flown']} not counted, the last: "
                                           f"{missed[-1]['text']}")
        else:
            level, text = diagnostics.OK, f"every run's evidence counted ({v['runs_flown']})"
        self.diag.set("evidence" if not self.namespace else f"evidence {self.namespace}", level,
                      text, {"runs flown [count]": v["runs_flown"],
                             "runs counted [count]": v["runs_counted"],
                             "runs not counted [count]": len(missed)})



def gt_physical(fault: str, change: float) -> float:
    from hums_mmae.core import severity as sv

    return float(sv.physical(fault, change))


def main(args=None) -> int:
    return node_main.run_node(GroundStationNode, args)


if __name__ == "__main__":
    sys.exit(main())
