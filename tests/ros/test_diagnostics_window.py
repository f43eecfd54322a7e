"""Diagnostics that describe a recent window and a monitor screen that cannot be misread
(issue 16 item 7), without ROS traffic."""

import collections
from types import SimpleNamespace

from hums_runtime import diagnostics


def test_mmae_validation_warn_describes_the_recent_window():
    """One bad input latched "input validation" at WARN for the rest of the flight; now it is
    WARN while rejections happened within diagnostics_window_s."""
    from hums_mmae.nodes import mmae_node

    clock = [100.0]  # the node's time (hums_runtime.sim_time.clock_s: /clock under use_sim_time)
    node = SimpleNamespace(_window_marks={}, _window_start=100.0, _clock_s=lambda: clock[0],
                           p={"diagnostics_window_s": 10.0})
    recent = lambda total: mmae_node.MMAENode._recent(node, "validation", total)  # noqa: E731
    clock[0] = 101.0
    assert recent(1) == 1  # the bad input: within the window
    for t in range(102, 111):
        clock[0] = float(t)
        assert recent(1) == 1  # still within 10 s of it
    clock[0] = 112.0
    assert recent(1) == 0  # a window later: OK again
    clock[0] = 113.0
    assert recent(4) == 3  # three new ones
    clock[0] = 124.0
    assert recent(4) == 0


def _state_with(now):
    from hums_mmae.tools import monitor

    st = monitor.MonitorState()
    st.t_start = now - 60
    st.diagnostics = {"hums_recorder: bag": (diagnostics.OK, "recording bag", {}),
                      "hums_mmae: filter bank": (diagnostics.OK, "run 2 rev 3", {})}
    st.diag_seen = {"hums_recorder: bag": now - 10.0, "hums_mmae: filter bank": now - 0.5}
    return st


def test_monitor_shows_a_status_its_node_stopped_sending_as_stale():
    from hums_mmae.tools import monitor

    now = 1000.0
    st = _state_with(now)
    s = st.statuses(now)
    assert s["hums_mmae: filter bank"] == (diagnostics.OK, "run 2 rev 3")
    lv, msg = s["hums_recorder: bag"]
    assert lv == diagnostics.STALE and "no update for 10 s" in msg and "OK recording" in msg
    assert "STALE" in monitor.render(st, now, color=False)


def test_monitor_final_screen_says_the_bars_are_the_last_sample():
    from hums_mmae.tools import monitor

    now = 1000.0
    st = _state_with(now)
    text = monitor.render(st, now, color=False)
    assert "no /hums/mmae/probabilities received yet" in text  # not "no data yet"
    st.totals = collections.Counter({"/hums/sensors/tip": 640})
    assert "640 messages on other topics" in monitor.render(st, now, color=False)
    st.probabilities = SimpleNamespace(hypothesis_names=["baseline", "lag_damper"],
                                       probabilities=[0.2, 0.8], run=2, revolution=1, phase=7,
                                       rejected=False)
    st.last_prob_at = now - 5.0
    st.verdict = SimpleNamespace(runs_counted=2, n_runs_required=3, detections=2,
                                 n_detect_threshold=2, decision_name="damage", complete=True)
    text = monitor.render(st, now, color=False)
    assert "LAST sample received, 5 s ago" in text and "not flown to its end" in text
    st.last_prob_at = now - 0.1
    assert "LAST sample" not in monitor.render(st, now, color=False)


def test_monitor_counts_a_message_of_another_definition_instead_of_crashing():
    """A replayed older bag's verdict does not fit this build's GroundStationVerdict: the
    dashboard keeps its last verdict, counts the message per topic and says so."""
    from hums_mmae.tools import monitor
    from hums_runtime import system_topics

    now = 1000.0
    st = _state_with(now)

    def deserialize(raw, topic):
        raise RuntimeError("Fast CDR exception deserializing message")

    st.latest_raw[system_topics.VERDICT_TOPIC] = b"\x00\x01"
    st.pending_diag.append(b"\x00\x01")
    st.decode(deserialize)
    assert st.verdict is None
    assert st.undecodable == {system_topics.VERDICT_TOPIC: 1, system_topics.DIAG_TOPIC: 1}
    text = monitor.render(st, now, color=False)
    assert "another definition of its type" in text
    assert st.as_dict(now)["undecodable"][system_topics.VERDICT_TOPIC] == 1
