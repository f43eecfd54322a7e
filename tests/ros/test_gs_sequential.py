"""The ground station's verdict modes (issue 30, docs/method.md 6.1-6.3) over real rclpy topics.

verdict_mode sequential (the default) reads /hums/mmae/run_evidence with a verdict design
(core/sequential.py VerdictDesign, here learnt from seeded synthetic evidence): the verdict names
the fault after the runs Wald's test needs, with alpha, beta and what N-of-n_D would have needed;
a restart mid-flight (SIGKILL) resumes from the store's evidence table without loss or double
counting; identity names the fault by counts; the old parameter name calibration_file is an
error naming design_file; sequential without a design is an error naming design_file."""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from hums_mmae.core.sequential import VerdictDesign
from hums_runtime import discovery, system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros
NAMES = ["baseline", "pitch_link", "lag_damper", "pitch_bearing", "moisture"]


def _design(path, samples_per_rev=0):
    """Evidence of five unit-Gaussian classes: fault j shifts l_j by +3 (d' = 3); learnt on
    runs of 5 x ``samples_per_rev`` samples (0: not kept)."""
    rng = np.random.default_rng(11)
    ev, ident = {}, {}
    for j, name in enumerate(NAMES):
        x = rng.normal(size=(200, 4))
        if j:
            x[:, j - 1] += 3.0
        ev[name] = np.column_stack([np.zeros(200), x])
        ident[name] = np.where(ev[name][:, 1:].max(axis=1) > 1.5,
                               1 + ev[name][:, 1:].argmax(axis=1), 0)
    VerdictDesign.learn(NAMES, ev, ident, 5, "synthetic d'=3",
                        samples_per_rev=samples_per_rev).save(path)
    return str(path)


def _collect(ros, typ, topic, qos):
    got = []
    ros.node.create_subscription(typ, topic, got.append, qos)
    return got


def _evidence(run, fault_index, value=3.0, used=640, rejected=0):
    from hums_interfaces.msg import RunEvidence
    lr = [0.0, 0.0, 0.0, 0.0, 0.0]
    if fault_index:
        lr[fault_index] = value
    m = RunEvidence(run=run, hypothesis_names=NAMES, log_likelihood_sums=[-1e3 + x for x in lr],
                    log_likelihood_ratios=lr, samples_used=used, samples_rejected=rejected,
                    identified_index=fault_index, identified_name=NAMES[fault_index],
                    detected=bool(fault_index))
    sm.ns_to_time(10**9 * (run + 1), m.header.stamp)
    m.header.frame_id = "rotor_shaft"
    return m


def test_sequential_verdict_names_the_fault_and_survives_a_restart(ros, spawn, tmp_path):
    from hums_interfaces.msg import GroundStationVerdict, RunEvidence

    design = _design(tmp_path / "design.json")
    verdicts = _collect(ros, GroundStationVerdict, system_topics.VERDICT_TOPIC,
                        system_topics.qos("verdict"))
    pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                    system_topics.qos("latched"))
    params = {"db_path": str(tmp_path / "gs.sqlite"), "experiment": "t", "design_file": design,
              "summary_path": str(tmp_path / "gs.json")}
    gs1 = spawn("hums_mmae.nodes.ground_station_node", params, name="gs1").wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 1)], 20)
    ros.spin_until(lambda: verdicts and verdicts[-1].verdict_mode == "sequential", 20, "verdict")
    assert verdicts[-1].decision_name == "pending" and verdicts[-1].runs_counted == 0
    pub.publish(_evidence(0, 2))
    ros.spin_until(lambda: verdicts[-1].runs_counted == 1, 20, "1 run counted")
    first = verdicts[-1]
    gs1.stop(signal.SIGKILL)   # crash mid-flight
    pub.publish(_evidence(1, 2))   # while the ground station is down
    gs2 = spawn("hums_mmae.nodes.ground_station_node", params, name="gs2").wait_ready(60)
    ros.spin_until(lambda: verdicts[-1].runs_counted >= 2, 20, "resumed")
    k = 2
    while not verdicts[-1].complete and k < 10:
        pub.publish(_evidence(k, 2))
        k += 1
        ros.spin_until(lambda k=k: verdicts[-1].runs_counted == k, 20, f"{k} runs")
    v = verdicts[-1]
    assert v.complete and v.fault_name == "lag_damper" and v.decision_name == "damage"
    assert v.decision == GroundStationVerdict.DECISION_DAMAGE
    assert (v.alpha, v.beta) == (0.01, 0.01) and v.runs_used == v.runs_counted
    assert v.n_of_nd_runs_required >= 1 and "N-of-n_D at the same rates" in v.verdict_text
    assert v.verdict_text.startswith(f"LAG_DAMPER after {v.runs_used} runs (sequential test")
    assert first.decision_name == "pending" or first.complete
    assert gs2.stop() == 0
    s = json.loads((tmp_path / "gs.json").read_text())
    assert [r[1] for r in s["evidence"]] == list(range(v.runs_counted))   # each run once
    assert s["counts"]["duplicates ignored [count]"] >= 1   # the history re-delivered
    assert s["verdict"]["fault"] == "lag_damper"


def test_a_partial_run_is_kept_not_counted_and_the_verdict_decides_on_the_complete_ones(
        ros, spawn, tmp_path):
    """Issue 30 (docs/method.md 6.2): run 0's evidence over 512 of the design's 640 samples (a
    flight's first revolution without rotor speed), overwhelming moisture evidence on its face
    (l_moisture 8: Lambda 19.5 against A 5.98, named at once if counted), is stored and not
    counted: a WARN line, the 'evidence' status WARN naming it, the verdict pending after 0 runs
    saying 1 run flown, 0 counted; the two complete healthy runs after it decide HEALTHY; a
    restart replays the store to the same verdict, each run once."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hums_interfaces.msg import GroundStationVerdict, RunEvidence

    design = _design(tmp_path / "design.json", samples_per_rev=128)
    verdicts = _collect(ros, GroundStationVerdict, system_topics.VERDICT_TOPIC,
                        system_topics.qos("verdict"))
    statuses = []
    ros.node.create_subscription(
        DiagnosticArray, system_topics.DIAG_TOPIC,
        lambda m: statuses.extend(st for st in m.status if st.name.endswith(": evidence")),
        system_topics.qos("diagnostics"))
    pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                    system_topics.qos("latched"))
    params = {"db_path": str(tmp_path / "gs.sqlite"), "experiment": "t", "design_file": design,
              "summary_path": str(tmp_path / "gs.json"), "diagnostics_period_s": 0.2}
    gs = spawn("hums_mmae.nodes.ground_station_node", params, name="gs1").wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 1)], 20)
    pub.publish(_evidence(0, 4, value=8.0, used=512, rejected=128))
    ros.spin_until(lambda: verdicts and "1 run flown" in verdicts[-1].verdict_text, 20,
                   "run 0 received")
    v = verdicts[-1]
    assert not v.complete and v.decision_name == "pending" and v.fault_name == ""
    assert v.runs_counted == 0 and v.runs_used == 0
    assert v.verdict_text.startswith("pending after 0 runs (sequential test")
    assert "1 run flown, 0 counted" in v.verdict_text and "run 0 512 of 640" in v.verdict_text
    warn = "run 0: evidence over 512 of 640 samples: not counted"
    ros.spin_until(lambda: any(st.message == warn for st in statuses), 20, "the WARN status")
    assert next(st for st in statuses if st.message == warn).level == b"\x01"   # WARN
    for k in (1, 2):   # complete healthy runs: l = 0, Lambda -4.5 per fault each
        pub.publish(_evidence(k, 0))
        ros.spin_until(lambda k=k: verdicts[-1].runs_counted == k, 20, f"run {k} counted")
    v = verdicts[-1]
    assert v.complete and v.decision_name == "no_damage" and v.runs_used == 2
    assert v.verdict_text.startswith("HEALTHY after 2 runs (sequential test")
    assert "3 runs flown, 2 counted" in v.verdict_text
    ros.spin_until(lambda: statuses[-1].message.startswith("latest run counted; 1 of 3"), 20,
                   "the status OK again")
    assert statuses[-1].level == b"\x00"
    assert gs.stop() == 0
    assert warn in gs.output()   # the WARN line in the log
    gs2 = spawn("hums_mmae.nodes.ground_station_node", params, name="gs2").wait_ready(60)
    ros.spin_for(2.0)   # the transient-local history re-delivered: duplicates
    assert gs2.stop() == 0
    s = json.loads((tmp_path / "gs.json").read_text())
    assert [r[1] for r in s["evidence"]] == [0, 1, 2]   # every run kept, once
    assert [r[5:] for r in s["evidence"]] == [[512, 128], [640, 0], [640, 0]]
    assert s["verdict"]["text"] == v.verdict_text and s["verdict"]["runs_flown"] == 3
    assert [r["run"] for r in s["verdict"]["not_counted"]] == [0]
    assert s["counts"]["duplicates ignored [count]"] == 3


def test_identity_mode_and_a_healthy_sequence(ros, spawn, tmp_path):
    from hums_interfaces.msg import GroundStationVerdict, RunEvidence

    design = _design(tmp_path / "design.json")
    verdicts = _collect(ros, GroundStationVerdict, system_topics.VERDICT_TOPIC,
                        system_topics.qos("verdict"))
    pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                    system_topics.qos("latched"))
    gs = spawn("hums_mmae.nodes.ground_station_node", {
        "db_path": str(tmp_path / "gs.sqlite"), "design_file": design,
        "verdict_mode": "identity"}).wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 1)], 20)
    k = 0
    while not (verdicts and verdicts[-1].complete) and k < 20:
        pub.publish(_evidence(k, 4))
        k += 1
        ros.spin_until(lambda k=k: verdicts and verdicts[-1].runs_counted == k, 20, f"{k} runs")
    assert verdicts[-1].fault_name == "moisture" and verdicts[-1].verdict_mode == "identity"
    assert gs.stop() == 0


def test_old_parameter_name_and_missing_design_are_clear_errors(ros_env, tmp_path):
    gs = [sys.executable, "-m", "hums_mmae.nodes.ground_station_node", "--ros-args", "-p",
          f"db_path:={tmp_path / 'x.sqlite'}"]
    r = subprocess.run(gs + ["-p", "calibration_file:=x.json"], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "'calibration_file' of the ground station is now " \
        "'design_file'" in r.stderr, r.stderr
    r = subprocess.run(gs, env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "needs a verdict design: parameter 'design_file'" in r.stderr, \
        r.stderr


def test_two_aircraft_share_one_store(ros, spawn, tmp_path):
    """Issue 30.3 (SQLite): two ground stations, tail numbers A1 and B2, writing one store file
    at once (both receive every run here: each keys its runs by its aircraft), each with its own
    count and verdict, nothing lost or doubled; `hums fleet` lists both."""
    from hums_interfaces.msg import RunEvidence

    design = _design(tmp_path / "design.json")
    pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                    system_topics.qos("latched"))
    db = tmp_path / "fleet.sqlite"
    # one after the other: a store file that a first process has created but not yet written
    # is 0 bytes, which a second one refuses as a truncated store (check_store_file)
    gs = [spawn("hums_mmae.nodes.ground_station_node", {
        "db_path": str(db), "design_file": design, "aircraft": tail, "experiment": "e",
        "summary_path": str(tmp_path / f"{tail}.json")}, name=tail).wait_ready(90)
        for tail in ("A1", "B2")]
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 2)], 20)
    for k in range(6):
        pub.publish(_evidence(k, 4))
    ros.spin_for(3.0)
    for g in gs:
        assert g.stop() == 0
    for tail in ("A1", "B2"):
        s = json.loads((tmp_path / f"{tail}.json").read_text())
        assert s["aircraft"] == tail and s["verdict"]["fault"] == "moisture"
        runs = [r[1] for r in s["evidence"]]
        assert runs == sorted(set(runs)) and len(runs) >= s["verdict"]["runs_used"]
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fleet", str(db), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [(x["aircraft"], x["experiment"]) for x in rows] == [("A1", "e"), ("B2", "e")]
    assert all(x["last_verdict"].startswith("MOISTURE after") for x in rows)
    assert all(x["evidence_runs"] == 6 for x in rows)


def test_fly_refuses_a_sequential_flight_without_a_readable_design(ros_env, tmp_path):
    """hums fly: --verdict-mode sequential needs --verdict-design; an unreadable design is one
    line, exit 2, before any node starts."""
    fly = [sys.executable, "-m", "hums_mmae.cli", "fly", "--runs", "1", "--out",
           str(tmp_path / "f")]
    r = subprocess.run(fly + ["--verdict-mode", "sequential"], env=ros_env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "needs --verdict-design FILE" in r.stderr, r.stderr
    r = subprocess.run(fly + ["--verdict-design", str(tmp_path / "none.json")], env=ros_env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--verdict-design: verdict design" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "f").exists()
