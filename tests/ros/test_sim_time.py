"""Simulated time end to end (issue 29.3): `hums replay --clock` of the shipped sample flight into
an MMAE node, a ground station and a recorder, all started with use_sim_time:=true. The MMAE
node's diagnostics come at the bag's rate (one per diagnostics period of the bag's time, at a
quarter of real time one per period / 0.25 of wall time), stamped with the bag's time; its input
rates are per second of the bag; its decisions come at the bag's revolution rate and carry the
bag's stamps; the ground station's statuses are stamped with the bag's time too, and the
recorder's log times are the bag's."""

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.tools import bagio
from hums_runtime import diagnostics, system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample_flight"
TIP = "/hums/sensors/tip"
RATE = 0.25  # the replay's time scale: the bag's time runs at a quarter of the wall's
PERIOD = 0.25  # the MMAE node's diagnostics period, s of its (the bag's) time


def _timed(ros, cls, topic, qos):
    got = []
    ros.node.create_subscription(cls, topic, lambda m: got.append((time.time_ns(), m)), qos)
    return got


def _sample_params() -> dict:
    """The flown bank of the sample flight, from its own /hums/mmae/config."""
    (_, cfg), = bagio.load_messages(SAMPLE, [system_topics.MMAE_CONFIG_TOPIC])[
        system_topics.MMAE_CONFIG_TOPIC]
    p = json.loads(cfg.data)["params"]
    return {k: p[k] for k in ("sensors", "tip_sigma", "hypotheses", "level", "samples_per_rev",
                              "revs_per_run", "p_min", "gains", "sensor_timeout_s")}


def test_mmae_node_runs_on_the_replayed_bags_clock(ros, spawn, tmp_path, warm_models):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from hums_interfaces.msg import RevolutionDecision

    stamps = sorted(sm.time_to_ns(m.header.stamp) for _, m in
                    bagio.load_messages(SAMPLE, [TIP])[TIP])
    decs = _timed(ros, RevolutionDecision, system_topics.DECISION_TOPIC,
                  system_topics.qos("latched"))
    diags = _timed(ros, DiagnosticArray, system_topics.DIAG_TOPIC, system_topics.qos("diagnostics"))
    clock = _timed(ros, Clock, "/clock", QoSProfile(depth=1,
                                                    reliability=ReliabilityPolicy.BEST_EFFORT))
    node = spawn("hums_mmae.nodes.mmae_node", {**_sample_params(), "use_sim_time": True,
                                               "diagnostics_period_s": PERIOD,
                                               "diagnostics_window_s": 1.0})
    gs = spawn("hums_mmae.nodes.ground_station_node", {
        "use_sim_time": True, "db_path": str(tmp_path / "gs.sqlite"), "experiment": "sim",
        "verdict_mode": "n_of_nd", "n_runs": 3, "n_detect": 2,
        "diagnostics_period_s": PERIOD}, name="gs")
    bag = tmp_path / "rerecorded"
    rec = spawn("hums_mmae.tools.recorder", {
        "use_sim_time": True, "bag_path": str(bag), "flush_period_s": 0.1,
        "topics": [system_topics.DECISION_TOPIC, system_topics.VERDICT_TOPIC]}, name="recorder")
    node.wait_ready(300)
    gs.wait_ready(60)
    rec.wait_ready(30)
    ros.spin_for(2.0)
    # no /clock yet: the node's time stands at 0 and its diagnostics timer does not fire (the
    # ROS convention; a wall-clock timer would have published 8 statuses by now)
    assert not [m for _, m in diags if m.status and m.status[0].name.startswith("hums_mmae")]
    rp = spawn("hums_mmae.tools.replay", extra_args=[
        str(SAMPLE), "--topics", TIP, system_topics.TACHO_TOPIC, "--rate", str(RATE),
        "--clock", "40", "--json"], name="replay")
    ros.spin_until(lambda: rp.proc.poll() is not None, 60, "the replay's end")
    assert rp.proc.returncode == 0, rp.output()
    ros.spin_until(lambda: len(decs) >= 15, 10, "the flight's 15 decisions")
    ros.spin_for(0.5)
    res = json.loads(rp.output()[rp.output().index("{"):])
    assert res["clock_published"] > 0 and res["published"][TIP] == len(stamps)
    assert node.stop(signal.SIGINT) == 0, node.output()
    assert gs.stop(signal.SIGINT) == 0, gs.output()
    assert rec.stop(signal.SIGINT) == 0, rec.output()

    # /clock: the bag's log time, advancing at RATE of the wall's
    log0 = next(bagio.read_bag(SAMPLE, [TIP, system_topics.TACHO_TOPIC])).log_time_ns
    wall0 = res["start_wall_ns"]
    clk = [(w, sm.time_to_ns(m.clock)) for w, m in clock if w >= wall0]
    slope = np.polyfit([w / 1e9 for w, _ in clk], [c / 1e9 for _, c in clk], 1)[0]
    assert abs(slope - RATE) < 0.02, slope
    assert clk[0][1] >= log0

    # the MMAE node's statuses during the replay: at the bag's rate, stamped with its time
    def statuses(prefix):
        return [(w, m) for w, m in diags if m.status and m.status[0].name.startswith(prefix)
                and wall0 <= w <= res["end_wall_ns"]]

    mine = statuses("hums_mmae")
    wall_span = (res["end_wall_ns"] - wall0) / 1e9
    # statuses in the bag's seconds replayed: 11 (on the wall's clock it would be 44); a node
    # starved of CPU (a loaded 2-core machine) skips periods, as rcl's timers do
    expected = wall_span * RATE / PERIOD
    assert 0.35 * expected <= len(mine) <= 1.3 * expected + 1, (len(mine), expected)
    st = np.array([sm.time_to_ns(m.header.stamp) for _, m in mine])
    gaps = np.diff(st) / 1e9
    assert gaps.min() >= 0.5 * PERIOD, gaps  # no burst (sim_time.periodic)
    assert PERIOD * 0.9 <= np.median(gaps) <= 2 * PERIOD, gaps  # one per period of the bag
    # each stamp is the bag's time at its wall time (the clock's lag: a /clock period, 25 ms
    # of wall = 6 ms of the bag's, plus delivery)
    for w, s in zip([w for w, _ in mine], st):
        assert abs((s - log0) - (w - wall0) * RATE) < 0.08e9, (s - log0, (w - wall0) * RATE)
    assert st[0] >= log0 and st[-1] <= stamps[-1] + 1e9
    ground = statuses("hums_ground_station")  # the ground station's, on the same clock
    assert 0.35 * expected <= len(ground) <= 1.3 * expected + 1, (len(ground), expected)
    for w, m in ground:
        s = sm.time_to_ns(m.header.stamp)
        assert abs((s - log0) - (w - wall0) * RATE) < 0.08e9, (s - log0, (w - wall0) * RATE)
    # the input rate is per second of the bag: the sample rate of the flight
    sample_hz = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    rates = []
    for _, m in mine:
        for s in m.status:
            if s.name.endswith("input tip") and diagnostics.level_of(s) == diagnostics.OK:
                kv = {k.key: k.value for k in s.values}
                if float(kv["received [count]"]) > 0 and kv["rate [Hz]"] != "nan":
                    rates.append(float(kv["rate [Hz]"]))  # (nan: the first after /clock began)
    # (on the wall's clock: a quarter of it)
    assert rates and np.median(rates) == pytest.approx(sample_hz, rel=0.3), (rates, sample_hz)

    # decisions: every revolution of the bag, at its revolution rate, with the bag's stamps
    assert len(decs) == 15
    dstamps = [sm.time_to_ns(m.header.stamp) for _, m in decs]
    assert all(stamps[0] <= s <= stamps[-1] for s in dstamps)
    rev_s = (stamps[-1] - stamps[0]) / 1e9 / 15
    wall_gaps = np.diff([w for w, _ in decs]) / 1e9
    assert np.median(wall_gaps) == pytest.approx(rev_s / RATE, rel=0.35), (wall_gaps, rev_s)

    # the recorder on the same clock: each decision logged at the bag's time when it was taken,
    # after its stamp (less the clock's lag, a 25 ms wall period: 6 ms of the bag's) and within
    # the clock's range, not at the wall time of the replay (hours, or at least minutes, after
    # the bag's)
    logged = bagio.load_messages(bag, [system_topics.DECISION_TOPIC])[system_topics.DECISION_TOPIC]
    assert len(logged) == 15
    last_clock = max(c for _, c in clk)
    for t_log, m in logged:
        stamp = sm.time_to_ns(m.header.stamp)
        assert stamp - 0.05e9 <= t_log <= last_clock, (t_log - stamp, last_clock - t_log)


def test_truth_node_stamps_its_flight_on_the_clock(ros, spawn, tmp_path, warm_models):
    """A truth node with use_sim_time waits for /clock, then stamps its flight from the node's
    time (the clock here: 1000 s after the epoch, advancing at a tenth of the wall's), and its
    statuses carry that time; without /clock it publishes nothing."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from hums_interfaces.msg import Tacho

    tip = _timed(ros, JointState, TIP, system_topics.qos("sensor"))
    tacho = _timed(ros, Tacho, system_topics.TACHO_TOPIC, system_topics.qos("sensor"))
    diags = _timed(ros, DiagnosticArray, system_topics.DIAG_TOPIC, system_topics.qos("diagnostics"))
    t = spawn("hums_truth.truth_node", {"use_sim_time": True, "sensors": ["tip"], "n_runs": 1,
                                        "real_time_factor": 5.0,
                                        "min_subscribers": 1, "diagnostics_period_s": 0.2})
    ros.spin_for(3.0)
    assert not tip and t.proc.poll() is None  # no clock, no flight
    pub = ros.node.create_publisher(Clock, "/clock", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    c0, w0, msg = 1000 * 10**9, time.monotonic(), Clock()

    def tick():
        msg.clock.sec, msg.clock.nanosec = divmod(c0 + round((time.monotonic() - w0) * 0.1e9),
                                                  10**9)
        pub.publish(msg)
    ros.node.create_timer(0.025, tick)
    ros.spin_until(lambda: t.proc.poll() is not None and len(tip) >= 5 * 128, 90,
                   "the truth's flight")
    assert t.stop() == 0, t.output()
    assert len(tip) == 5 * 128
    first = sm.time_to_ns(tip[0][1].header.stamp)
    assert c0 <= first <= c0 + 5 * 10**9, first  # the clock's time, not the wall's (1.8e18 ns)
    # the tacho's pre-roll (160 revolutions, ~37 s, docs/ros.md) from that first sample back
    history = [sm.time_to_ns(m.header.stamp) for _, m in tacho if m.run == sm.TACHO_HISTORY_RUN]
    assert len(history) == 160 and first - 60 * 10**9 < history[0] < history[-1] < first
    mine = [m for _, m in diags if m.status and m.status[0].name.startswith("hums_truth")]
    assert mine and all(c0 <= sm.time_to_ns(m.header.stamp) <= c0 + 60 * 10**9 for m in mine)
