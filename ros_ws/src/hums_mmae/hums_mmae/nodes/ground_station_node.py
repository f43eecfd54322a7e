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
Parameters: ``PARAMS`` / config/ground_station.params.yaml.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.node import Node

from hums_interfaces.msg import GroundStationVerdict, RevolutionDecision
from hums_mmae.core.regimes import NO_BASELINE
from hums_mmae.nodes import ground_station_store
from hums_mmae.nodes.ground_station_params import NODE_NAME, PARAMS  # noqa: F401
from hums_runtime import diagnostics, discovery, environment, fastlog, jsonio, node_main, parameters, system_topics
from hums_sensors import messages as sm


def design_from_params(p) -> ground_station_store.Design:
    if p["calibration_file"]:
        try:
            revs = ground_station_store.calibration_run_revs(p["calibration_file"])
        except ValueError as e:
            raise parameters.ParameterError(f"parameter 'calibration_file': {e}") from None
        if revs != p["revs_per_run"]:   # p_FA / p_D of one run length do not size another's test
            raise parameters.ParameterError(
                f"parameter 'calibration_file': {p['calibration_file']} has the single-run p_FA / "
                f"p_D of {revs}-revolution runs, the decisions counted are of "
                f"{p['revs_per_run']}-revolution runs (parameter 'revs_per_run')")
        p_fa, p_d, source = ground_station_store.read_calibration(p["calibration_file"],
                                                      p["calibration_fault"])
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
        p = self.p = parameters.declare_params(self, PARAMS)
        design = design_from_params(p)
        try:
            self.store = ground_station_store.GroundStationStore(
                p["db_path"] or default_db(), p["experiment"], design, new_store=p["new_store"])
        except ground_station_store.StoreError as e:  # exit 2, one line naming the file
            raise parameters.ParameterError(f"parameter 'db_path': {e}") from None
        self.counts = {"final decisions [count]": 0, "counted [count]": 0,
                       "duplicates ignored [count]": 0, "after completion [count]": 0,
                       "malformed [count]": 0, "other run length [count]": 0,
                       "no baseline for regime [count]": 0}
        self.published = {system_topics.VERDICT_TOPIC: 0}
        self.diag = diagnostics.Diagnostics(self, NODE_NAME, hardware_id="hums_ground_station",
                                   period_s=p["diagnostics_period_s"], stale_after_s=1e9)
        self.pub = self.create_publisher(GroundStationVerdict, system_topics.VERDICT_TOPIC,
                                         system_topics.qos("verdict"))
        if p["min_subscribers"] > 0 and not discovery.wait_for_matched(
                self, executor, [(self.pub, p["min_subscribers"]),
                                 (self.diag.pub, p["min_subscribers"])],
                p["discovery_timeout_s"], "verdict subscribers", stop=self._stop):
            raise RuntimeError(f"discovery: the verdict topic did not reach "
                               f"{p['min_subscribers']} subscribers within "
                               f"{p['discovery_timeout_s']} s")
        self.sub = self.create_subscription(RevolutionDecision, system_topics.DECISION_TOPIC,
                                            self._on_decision, system_topics.qos("latched"))
        v = self.store.verdict()
        d = self.store.design
        self.log = fastlog.FastLog(self)  # per run, while data flows (see ros_common)
        self.get_logger().info(
            f"experiment {p['experiment']!r}: N={d.n_required}, n_D={d.n_threshold} "
            f"(P_FA={d.design_p_fa:.4g}, P_D={d.design_p_d:.4g} from p_fa={d.p_fa:.4g}, "
            f"p_d={d.p_d:.4g}, {d.source}); "
            + (f"resumed with {v.runs_counted} runs, {v.detections} detections"
               if self.store.resumed else "new")
            + f"; store {self.store.path} (experiment id {self.store.experiment_id})")
        self._publish(v)
        self.create_timer(p["diagnostics_period_s"], self._status)
        print(f"HUMS_READY {NODE_NAME}", flush=True)

    def _on_decision(self, msg):
        if not msg.final:
            return
        self.counts["final decisions [count]"] += 1
        if msg.identified_index == -1 and msg.identified_name == NO_BASELINE:
            # the MMAE node had no baseline for the run's flight regime (docs/method.md 4.1):
            # no decision was made, so the run is neither a detection nor a healthy run of the
            # N-of-n_D experiment; counted apart (WARN), never stored
            self.counts["no baseline for regime [count]"] += 1
            self.log.warning(f"run {msg.run}: no baseline for its flight regime, not counted")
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

    def _publish(self, v):
        m = GroundStationVerdict()
        if v.last_stamp_ns:
            sm.ns_to_time(v.last_stamp_ns, m.header.stamp)
        else:
            m.header.stamp = self.get_clock().now().to_msg()
        m.header.frame_id = "ground_station"
        d = v.design
        m.n_runs_required, m.n_detect_threshold = d.n_required, d.n_threshold
        m.runs_counted, m.detections = v.runs_counted, v.detections
        m.decision, m.decision_name, m.complete = v.decision, v.decision_name, v.complete
        m.design_p_fa, m.design_p_d = float(d.design_p_fa), float(d.design_p_d)
        m.single_run_p_fa, m.single_run_p_d = float(d.p_fa), float(d.p_d)
        m.calibration_source = d.source
        m.last_identified_name = v.last_identified
        self.pub.publish(m)
        self.published[system_topics.VERDICT_TOPIC] += 1
        self._status(v)

    def _status(self, v=None):
        v = v or self.store.verdict()
        level = diagnostics.ERROR if v.decision == ground_station_store.DAMAGE else diagnostics.OK
        if (self.counts["malformed [count]"] or self.counts["other run length [count]"]
                or self.counts["no baseline for regime [count]"]) and level == diagnostics.OK:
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
        self.diag.set("verdict", level, text, vals)

    def finish(self):
        v = self.store.verdict()
        self._status(v)
        self.diag.publish_final([self.pub])
        summary = {"node": NODE_NAME, "verdict": v.as_dict(), "counts": dict(self.counts),
                   "published": {**self.published, system_topics.DIAG_TOPIC: self.diag.published},
                   "runs": self.store.runs(),
                   "db": str(self.store.path), "experiment": self.p["experiment"],
                   "experiment_id": self.store.experiment_id, "store_id": self.store.store_id,
                   "store_schema_version": ground_station_store.SCHEMA_VERSION}
        if self.p["summary_path"]:
            jsonio.write_json_atomic(self.p["summary_path"], summary)
        self.store.close()
        time.sleep(0.1)



def main(args=None) -> int:
    return node_main.run_node(GroundStationNode, args)


if __name__ == "__main__":
    sys.exit(main())
