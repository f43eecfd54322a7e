"""Node tests over real topics: truth node output, MMAE node under bad input (every kind counted,
no crash, probabilities intact), silent sensor, ground station restarted mid-flight."""

import json
import signal

import numpy as np
import pytest

from hums_runtime import diagnostics, discovery, system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros

N = 128


def _collect(ros, cls, topic, qos):
    got = []
    ros.node.create_subscription(cls, topic, got.append, qos)
    return got


def test_truth_node_publishes_a_run(ros, spawn, tmp_path, warm_models):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from hums_interfaces.msg import Tacho

    tip = _collect(ros, JointState, "/hums/sensors/tip", system_topics.qos("sensor"))
    tacho = _collect(ros, Tacho, system_topics.TACHO_TOPIC, system_topics.qos("sensor"))
    cfg = _collect(ros, String, system_topics.TRUTH_CONFIG_TOPIC, system_topics.qos("latched"))
    t = spawn("hums_truth.truth_node", {"n_runs": 1, "fault": "lag_damper",
                                        "real_time_factor": 5.0, "min_subscribers": 1,
                                        "t0_ns": 1_000_000_000,
                                        "summary_path": str(tmp_path / "truth.json")})
    ros.spin_until(lambda: t.proc.poll() is not None and len(tip) >= 5 * N, 60, "truth flight")
    assert t.stop() == 0, t.output()
    ros.spin_for(0.2)
    # the pre-roll (pre_roll_tacho_revs): the tacho's history first, stamped before the first
    # sample, as many revolutions as t0_ns (1 s) leaves room for; then the run's own pulses
    history = [p for p in tacho if p.run == sm.TACHO_HISTORY_RUN]
    assert history and tacho[:len(history)] == history
    assert all(0 < sm.time_to_ns(p.header.stamp) < 1_000_000_000 for p in history)
    tacho = tacho[len(history):]
    assert len(tip) == 5 * N and len(tacho) == 5
    stamps = np.array([sm.time_to_ns(m.header.stamp) for m in tip])
    c = json.loads(cfg[0].data)
    dt_ns = c["dt_s"] * 1e9
    assert stamps[0] == 1_000_000_000
    assert np.abs(np.diff(stamps) - dt_ns).max() <= 1.0  # on the sample grid
    assert [p.revolution for p in tacho] == [0, 1, 2, 3, 4]
    assert [p.sample_index for p in tacho] == [0, N, 2 * N, 3 * N, 4 * N]
    assert list(tip[0].name) == ["tip_flap_b1", "tip_lag_b1", "tip_pitch_b1", "tip_flap_b2",
                                 "tip_lag_b2", "tip_pitch_b2"]
    assert c["fault_label"].startswith("lag_damper") and c["samples_per_rev"] == N
    s = json.loads((tmp_path / "truth.json").read_text())
    assert s["published"]["/hums/sensors/tip"] == 5 * N


def _tip_msg(codec, z, stamp):
    (s, m), = codec.to_msgs(z, stamp)
    return m


def _tacho_msg(stamp, i, revs_per_run, dt_ns):
    """The truth's pulse at flight sample i (a revolution start): runs of revs_per_run."""
    rev = i // N
    return sm.tacho_to_msg(sm.TachoPulse(stamp, rev // revs_per_run, rev % revs_per_run, rev, i,
                                         N, revs_per_run, 2 * np.pi / (N * dt_ns / 1e9)))


@pytest.mark.parametrize("intake_period_s", [0.0, 0.005], ids=["per_sample", "batched"])
def test_mmae_node_bad_inputs_counted_not_crashing(ros, spawn, tmp_path, warm_models,
                                                   intake_period_s):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import HypothesisProbabilities, RevolutionDecision, Tacho
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.truth import simulate_truth

    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(), None, sensors, n_runs=1, seed=3)
    z = rec.z[0]
    dt_ns = float(rec.t_s[1] * 1e9)
    codec = sm.SensorCodec.from_sensor_set(sensors)
    probs = _collect(ros, HypothesisProbabilities, system_topics.PROB_TOPIC, system_topics.qos("stream"))
    decs = _collect(ros, RevolutionDecision, system_topics.DECISION_TOPIC, system_topics.qos("latched"))
    diags = _collect(ros, DiagnosticArray, system_topics.DIAG_TOPIC, system_topics.qos("diagnostics"))
    node = spawn("hums_mmae.nodes.mmae_node", {"sensor_timeout_s": 0.3, "diagnostics_period_s": 0.2,
                                         "intake_period_s": intake_period_s,
                                         "summary_path": str(tmp_path / "mmae.json")})
    node.wait_ready(300)
    tip_pub = ros.node.create_publisher(JointState, "/hums/sensors/tip", system_topics.qos("sensor"))
    tacho_pub = ros.node.create_publisher(Tacho, system_topics.TACHO_TOPIC, system_topics.qos("sensor"))
    assert discovery.wait_for_matched(ros.node, ros.executor, [(tip_pub, 1), (tacho_pub, 1)], 20)
    t0 = 5_000_000_000

    def stamp(i):
        return t0 + int(round(i * dt_ns))

    for i in range(5 * N):
        if i % N == 0:
            tacho_pub.publish(_tacho_msg(stamp(i), i, 5, dt_ns))
        zi = z[i].copy()
        if i == 10:
            zi[0] = np.nan
        if i == 20:
            zi[3] = np.inf
        if i == 30:  # wrong length: 6 names, 5 positions
            bad = _tip_msg(codec, zi, stamp(i))
            bad.position = list(bad.position)[:5]
            tip_pub.publish(bad)
        if i == 40:  # unknown channel name
            bad = _tip_msg(codec, zi, stamp(i))
            bad.name = ["tip_flap_b1", "tip_rpm", "tip_pitch_b1", "tip_flap_b2", "tip_lag_b2",
                        "tip_pitch_b2"]
            tip_pub.publish(bad)
        if i == 50:  # wrong frame
            bad = _tip_msg(codec, zi, stamp(i))
            bad.header.frame_id = "base_link"
            tip_pub.publish(bad)
        tip_pub.publish(_tip_msg(codec, zi, stamp(i)))
        if i == 70:  # duplicate
            tip_pub.publish(_tip_msg(codec, zi, stamp(i)))
        if i == 80:  # out of order: samples 60 (already processed) and 60.5 (never seen)
            tip_pub.publish(_tip_msg(codec, z[60], stamp(60)))
            tip_pub.publish(_tip_msg(codec, z[60], stamp(60) + int(dt_ns / 2)))
        if i % 16 == 0:
            ros.spin_for(0.004)
    ros.spin_until(lambda: len(probs) >= 5 * N and len(decs) >= 5, 30, "probabilities")
    last = {}

    def tip_stale():  # the tip stream is now silent: it turns STALE once > sensor_timeout_s
        for arr in diags:
            for st in arr.status:
                last[st.name] = st
        st = last.get("hums_mmae: input tip")
        return st is not None and diagnostics.level_of(st) == diagnostics.STALE

    ros.spin_until(tip_stale, 10, "the silent tip stream reported STALE")
    assert len(probs) == 5 * N and len(decs) == 5
    P = np.array([list(m.probabilities) for m in probs])
    assert np.isfinite(P).all() and np.allclose(P.sum(axis=1), 1.0)
    by_sample = {m.sample: m for m in probs}
    assert by_sample[10].channels_used == 5 and by_sample[20].channels_used == 5
    assert by_sample[11].channels_used == 6 and not by_sample[10].rejected
    assert decs[-1].final and decs[-1].identified_name == "baseline"
    val = last["hums_mmae: input validation"]
    assert diagnostics.level_of(val) == diagnostics.WARN
    counts = {kv.key: kv.value for kv in val.values}
    assert counts["wrong_length [count]"] == "1" and counts["unknown_channel [count]"] == "1"
    assert counts["wrong_frame [count]"] == "1" and counts["nonfinite_value [count]"] == "2"
    assert counts["duplicate_stamp [count]"] == "2"
    # the off-grid stamp 60.5 is out of order if sample 61 was already processed, else it is
    # dropped when its turn comes as off the sample grid: counted exactly once either way
    assert sum(int(counts.get(k, 0)) for k in ("out_of_order [count]", "off_grid [count]")) == 1
    assert diagnostics.level_of(last["hums_mmae: input tip"]) == diagnostics.STALE
    bank = last["hums_mmae: filter bank"]
    assert bank.hardware_id == "hums_mmae_bank"
    assert any(kv.key == "latency p99 [ms]" for kv in bank.values)
    assert node.stop() == 0, node.output()
    s = json.loads((tmp_path / "mmae.json").read_text())
    assert s["samples_processed"] == 5 * N and s["rejected"]["duplicate_stamp"] == 2


@pytest.mark.parametrize("intake_period_s", [0.0, 0.005], ids=["per_sample", "batched"])
def test_mmae_node_wakes_on_the_last_stream_and_takes_the_others(ros, spawn, tmp_path,
                                                                 warm_models, intake_period_s):
    """Only the last stream of the MMAE node's sensor list is executed, the others are taken when
    it arrives (per_sample), or every stream is taken by the intake timer (batched,
    intake_period_s): any publish order, a bad message on a taken stream and a silent last
    stream lose no sample and count every rejection."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import HypothesisProbabilities, Tacho
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.truth import simulate_truth

    sensors = SensorSet.from_names(["tip", "hub"], noise={"tip": 1e-3, "hub": 1e3})
    rec = simulate_truth(RotorParams.load(), None, sensors, n_runs=1, n_revs=3, seed=4)
    z, dt_ns = rec.z[0], float(rec.t_s[1] * 1e9)
    codec = sm.SensorCodec.from_sensor_set(sensors)
    probs = _collect(ros, HypothesisProbabilities, system_topics.PROB_TOPIC, system_topics.qos("stream"))
    node = spawn("hums_mmae.nodes.mmae_node", {"sensors": ["tip", "hub"], "hub_sigma": 1e3,
                                         "revs_per_run": 3, "sensor_timeout_s": 0.3,
                                         "intake_period_s": intake_period_s,
                                         "summary_path": str(tmp_path / "mmae.json")})
    node.wait_ready(300)
    pubs = {"tip": ros.node.create_publisher(JointState, "/hums/sensors/tip", system_topics.qos("sensor")),
            "hub": ros.node.create_publisher(WrenchStamped, "/hums/sensors/hub",
                                             system_topics.qos("sensor"))}
    tacho_pub = ros.node.create_publisher(Tacho, system_topics.TACHO_TOPIC, system_topics.qos("sensor"))
    assert discovery.wait_for_matched(ros.node, ros.executor,
                               [(pubs["tip"], 1), (pubs["hub"], 1), (tacho_pub, 1)], 20)
    t0 = 7_000_000_000
    for i in range(3 * N):
        stamp = t0 + int(round(i * dt_ns))
        if i % N == 0:
            tacho_pub.publish(_tacho_msg(stamp, i, 3, dt_ns))
        msgs = dict((st.key, m) for st, m in codec.to_msgs(z[i], stamp))
        if i == 5:  # a wrong-length message on the taken stream (tip) before the good one
            bad = _tip_msg(sm.SensorCodec.from_sensor_set(SensorSet.from_names(
                ["tip"], noise={"tip": 1e-3})), z[i][:6], stamp)
            bad.position = list(bad.position)[:5]
            pubs["tip"].publish(bad)
        if i < N:          # revolution 0: the truth's order (tip, then the last stream hub)
            order = ["tip", "hub"]
        elif i < 2 * N:    # revolution 1: the last stream first
            order = ["hub", "tip"]
        else:              # revolution 2: the last stream silent
            order = ["tip"]
        for k in order:
            pubs[k].publish(msgs[k])
        if i % 16 == 0:
            ros.spin_for(0.004)
    ros.spin_until(lambda: len(probs) >= 3 * N, 30, "probabilities")
    ros.spin_for(0.5)
    assert len(probs) == 3 * N  # every sample, once
    assert sorted(m.sample for m in probs) == list(range(3 * N))
    used = {m.sample: m.channels_used for m in probs}
    assert all(used[i] == 12 for i in range(2 * N))  # revolutions 0 and 1: both streams
    assert all(used[i] == 6 for i in range(2 * N + 5, 3 * N))  # hub silent: tip alone
    assert node.stop() == 0, node.output()
    s = json.loads((tmp_path / "mmae.json").read_text())
    assert s["received"]["tip"] == 3 * N + 1 and s["received"]["hub"] == 2 * N
    assert s["rejected"].get("wrong_length") == 1 and s["samples_processed"] == 3 * N
    assert "hub" in s["silent_streams"]


def test_ground_station_restart_no_loss_no_double_count(ros, spawn, tmp_path):
    from hums_interfaces.msg import GroundStationVerdict, RevolutionDecision

    verdicts = _collect(ros, GroundStationVerdict, system_topics.VERDICT_TOPIC, system_topics.qos("verdict"))
    dec_pub = ros.node.create_publisher(RevolutionDecision, system_topics.DECISION_TOPIC, system_topics.qos("latched"))
    names = ["baseline", "pitch_link", "lag_damper", "pitch_bearing", "moisture"]

    def final(run, detected):
        m = RevolutionDecision(run=run, revolution=4, hypothesis_names=names, final=True,
                               identified_index=2 if detected else 0, detected=detected,
                               identified_name="lag_damper" if detected else "baseline",
                               fitness=[0.0, 0.0, 1.0, 0.0, 0.0] if detected else
                               [1.0, 0.0, 0.0, 0.0, 0.0])
        sm.ns_to_time(10**9 * (run + 1), m.header.stamp)
        m.header.frame_id = "rotor_shaft"
        return m

    params = {"db_path": str(tmp_path / "gs.sqlite"), "experiment": "t", "n_runs": 4,
              "n_detect": 3, "summary_path": str(tmp_path / "gs.json"), "verdict_mode": "n_of_nd"}
    gs1 = spawn("hums_mmae.nodes.ground_station_node", params, name="gs1").wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(dec_pub, 1)], 20)
    dec_pub.publish(final(0, True))
    dec_pub.publish(final(1, False))
    ros.spin_until(lambda: verdicts and verdicts[-1].runs_counted == 2, 20, "2 runs counted")
    gs1.stop(signal.SIGKILL)  # crash mid-flight
    dec_pub.publish(final(2, True))  # decided while the ground station is down
    gs2 = spawn("hums_mmae.nodes.ground_station_node", params, name="gs2").wait_ready(60)
    ros.spin_until(lambda: verdicts and verdicts[-1].runs_counted == 3, 20, "resumed count")
    dec_pub.publish(final(3, True))
    ros.spin_until(lambda: verdicts[-1].complete, 20, "verdict")
    v = verdicts[-1]
    assert (v.runs_counted, v.detections, v.decision_name) == (4, 3, "damage")
    assert v.decision == GroundStationVerdict.DECISION_DAMAGE
    assert (v.n_runs_required, v.n_detect_threshold) == (4, 3)
    assert gs2.stop() == 0
    s = json.loads((tmp_path / "gs.json").read_text())
    assert [r["run"] for r in s["runs"]] == [0, 1, 2, 3]  # each run once
    assert s["counts"]["duplicates ignored [count]"] >= 2  # the history re-delivered on restart


def test_mmae_node_one_future_stamp_does_not_blind_it_and_blindness_is_an_error(
        ros, spawn, tmp_path, warm_models):
    """Issue 16: one tip message stamped +3600 s on the sample grid used to move the aligner's
    last released stamp forward, so every later sample was dropped as out_of_order (781 of
    3840 processed in a 6-run flight). Now it is "implausible_stamp" and all 3 runs are
    decided. Then a stream the node cannot use (every stamp already processed: e.g. an old bag
    replayed into it) for over a revolution is ERROR on /diagnostics, naming the reason."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import HypothesisProbabilities, RevolutionDecision, Tacho
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.truth import simulate_truth

    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    runs = 3
    rec = simulate_truth(RotorParams.load(), None, sensors, n_runs=runs, seed=4)
    dt_ns = float(rec.t_s[1] * 1e9)
    codec = sm.SensorCodec.from_sensor_set(sensors)
    probs = _collect(ros, HypothesisProbabilities, system_topics.PROB_TOPIC,
                     system_topics.qos("stream"))
    decs = _collect(ros, RevolutionDecision, system_topics.DECISION_TOPIC,
                    system_topics.qos("latched"))
    diags = _collect(ros, DiagnosticArray, system_topics.DIAG_TOPIC,
                     system_topics.qos("diagnostics"))
    node = spawn("hums_mmae.nodes.mmae_node", {"diagnostics_period_s": 0.2,
                                               "summary_path": str(tmp_path / "mmae.json")})
    node.wait_ready(300)
    tip_pub = ros.node.create_publisher(JointState, "/hums/sensors/tip",
                                        system_topics.qos("sensor"))
    tacho_pub = ros.node.create_publisher(Tacho, system_topics.TACHO_TOPIC,
                                          system_topics.qos("sensor"))
    assert discovery.wait_for_matched(ros.node, ros.executor, [(tip_pub, 1), (tacho_pub, 1)], 20)
    t0 = 5_000_000_000
    future = int(round(3600e9 / dt_ns))  # samples: +3600 s, on the grid

    def stamp(i):
        return t0 + int(round(i * dt_ns))

    n = runs * 5 * N
    for i in range(n):
        if i % N == 0:
            tacho_pub.publish(_tacho_msg(stamp(i), i, 5, dt_ns))
        tip_pub.publish(_tip_msg(codec, rec.z[i // (5 * N), i % (5 * N)], stamp(i)))
        if i == 200:
            tip_pub.publish(_tip_msg(codec, rec.z[0, 0], stamp(i + future)))
        if i % 16 == 0:
            ros.spin_for(0.004)
    ros.spin_until(lambda: len(probs) >= n and sum(d.final for d in decs) >= runs, 60,
                   "every sample processed")
    assert len(probs) == n and sum(d.final for d in decs) == runs
    # blind: a second copy of run 0 at about 1x, every stamp already processed (until the
    # status says so; a loaded machine may take a few status periods)
    def bank_status():
        last = {}
        for arr in diags:
            for st in arr.status:
                last[st.name] = st
        return last["hums_mmae: filter bank"]

    n_before = len(diags)
    for i in range(5 * N):
        tip_pub.publish(_tip_msg(codec, rec.z[0, i], stamp(i)))
        ros.spin_for(dt_ns / 1e9)
        if i > N and len(diags) > n_before and \
                diagnostics.level_of(bank_status()) == diagnostics.ERROR:
            break
    bank = bank_status()
    assert diagnostics.level_of(bank) == diagnostics.ERROR, bank.message
    assert "no sample processed" in bank.message and "duplicate_stamp" in bank.message
    assert node.stop() == 0, node.output()
    s = json.loads((tmp_path / "mmae.json").read_text())
    assert s["samples_processed"] == n and s["rejected"]["implausible_stamp"] == 1
    assert "out_of_order" not in s["rejected"]


def test_mmae_node_probabilities_every_k_samples(ros, spawn, tmp_path, warm_models):
    """probabilities_every = 8: the probabilities of samples 0, 8, 16, ... of a run only; the
    bank still takes every sample and every revolution's decision is published."""
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import HypothesisProbabilities, RevolutionDecision, Tacho
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.truth import simulate_truth

    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(), None, sensors, n_runs=1, n_revs=2, seed=6)
    z, dt_ns = rec.z[0], float(rec.t_s[1] * 1e9)
    codec = sm.SensorCodec.from_sensor_set(sensors)
    probs = _collect(ros, HypothesisProbabilities, system_topics.PROB_TOPIC,
                     system_topics.qos("stream"))
    decs = _collect(ros, RevolutionDecision, system_topics.DECISION_TOPIC,
                    system_topics.qos("latched"))
    node = spawn("hums_mmae.nodes.mmae_node", {"sensors": ["tip"], "revs_per_run": 2,
                                               "probabilities_every": 8,
                                               "summary_path": str(tmp_path / "mmae.json")})
    node.wait_ready(300)
    pub = ros.node.create_publisher(JointState, "/hums/sensors/tip", system_topics.qos("sensor"))
    tacho_pub = ros.node.create_publisher(Tacho, system_topics.TACHO_TOPIC,
                                          system_topics.qos("sensor"))
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 1), (tacho_pub, 1)], 20)
    t0 = 9_000_000_000
    for i in range(2 * N):
        stamp = t0 + int(round(i * dt_ns))
        if i % N == 0:
            tacho_pub.publish(_tacho_msg(stamp, i, 2, dt_ns))
        for _, m in codec.to_msgs(z[i], stamp):
            pub.publish(m)
        if i % 16 == 0:
            ros.spin_for(0.004)
    ros.spin_until(lambda: len(decs) >= 2, 30, "decisions")
    ros.spin_for(0.5)
    assert sorted(m.sample for m in probs) == list(range(0, 2 * N, 8))
    assert [m.revolution for m in decs] == [0, 1] and decs[-1].final
    assert node.stop() == 0, node.output()
    s = json.loads((tmp_path / "mmae.json").read_text())
    assert s["samples_processed"] == 2 * N
