"""Stopping nodes at any moment (issue 29.5): an MMAE node SIGTERMed in the middle of a flight
whose truth keeps streaming exits at once (what was sent before the signal processed, what
came after it counted and left, its last decision published); a ground station waiting for
its verdict's subscribers serves its parameters and stops at once."""

import json
import signal
import time

import pytest
from test_node_parameters import AT_ONCE_S, ParamClient, _stop_timed

from hums_runtime import system_topics


@pytest.mark.ros
def test_mmae_node_stops_at_once_while_its_inputs_flow(ros, spawn, tmp_path, warm_models):
    """A truth node at 1x that never stops; the MMAE node gets SIGTERM mid-run. Before this the
    node took every message until none came for 0.3 s, up to its 10 s bound: 10-12 s."""
    from hums_interfaces.msg import RevolutionDecision

    decs = []
    ros.node.create_subscription(RevolutionDecision, system_topics.DECISION_TOPIC, decs.append,
                                 system_topics.qos("latched"))
    mm = spawn("hums_mmae.nodes.mmae_node", {
        "sensors": ["tip"], "summary_path": str(tmp_path / "mmae.json")}).wait_ready(120)
    truth = spawn("hums_truth.truth_node", {"sensors": ["tip"], "n_runs": 0,
                                            "real_time_factor": 1.0, "min_subscribers": 1})
    # mid-run: a few revolutions decided, the flight going on
    ros.spin_until(lambda: len(decs) >= 3, 90, "three revolutions decided")
    assert truth.proc.poll() is None and mm.proc.poll() is None
    took = _stop_timed(mm, signal.SIGTERM)
    ros.spin_for(0.5)  # the last decisions in flight to the harness
    out = mm.output()
    assert truth.proc.poll() is None, "the truth was still streaming"
    assert truth.stop(signal.SIGTERM) == 0, truth.output()[-2000:]
    print(f"SIGTERM to an MMAE node whose inputs flow: exit {took:.3f} s after the signal")
    assert mm.proc.returncode == 0, out[-3000:]
    s = json.loads((tmp_path / "mmae.json").read_text())
    stop = s["stop"]
    assert stop["signal"] == "SIGTERM"
    assert stop["left_after_signal"] >= 1, stop  # the truth went on: something came after it
    assert "queued input messages (sent before the stop) processed" in out
    # every decision the node published reached its subscriber, the last one included
    assert s["published"][system_topics.DECISION_TOPIC] == len(decs) >= 3
    # in order; a node behind its inputs (a loaded machine) decides past a run's end before the
    # stop, so the order is (run, revolution), not the revolution alone
    order = [(d.run, d.revolution) for d in decs]
    assert order == sorted(order)
    assert took < AT_ONCE_S, f"{took:.2f} s from the signal to the exit"


@pytest.mark.ros
def test_ground_station_serves_parameters_and_stops_at_once_while_waiting(ros, spawn, tmp_path):
    """Its periodic statuses are held until it is ready (a status published before the
    recorder matched would be published and never recorded)."""
    from diagnostic_msgs.msg import DiagnosticArray

    diags = []
    ros.node.create_subscription(DiagnosticArray, system_topics.DIAG_TOPIC, diags.append,
                                 system_topics.qos("diagnostics"))
    gs = spawn("hums_mmae.nodes.ground_station_node", {
        "min_subscribers": 3, "db_path": str(tmp_path / "gs.sqlite"), "verdict_mode": "n_of_nd",
        "n_runs": 3, "n_detect": 2, "diagnostics_period_s": 0.2,
        "summary_path": str(tmp_path / "gs.json")})
    pc = ParamClient(ros, "hums_ground_station")
    pc.wait(60)
    end = time.monotonic() + 60
    while "waiting for 3 subscribers of the verdict" not in gs.output():
        assert time.monotonic() < end and gs.proc.poll() is None, gs.output()[-2000:]
        ros.spin_for(0.1)
    assert pc.get("min_subscribers") == [3]  # answered during the wait
    ros.spin_for(1.0)  # five of its diagnostics periods
    assert not any(st.name.startswith("hums_ground_station") for a in diags for st in a.status)
    took = _stop_timed(gs, signal.SIGTERM)
    print(f"SIGTERM to a ground station waiting for subscribers: exit {took:.3f} s")
    assert gs.proc.returncode == 0 and not gs.ready.is_set(), gs.output()[-2000:]
    assert not (tmp_path / "gs.json").exists()  # stopped before its start: no summary
    assert took < AT_ONCE_S, f"{took:.2f} s from the signal to the exit"
