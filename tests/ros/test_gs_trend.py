"""The ground station's severity trend and maintenance advisory (issue 31 items 3, 5; docs/method.md
4.3, E21, E24-E26) over real rclpy topics.

A short campaign of flights (two runs each, flight hours on every estimate) is published as the
MMAE node publishes them (hums_interfaces/SeverityEstimate: each run's log-likelihood profile on
its sub-bank's grid, here the Gaussian profile of a run whose estimate scatters by sd about the
growth law's change): a pitch link losing stiffness linearly from 20 h to the 30 % limit at 120 h
raises one advisory (hums_interfaces/MaintenanceAdvisory, in the report's words) well before the
limit, its predicted time to the limit bracketing the truth; a healthy aircraft's campaign raises
none. The flights' estimates sum their runs' profiles (E21 over the flight); a flight without an
hour meter is put at the previous flight's hours plus its recorded duration."""

import dataclasses
import json
import math

import numpy as np
import pytest

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_mmae.nodes import ground_station_params as gsp
from hums_mmae.nodes import ground_station_store as gs
from hums_mmae.nodes import ground_station_trend as gt
from hums_runtime import diagnostics, discovery, parameters, system_topics
from hums_sensors import messages as sm

GRID = sv.change_grid("pitch_link", 0.20)      # the level-3 bank's grid: 0 .. 40 % in 9 points
SD = 0.01                                      # each run's posterior sd (1 % stiffness)
ONSET_H, LIMIT_H, LIMIT = 20.0, 120.0, 0.30


def _profile(c_hat):
    return [-0.5 * ((c - c_hat) / SD) ** 2 for c in GRID]


def _campaign(growing: bool, hours, seed: int = 3):
    """(flight_id, hours, run, change estimate) of two runs per flight."""
    rng = np.random.default_rng(seed)
    rate = LIMIT / (LIMIT_H - ONSET_H)
    out = []
    for i, h in enumerate(hours):
        true = rate * max(h - ONSET_H, 0.0) if growing else 0.0
        for run in range(2):
            out.append((f"flight{i:03d}", float(h), run, true + SD * rng.normal()))
    return out


def _message(flight_id, hours, run, c_hat, k):
    from hums_interfaces.msg import SeverityEstimate

    m = SeverityEstimate(run=run, aircraft="", flight_id=flight_id, flight_hours=hours,
                         flight_elapsed_s=60.0 * (run + 1), fault="pitch_link", identified=True,
                         parameter="pitch_link_stiffness", quantity="pitch link stiffness loss",
                         unit="%", estimate=100 * c_hat, lower=100 * (c_hat - 1.64 * SD),
                         upper=100 * (c_hat + 1.64 * SD), level=0.9, change=c_hat,
                         change_lower=c_hat - 1.64 * SD, change_upper=c_hat + 1.64 * SD,
                         change_sd=SD, grid_changes=list(GRID),
                         log_likelihood_profile=_profile(c_hat), samples_used=640)
    sm.ns_to_time(10**9 * (k + 1), m.header.stamp)
    m.header.frame_id = "rotor_shaft"
    return m


def _fly_campaign(ros, spawn, tmp_path, growing):
    from hums_interfaces.msg import MaintenanceAdvisory, SeverityEstimate

    advisories = []
    ros.node.create_subscription(MaintenanceAdvisory, system_topics.ADVISORY_TOPIC,
                                 advisories.append, system_topics.qos("verdict"))
    pub = ros.node.create_publisher(SeverityEstimate, system_topics.SEVERITY_TOPIC,
                                    system_topics.qos("latched"))
    gs_node = spawn("hums_mmae.nodes.ground_station_node", {
        "db_path": str(tmp_path / "gs.sqlite"), "verdict_mode": "n_of_nd",
        "summary_path": str(tmp_path / "gs.json")}).wait_ready(60)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 1)], 20)
    from diagnostic_msgs.msg import DiagnosticArray

    stored = []

    def on_diag(msg):
        for st in msg.status:
            if st.name.endswith(": trend"):
                vals = {kv.key: kv.value for kv in st.values}
                stored.append(int(vals.get("severity stored [count]", "0")))
    ros.node.create_subscription(DiagnosticArray, system_topics.DIAG_TOPIC, on_diag,
                                 system_topics.qos("diagnostics"))
    campaign = _campaign(growing, np.arange(2.0, 92.0, 3.0))
    for k, row in enumerate(campaign):
        pub.publish(_message(*row, k))
        ros.spin_for(0.02)
    # each estimate is tracked as it arrives (~0.15 s each here): wait until all are
    ros.spin_until(lambda: stored and stored[-1] == len(campaign), 120, "every estimate stored")
    ros.spin_for(1.0)
    assert gs_node.stop() == 0
    return advisories, json.loads((tmp_path / "gs.json").read_text()), campaign


def test_a_growing_fault_raises_an_advisory_before_its_limit(ros, spawn, tmp_path):
    advisories, summary, campaign = _fly_campaign(ros, spawn, tmp_path, growing=True)
    assert summary["trend_counts"]["severity stored [count]"] == len(campaign)
    state = summary["trend"]["pitch_link"]["state"]
    assert state["flights"] == len(campaign) // 2 and state["advisory"]
    assert advisories, "no advisory published"
    first = advisories[0]
    assert (first.fault, first.unit, first.limit) == ("pitch_link", "%", pytest.approx(30.0))
    t_a = first.advisory_flight_hours
    assert first.flight_hours == t_a and t_a < LIMIT_H - 0.2 * (LIMIT_H - ONSET_H)   # in time
    assert first.hours_to_limit_lower <= first.hours_to_limit <= first.hours_to_limit_upper
    assert first.hours_to_limit <= 70.0 and first.p_growing >= 0.99
    # the hinge (E32-E33: flat flights, then growth from an estimated onset) advises soon after
    # the onset, its rate still uncertain (measured: +3.8 % per 10 h for 3 at 3.9 %), the true
    # time left inside its 90 % interval; the straight line of E24 alone lagged the law (at
    # 86 h: 15.1 % for 19.8 %, 67 h (53-88 h) predicted where 34 h were left)
    rate = 10 * 100 * LIMIT / (LIMIT_H - ONSET_H)                    # 3 % per 10 h
    assert 0.5 * rate < first.rate_per_10h < 2.0 * rate
    assert first.hours_to_limit_lower <= LIMIT_H - t_a <= first.hours_to_limit_upper
    # the latest flight's prediction follows the law (replicated offline: 20.6 % for 20.7 %,
    # 3.0 % per 10 h, 32 h (28-37 h) where 31 h are left)
    last = advisories[-1]
    true_now = 100 * LIMIT * (last.flight_hours - ONSET_H) / (LIMIT_H - ONSET_H)
    left = LIMIT_H - last.flight_hours
    assert 0.85 * true_now < last.severity < 1.15 * true_now
    assert 0.8 * rate < last.rate_per_10h < 1.25 * rate
    assert last.hours_to_limit_lower <= left <= last.hours_to_limit_upper
    assert abs(last.hours_to_limit - left) < 0.25 * left
    assert first.text.startswith("pitch_link: pitch link stiffness loss ")
    assert "% per 10 h; reaches the 30.0 % limit in " in first.text and " h (" in first.text
    # published again after every later flight, the prediction updated; the report's line
    assert len(advisories) == state["flights"] - int((t_a - 2.0) / 3.0)
    assert summary["advisories"] == [summary["trend"]["pitch_link"]["text"]]


def test_a_healthy_aircraft_raises_none(ros, spawn, tmp_path):
    advisories, summary, campaign = _fly_campaign(ros, spawn, tmp_path, growing=False)
    assert summary["trend_counts"]["severity stored [count]"] == len(campaign)
    assert not advisories and summary["advisories"] == []
    assert not summary["trend"]["pitch_link"]["state"]["advisory"]


def _row(flight, run, stamp, c_hat, hours=None, elapsed=60.0):
    return gs.SeverityRow(stamp, run, "pitch_link", flight, hours, elapsed, True, c_hat, SD,
                          tuple(GRID), tuple(_profile(c_hat)), 0, 640)


def test_a_flights_estimate_sums_its_runs_profiles_and_hours_default_to_recorded_time():
    rows = [_row("a", 0, 1, 0.10, elapsed=1800.0), _row("a", 1, 2, 0.12, elapsed=3600.0),
            _row("b", 0, 3, 0.11, hours=None, elapsed=5400.0),
            _row("c", 0, 4, 0.13, hours=50.0)]
    flights = gt.flights_of(rows, "pitch_link")
    assert [f.flight_id for f in flights] == ["a", "b", "c"] and flights[0].runs == 2
    # no hour meter: 1 h (flight a's recorded time), then + 1.5 h; the hour meter wins
    assert [f.hours for f in flights] == pytest.approx([1.0, 2.5, 50.0])
    both = sv.estimate("pitch_link", np.add(_profile(0.10), _profile(0.12)), GRID)[0]
    assert flights[0].estimate.change == pytest.approx(both.change)
    assert flights[0].estimate.change == pytest.approx(0.11, abs=2e-3)
    assert flights[0].estimate.sd == pytest.approx(SD / math.sqrt(2), rel=0.05)


def test_a_flights_outlying_run_is_tempered_with_e49():
    """trend_flight_combination huber (E49): a flight of five runs at 10 % and one at 30 %
    stiffness loss reads near 10 % with the outlier tempered (the flight flagged), where E21's
    sum (the default) is pulled up; a flight of one run is that run."""
    rows = [_row("a", r, r, 0.10 + 0.2 * SD * (r - 2), hours=2.0) for r in range(5)]
    rows += [_row("a", 5, 5, 0.30, hours=2.0), _row("b", 0, 6, 0.12, hours=4.0)]
    p = parameters.validate_params(gsp.PARAMS, {"trend_flight_combination": "huber"})
    huber = gt.settings_from_params(p)
    assert huber.flight_combination == "huber" and huber.huber_threshold == 2.0
    summed, robust = gt.flights_of(rows, "pitch_link"), gt.flights_of(rows, "pitch_link", huber)
    assert summed[0].down_weighted == 0 and robust[0].down_weighted == 1
    assert abs(robust[0].estimate.change - 0.10) < 0.5 * abs(summed[0].estimate.change - 0.10)
    assert robust[1].estimate.change == pytest.approx(summed[1].estimate.change)
    assert robust[1].down_weighted == 0
    with pytest.raises(parameters.ParameterError, match="'trend_huber_threshold'"):
        parameters.validate_params(gsp.PARAMS, {"trend_huber_threshold": 0.5})
    with pytest.raises(parameters.ParameterError, match="'trend_flight_combination'"):
        parameters.validate_params(gsp.PARAMS, {"trend_flight_combination": "median"})


def test_limits_are_validated_parameters_whose_defaults_are_the_cores():
    p = parameters.validate_params(gsp.PARAMS, {})
    assert gt.limits_from_params(p) == pytest.approx(tr.default_limits())
    for name, bad in (("limit_pitch_link", 120.0), ("limit_pitch_bearing", 0.5),
                      ("trend_growth_probability", 1.0), ("trend_min_flights", 0)):
        with pytest.raises(parameters.ParameterError, match=f"'{name}'"):
            parameters.validate_params(gsp.PARAMS, {name: bad})


def test_a_campaign_of_real_flights_raises_the_advisory(ros, spawn, tmp_path, warm_models):
    """The same through every node: five flights of the ideal truth, 10 flight hours apart, the
    pitch link's stiffness loss growing 5 % per 10 h (5 % at 10 h .. 25 % at 50 h, the 30 %
    limit at 60 h); each flight a new MMAE node (its hour meter in flight_hours) and truth
    node, one ground station for all. The MMAE node's estimates reach the ground station, whose
    trend raises the advisory at the fifth flight with the limit 10 h ahead."""
    from hums_interfaces.msg import MaintenanceAdvisory, SeverityEstimate

    advisories, estimates = [], []
    ros.node.create_subscription(MaintenanceAdvisory, system_topics.ADVISORY_TOPIC,
                                 advisories.append, system_topics.qos("verdict"))
    ros.node.create_subscription(SeverityEstimate, system_topics.SEVERITY_TOPIC,
                                 estimates.append, system_topics.qos("latched"))
    g = spawn("hums_mmae.nodes.ground_station_node", {
        "db_path": str(tmp_path / "gs.sqlite"), "verdict_mode": "n_of_nd",
        "summary_path": str(tmp_path / "gs.json")}, name="gs").wait_ready(60)
    for k, hours in enumerate((10.0, 20.0, 30.0, 40.0, 50.0)):
        # 'all': the early flights' small loss is decided healthy by the level-3 bank, and
        # the trend needs their estimates too
        mm = spawn("hums_mmae.nodes.mmae_node", {"sensors": ["tip"], "flight_hours": hours,
                                                 "severity_estimates": "all"},
                   name=f"mmae{k}").wait_ready(180)
        t = spawn("hums_truth.truth_node", {
            "sensors": ["tip"], "n_runs": 1, "fault": "pitch_link", "severity": hours / 200.0,
            "seed": 20 + k, "real_time_factor": 4.0, "min_subscribers": 1}, name=f"truth{k}")
        ros.spin_until(lambda: t.proc.poll() is not None, 240, f"flight {k}")
        assert t.proc.returncode == 0, t.output()
        ros.spin_until(lambda k=k: len(estimates) >= 4 * (k + 1), 240,
                       f"flight {k}'s severities")
        assert mm.stop() == 0, mm.output()
    ros.spin_until(lambda: advisories, 30, "the advisory")
    assert g.stop() == 0
    pitch = [m for m in estimates if m.fault == "pitch_link"]
    assert [round(m.flight_hours) for m in pitch] == [10, 20, 30, 40, 50]
    for m, hours in zip(pitch, (10.0, 20.0, 30.0, 40.0, 50.0)):
        assert abs(m.estimate - hours / 2.0) < 1.5, m.text
    assert {m.fault for m in estimates} == set(tr.default_limits())
    a = advisories[-1]
    assert a.flights == 5 and a.advisory_flight_hours == pytest.approx(50.0, abs=0.1)
    assert a.hours_to_limit_lower <= 10.0 + 3.0 and a.hours_to_limit < 20.0, a.text
    assert a.rate_per_10h == pytest.approx(5.0, abs=1.0), a.text
    s = json.loads((tmp_path / "gs.json").read_text())
    assert s["advisories"] == [a.text] and len(s["trend"]["pitch_link"]["flights"]) == 5
    assert {m.fault for m in advisories} == {"pitch_link"}     # the healthy three: none


def test_only_a_fault_the_bank_names_raises_the_advisory():
    """A growing trend of a fault no run identified (another fault's data explained by this
    fault's sub-bank, severity_estimates 'all') is tracked but raises nothing."""
    hours = np.arange(2.0, 92.0, 3.0)
    rows = [dataclasses.replace(_row(f, run, k, c), flight_hours=h, identified=named)
            for named in (False, True)
            for k, (f, h, run, c) in enumerate(_campaign(True, hours))][:2 * len(hours)]
    named = [dataclasses.replace(r, identified=True) for r in rows]
    limits, settings = tr.default_limits(), tr.TrendSettings()
    flights, states = gt.track(rows, limits, settings)["pitch_link"]
    assert states[-1].advisory and not gt.advisory_raised(flights, states)
    flights, states = gt.track(named, limits, settings)["pitch_link"]
    assert gt.advisory_raised(flights, states)


def test_the_monitor_shows_the_latest_severity_and_the_advisory():
    from rclpy.serialization import deserialize_message, serialize_message

    from hums_interfaces.msg import MaintenanceAdvisory
    from hums_mmae.tools import monitor

    st = monitor.MonitorState()
    est = _message("f1", 12.0, 1, 0.12, 0)
    est.text = "pitch_link: pitch link stiffness loss 12.0 % (10.4 % to 13.6 %, 90%)"
    adv = MaintenanceAdvisory(fault="pitch_link", text="pitch_link: pitch link stiffness loss "
                              "12.0 % +- 3 %, growing +1.5 % per 10 h; reaches the 30.0 % limit "
                              "in 120 h (80-170 h)")
    for topic, m in ((system_topics.SEVERITY_TOPIC, est), (system_topics.ADVISORY_TOPIC, adv)):
        st.on_raw(topic, serialize_message(m), 1.0)
    classes = {t: system_topics.msg_class(typ) for t, typ in system_topics.SYSTEM_TOPIC_TYPES.items()}
    st.decode(lambda raw, topic: deserialize_message(raw, classes[topic]))
    text = monitor.render(st, 2.0, color=False, width=200)
    assert f"latest severity: run 1: {est.text}" in text
    assert f"MAINTENANCE ADVISORY: {adv.text}" in text


def test_a_trend_the_core_refuses_is_a_diagnostic_and_the_other_faults_go_on(monkeypatch):
    # a fault's trend that raises in the core (here: made to) must not take the ground station
    # down with it (a ParameterError from E45 once did, at every restart too: the store's rows
    # are re-tracked at start-up); the other faults are tracked, the rows kept, the status ERROR
    import types

    from hums_mmae.nodes.ground_station_node import AircraftStation

    real_track = gt.track

    def track(rows, limits, settings):
        if any(r.fault == "moisture" for r in rows):
            raise sv.ParameterError("curvature at change 0.02: within the grid [0, 0.01]")
        return real_track(rows, limits, settings)

    monkeypatch.setattr(gt, "track", track)
    rows = [_row(f"f{i}", run, 10 * i + run, 0.01) for i in range(3) for run in range(2)]
    rows += [dataclasses.replace(r, fault="moisture") for r in rows]
    warnings, statuses = [], []
    station = types.SimpleNamespace(
        store=types.SimpleNamespace(severity=lambda: rows), limits=tr.default_limits(),
        trend_settings=tr.TrendSettings(), trend={}, advised={}, trend_errors={},
        trend_counts={"trend not computed [count]": 0}, namespace="",
        log=types.SimpleNamespace(warning=warnings.append),
        _publish_advisory=lambda *a: None, _trend_lines=lambda: {},
        diag=types.SimpleNamespace(set=lambda *a: statuses.append(a)))
    station._trend_status = lambda: AircraftStation._trend_status(station)
    AircraftStation._update_trend(station, None)
    assert set(station.trend) == {"pitch_link"}                 # tracked despite moisture's
    assert "moisture" in station.trend_errors and "within the grid" in warnings[0]
    assert station.trend_counts["trend not computed [count]"] == 1
    name, level, text, _ = statuses[-1]
    assert name == "trend" and level == diagnostics.ERROR and text.startswith("trend not computed")
    monkeypatch.setattr(gt, "track", real_track)                # the core accepts it again
    AircraftStation._update_trend(station, "moisture")
    assert not station.trend_errors and set(station.trend) == {"pitch_link", "moisture"}
