"""Faults that start during a run at the MMAE node and the ground station (issue 32 item 3;
docs/method.md 4.4, E28, E29) over real rclpy topics.

The MMAE node with an onset threshold runs core/onset.py's CUSUM per run on the revolutions'
log-likelihood ratios: a pitch link that fails 2.5 revolutions into every run (the truth's
onset_s) raises an alarm in each run; the node publishes the onset (hums_interfaces/
OnsetEstimate) with the alarm's decision and again with the run's final decision, then with the
evidence from the onset on, and estimates the run's severity from the onset's first sample.
The ground station counts such a run as damaged from its onset: a sequential verdict that the
healthy runs before it had closed (HEALTHY) is opened again at the onset run and names the
fault; without the onset the same evidence leaves it closed; the onset may arrive after its
run's evidence."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.tools import bagio
from hums_runtime import discovery, system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros
sys.path.insert(0, str(Path(__file__).parent))
from test_gs_sequential import NAMES, _design, _evidence  # noqa: E402 - the synthetic design

ONSET_REV, RUNS, N = 2.5, 3, 128
H = 20.0


def _onset_msg(run, fault_index, ratios, onset_rev=2):
    from hums_interfaces.msg import OnsetEstimate

    m = OnsetEstimate(run=run, final=True, hypothesis=NAMES[fault_index],
                      onset_revolution=onset_rev, alarm_revolution=onset_rev + 1,
                      statistic=25.0, threshold=H, hypothesis_names=NAMES,
                      log_likelihood_ratios=ratios, samples_used=(5 - onset_rev) * N)
    sm.ns_to_time(10**9 * (run + 1), m.header.stamp)    # the run's final decision's stamp
    sm.ns_to_time(10**9 * (run + 1) - 5 * 10**8, m.onset_stamp)
    sm.ns_to_time(10**9 * (run + 1) - 4 * 10**8, m.alarm_stamp)
    m.header.frame_id = "rotor_shaft"
    return m


def _verdicts_of(ros, spawn, tmp_path, onset_first: bool | None):
    """Four healthy runs close the verdict HEALTHY; run 4 is mixed (its whole-run evidence
    healthy-looking, its part from the onset lag damper's), runs 5.. damaged."""
    from hums_interfaces.msg import GroundStationVerdict, OnsetEstimate, RunEvidence

    design = _design(tmp_path / "design.json")
    verdicts = []
    ros.node.create_subscription(GroundStationVerdict, system_topics.VERDICT_TOPIC,
                                 verdicts.append, system_topics.qos("verdict"))
    ev_pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                       system_topics.qos("latched"))
    on_pub = ros.node.create_publisher(OnsetEstimate, system_topics.ONSET_TOPIC,
                                       system_topics.qos("latched"))
    g = spawn("hums_mmae.nodes.ground_station_node", {
        "db_path": str(tmp_path / "gs.sqlite"), "design_file": design,
        "summary_path": str(tmp_path / "gs.json")}).wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(ev_pub, 1), (on_pub, 1)], 20)
    for k in range(4):
        ev_pub.publish(_evidence(k, 0))
        ros.spin_for(0.2)
    mixed = _evidence(4, 0)           # the whole run: the healthy part outweighs the damaged
    mixed.log_likelihood_ratios = [0.0, 0.0, 0.8, 0.0, 0.0]
    onset = _onset_msg(4, 2, [0.0, 0.0, 3.0, 0.0, 0.0])
    if onset_first:
        on_pub.publish(onset)
        ros.spin_for(0.3)
    ev_pub.publish(mixed)
    ros.spin_for(0.3)
    if onset_first is False:
        on_pub.publish(onset)
        ros.spin_for(0.3)
    for k in range(5, 9):
        ev_pub.publish(_evidence(k, 2))
        if onset_first is not None:
            on_pub.publish(_onset_msg(k, 2, [0.0, 0.0, 3.0, 0.0, 0.0], onset_rev=0))
        ros.spin_for(0.3)
    ros.spin_for(1.0)
    assert g.stop() == 0
    return verdicts, json.loads((tmp_path / "gs.json").read_text())


@pytest.mark.parametrize("onset_first", [True, False], ids=["onset-first", "onset-after"])
def test_ground_station_counts_a_run_as_damaged_from_its_onset(ros, spawn, tmp_path,
                                                                onset_first):
    verdicts, s = _verdicts_of(ros, spawn, tmp_path, onset_first)
    texts = [v.verdict_text for v in verdicts]
    assert any(t.startswith("HEALTHY after") for t in texts), texts     # closed first
    v = verdicts[-1]
    assert v.complete and v.fault_name == "lag_damper", texts
    assert "counted from the onset of lag_damper in run 4, revolution 3" in v.verdict_text
    assert s["verdict"]["onset"]["run"] == 4 and s["verdict"]["runs_counted"] == 9


def test_without_the_onset_the_closed_verdict_stays(ros, spawn, tmp_path):
    verdicts, s = _verdicts_of(ros, spawn, tmp_path, None)
    assert verdicts[-1].verdict_text.startswith("HEALTHY after"), verdicts[-1].verdict_text
    assert s["verdict"]["onset"] is None


def test_mmae_node_publishes_the_onset_and_the_severity_from_it(ros, spawn, tmp_path,
                                                                warm_models):
    from hums_interfaces.msg import OnsetEstimate, RevolutionDecision, SeverityEstimate

    got = {"onset": [], "decision": [], "severity": []}
    for key, typ, topic in (("onset", OnsetEstimate, system_topics.ONSET_TOPIC),
                            ("decision", RevolutionDecision, system_topics.DECISION_TOPIC),
                            ("severity", SeverityEstimate, system_topics.SEVERITY_TOPIC)):
        ros.node.create_subscription(typ, topic, got[key].append, system_topics.qos("latched"))
    bag = tmp_path / "bag"
    rec = spawn("hums_mmae.tools.recorder", {"bag_path": str(bag), "flush_period_s": 0.1}
                ).wait_ready(30)
    mm = spawn("hums_mmae.nodes.mmae_node", {
        "sensors": ["tip"], "onset_threshold": H, "summary_path": str(tmp_path / "mmae.json")}
               ).wait_ready(180)
    from hums_truth.params import RotorParams

    period = 2 * np.pi / RotorParams.load(None).rotor_speed    # one revolution [s]
    t = spawn("hums_truth.truth_node", {
        "sensors": ["tip"], "n_runs": RUNS, "fault": "pitch_link", "level": 3, "seed": 4,
        "onset_s": ONSET_REV * period, "real_time_factor": 4.0, "min_subscribers": 2})
    ros.spin_until(lambda: t.proc.poll() is not None, 180, "truth flight")
    assert t.proc.returncode == 0, t.output()
    ros.spin_until(lambda: len(got["severity"]) >= RUNS, 60, "every run's severity")
    ros.spin_for(0.5)
    assert mm.stop() == 0, mm.output()
    assert rec.stop() == 0
    finals = [m for m in got["onset"] if m.final]
    alarms = [m for m in got["onset"] if not m.final]
    assert [m.run for m in finals] == list(range(RUNS)) == [m.run for m in alarms]
    for m in finals:
        # the fault from 2.5 revolutions: the first revolution it touches or the next
        assert m.hypothesis == "pitch_link" and m.onset_revolution in (2, 3), m
        assert m.alarm_revolution >= m.onset_revolution and m.statistic >= H
        assert list(m.hypothesis_names)[1] == "pitch_link" and m.log_likelihood_ratios[0] == 0
        assert int(np.argmax(m.log_likelihood_ratios)) == 1
        assert m.samples_used == (5 - m.onset_revolution) * N
    # the alarm went out with its revolution's decision (same stamp)
    decs = {(d.run, d.revolution): d for d in got["decision"]}
    for a in alarms:
        assert a.header.stamp == decs[(a.run, a.alarm_revolution)].header.stamp
    # the node's CUSUM is core/onset.py's on its bank's revolution sums: the batch form on the
    # offline bank's run of the same truth gives the same alarm and onset in every run
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.core.onset import cusum_path, revolution_log_likelihoods
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.faults import Fault
    from hums_truth.rigid.onset import FaultOnset
    from hums_truth.rigid.truth import simulate_truth

    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    params = RotorParams.load(None)
    period = 2 * np.pi / params.rotor_speed
    rec = simulate_truth(params, Fault("pitch_link", level=3, blade=0), sensors, n_runs=RUNS,
                         n_revs=5, seed=4, onset=FaultOnset(ONSET_REV * period))
    bank = BankSetup(sensors, level=3).bank()
    bank.reset(RUNS)
    hist = bank.run(rec.z)
    ll = np.where((hist.rejected == 0)[..., None], hist.log_lik, 0.0)
    path = cusum_path(revolution_log_likelihoods(ll, N), 0, H)
    assert [m.onset_revolution for m in finals] == path.onset_revolution.tolist()
    assert [m.alarm_revolution for m in finals] == path.alarm_revolution.tolist()
    sev = {m.run: m for m in got["severity"]}
    for m in finals:
        s = sev[m.run]
        assert s.fault == "pitch_link" and s.first_sample == m.onset_revolution * N
        assert s.samples_used == (5 - m.onset_revolution) * N
        assert 15.0 < s.estimate < 25.0, s.text          # the 20 % loss, from the onset
    summary = json.loads((tmp_path / "mmae.json").read_text())
    assert summary["onset"]["runs_with_onset"] == RUNS
    msgs = bagio.load_messages(bag, [system_topics.ONSET_TOPIC])
    assert len(msgs[system_topics.ONSET_TOPIC]) == 2 * RUNS           # recorded
