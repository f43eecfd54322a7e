"""The truth node's tacho pre-roll over real topics (docs/ros.md, truth node): the pulses of the
rotor's history before the flight's first run go out before its first sample, marked before the
flight, in stamp order, and the MMAE node takes them for the rotor speed (E16) only: run 0's
evidence then has every sample, where without the pre-roll (pre_roll_tacho_revs 0) its first
revolution had no rotor speed and was left out (samples_used 512 of 640)."""

import json

import numpy as np
import pytest

from hums_runtime import system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros
N, REVS, PRE_ROLL = 128, 5, 40


def _fly(ros, spawn, tmp_path, pre_roll: int):
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import RunEvidence, Tacho

    evidence, tacho, tip = [], [], []
    # on the tip too: the truth waits for two subscribers of every topic (this one and the
    # MMAE node), so the pre-roll, sent at once, reaches both
    subs = [ros.node.create_subscription(JointState, "/hums/sensors/tip", tip.append,
                                         system_topics.qos("sensor")),
            ros.node.create_subscription(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                         evidence.append, system_topics.qos("latched")),
            ros.node.create_subscription(Tacho, system_topics.TACHO_TOPIC, tacho.append,
                                         system_topics.qos("sensor"))]
    out = tmp_path / f"pre_roll_{pre_roll}"
    out.mkdir()
    mm = spawn("hums_mmae.nodes.mmae_node", {
        "known_inputs": "rotor_speed", "summary_path": str(out / "mmae.json")}).wait_ready(120)
    t = spawn("hums_truth.truth_node", {
        "n_runs": 1, "fault": "none", "truth": "rotor_speed", "aircraft": 1,
        "real_time_factor": 4.0, "min_subscribers": 2, "pre_roll_tacho_revs": pre_roll,
        "summary_path": str(out / "truth.json")})
    ros.spin_until(lambda: t.proc.poll() is not None, 120, "truth flight")
    ros.spin_until(lambda: evidence, 30, "run 0's evidence")
    assert t.stop() == 0, t.output()
    assert mm.stop() == 0, mm.output()
    for s in subs:
        ros.node.destroy_subscription(s)
    return (evidence, tacho, json.loads((out / "mmae.json").read_text()),
            json.loads((out / "truth.json").read_text()))


def test_with_the_pre_roll_run_0s_evidence_has_every_sample(ros, spawn, tmp_path, warm_models):
    evidence, tacho, mmae, truth = _fly(ros, spawn, tmp_path, PRE_ROLL)
    assert [e.run for e in evidence] == [0]
    assert (evidence[0].samples_used, evidence[0].samples_rejected) == (REVS * N, 0)
    # the pre-roll: first, in stamp order, marked before the flight, the last one a revolution
    # before the flight's first pulse; then the flight's own pulses as before
    history = [p for p in tacho if p.run == sm.TACHO_HISTORY_RUN]
    flight = [p for p in tacho if p.run != sm.TACHO_HISTORY_RUN]
    assert tacho[:PRE_ROLL] == history and len(history) == PRE_ROLL
    assert [p.revolution_count for p in history] == list(range(PRE_ROLL, 0, -1))
    stamps = np.array([sm.time_to_ns(p.header.stamp) for p in tacho])
    assert np.all(np.diff(stamps) > 0)
    assert [(p.run, p.revolution, p.sample_index) for p in flight] == \
        [(0, r, r * N) for r in range(REVS)]
    period = np.diff(stamps[PRE_ROLL - 1:PRE_ROLL + 1])[0] * 1e-9
    assert period == pytest.approx(2 * np.pi / history[-1].rotor_speed_rad_s, rel=1e-6)
    assert truth["pre_roll_tacho_pulses"] == PRE_ROLL
    assert truth["published"][system_topics.TACHO_TOPIC] == PRE_ROLL + REVS
    # the node took them for the rotor speed only: nothing rejected, the phase from run 0's pulses
    assert mmae["received"]["tacho_history"] == PRE_ROLL
    assert mmae["received"]["tacho"] == REVS
    assert not mmae["rejected"], mmae["rejected"]


def test_without_the_pre_roll_run_0s_first_revolution_is_left_out(ros, spawn, tmp_path,
                                                                  warm_models):
    evidence, tacho, mmae, truth = _fly(ros, spawn, tmp_path, 0)
    assert (evidence[0].samples_used, evidence[0].samples_rejected) == ((REVS - 1) * N, N)
    assert len(tacho) == REVS and all(p.run == 0 for p in tacho)
    assert truth["pre_roll_tacho_pulses"] == 0
    assert mmae["rejected"] == {"input_missing": N}
