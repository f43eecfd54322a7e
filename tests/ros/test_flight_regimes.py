"""Regime-aware baselines through the nodes (issue 27 item 3, docs/method.md 4.1).

The truth flies an aircraft of several flight conditions (aircraft 0: its three conditions are two
regimes a HUMS can tell apart) and publishes each run's measured flight state on
/hums/flight_state; the MMAE node, given a calibration of two regimes (calibrate_by_flight_state,
few runs), filters each run with its regime's bank: its final decisions are the offline path's
(core/regime_decisions.decide_by_regime, what study/regime_cell runs) on the same record. A
calibration without the aircraft's second regime, and a flight state muted from a run on: those
runs are flagged, never decided, with an ERROR 'flight regime' diagnostic, and the ground station
counts them apart. The recorded bag gives the flight states back.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from hums_mmae.core.calibration import CalibrationSet
from hums_mmae.core.regime_decisions import decide_by_regime
from hums_mmae.core.regimes import NO_BASELINE, select_regimes
from hums_mmae.nodes.mmae_params import PARAMS as MMAE_PARAMS
from hums_mmae.nodes.mmae_params import bank_setup
from hums_mmae.tools import bagio
from hums_mmae.tools.calibrate import calibrate_by_flight_state
from hums_runtime import diagnostics, system_topics
from hums_truth.fidelity import truth_spec
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
TRUTH = "flight_condition,sensors"  # three trims per aircraft, their states measured with errors
AIRCRAFT, SEED, RUNS, N, REVS = 0, 3, 4, 128, 5   # runs 0..3 fly conditions 0, 1, 2, 0
NODE = {"sensors": ["hub"], "hypotheses": "case3"}


def _stamp(m) -> int:
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


@pytest.fixture(scope="module")
def setup():
    p = {x.name: x.default for x in MMAE_PARAMS}
    p.update(NODE)
    return bank_setup(p)


@pytest.fixture(scope="module")
def calibrations(setup, tmp_path_factory, warm_models):
    d = tmp_path_factory.mktemp("regimes")
    cal_set = calibrate_by_flight_state(setup, truth=TRUTH, aircraft=AIRCRAFT, runs=12, seed=77,
                                        harmonics=8, min_runs=2, fit_noise=False)
    assert len(cal_set.calibrations) == 2
    full = cal_set.save(d / "two_regimes.json")
    partial = CalibrationSet(cal_set.calibrations[:-1]).save(d / "first_regime_only.json")
    return cal_set, str(full), str(partial)


@pytest.fixture(scope="module")
def record(setup):
    return simulate_truth(setup.params(), None, setup.sensors, n_runs=RUNS, n_revs=REVS, seed=SEED,
                          fidelity=truth_spec(TRUTH), aircraft=AIRCRAFT)


def _fly(ros, spawn, tmp_path, calibration, truth_extra=None, ground_station=False):
    from diagnostic_msgs.msg import DiagnosticArray

    from hums_interfaces.msg import RevolutionDecision

    decs, diags = [], []
    ros.node.create_subscription(RevolutionDecision, system_topics.DECISION_TOPIC, decs.append,
                                 system_topics.qos("latched"))
    ros.node.create_subscription(DiagnosticArray, system_topics.DIAG_TOPIC, diags.append,
                                 system_topics.qos("diagnostics"))
    bag = tmp_path / "bag"
    rec = spawn("hums_mmae.tools.recorder", {"bag_path": str(bag), "flush_period_s": 0.1}
                ).wait_ready(30)
    gs = None
    if ground_station:
        gs = spawn("hums_mmae.nodes.ground_station_node", {
            "db_path": str(tmp_path / "gs.sqlite"), "summary_path": str(tmp_path / "gs.json"),
            "n_runs": RUNS, "n_detect": RUNS, "stop_early": False,
            "verdict_mode": "n_of_nd"}).wait_ready(30)
    mm = spawn("hums_mmae.nodes.mmae_node", {
        **NODE, "calibration_path": calibration, "diagnostics_period_s": 0.2,
        "summary_path": str(tmp_path / "mmae.json")}).wait_ready(180)
    t = spawn("hums_truth.truth_node", {
        **NODE, "n_runs": RUNS, "truth": TRUTH, "aircraft": AIRCRAFT, "seed": SEED,
        "real_time_factor": 8.0, "min_subscribers": 2, **(truth_extra or {})})
    ros.spin_until(lambda: t.proc.poll() is not None, 180, "truth flight")
    assert t.proc.returncode == 0, t.output()
    ros.spin_until(lambda: sum(d.final for d in decs) >= RUNS, 30, "every run's final decision")
    ros.spin_for(0.6)
    assert mm.stop() == 0, mm.output()
    if gs is not None:
        assert gs.stop() == 0, gs.output()
    assert rec.stop() == 0, rec.output()
    summary = json.loads((tmp_path / "mmae.json").read_text())
    gs_summary = json.loads((tmp_path / "gs.json").read_text()) if ground_station else None
    finals = {d.run: d for d in decs if d.final}
    statuses = [(s.level, s.message) for a in diags for s in a.status
                if s.name == "hums_mmae: flight regime"]
    return finals, decs, statuses, summary, gs_summary, bag


def test_each_run_is_decided_by_its_regimes_bank_as_offline(ros, spawn, tmp_path, setup,
                                                            calibrations, record):
    cal_set, full, _ = calibrations
    finals, decs, statuses, summary, _, bag = _fly(ros, spawn, tmp_path, full)
    # offline: the same record, each run's measured state -> its regime's bank
    sels = select_regimes(cal_set.regimes, record.airspeed_kt, record.gross_weight_kg)
    assert [s.index for s in sels] == [1, 0, 0, 1]          # both regimes flown
    offline = dataclasses.replace(setup, calibration_path=full)
    dec = decide_by_regime(record.z, sels, lambda i: dataclasses.replace(
        offline, regime=cal_set.regimes[i].name).bank(), N)
    node_runs = summary["flight_regimes"]["runs"]
    assert [e["regime"] for e in node_runs] == [cal_set.regimes[s.index].name for s in sels]
    assert summary["flight_regimes"]["flagged_runs"] == 0
    np.testing.assert_array_equal([e["airspeed_kt"] for e in node_runs], record.airspeed_kt)
    for r in range(RUNS):
        assert finals[r].identified_index == dec.identified[r]
        np.testing.assert_allclose(finals[r].fitness, dec.fitness[r], rtol=0, atol=1e-9)
    assert all(d.identified_name != NO_BASELINE for d in decs)
    assert statuses and all(lv == bytes([diagnostics.OK]) for lv, _ in statuses), statuses
    # the bag gives each run's flight state back, stamped with the run's first sample
    states = bagio.flight_states(bag)
    assert sorted(states) == list(range(RUNS))
    np.testing.assert_array_equal([states[r]["airspeed_kt"] for r in range(RUNS)],
                                  record.airspeed_kt)
    np.testing.assert_array_equal([states[r]["gross_weight_kg"] for r in range(RUNS)],
                                  record.gross_weight_kg)
    assert all(states[r]["valid"] for r in range(RUNS))
    hub = bagio.load_messages(bag, ["/hums/sensors/hub"])["/hums/sensors/hub"]
    first = [_stamp(m) for _, m in hub][::REVS * N]
    assert [states[r]["stamp_ns"] for r in range(RUNS)] == first


def test_a_run_without_its_regimes_baseline_is_flagged_never_decided(ros, spawn, tmp_path,
                                                                     calibrations, record):
    """The calibration has the first regime only (runs 0 and 3 fly the other), and the flight
    state is muted from run 2 on: runs 0, 2, 3 are flagged, with their reasons; run 1 decided."""
    cal_set, _, partial = calibrations
    finals, decs, statuses, summary, gs, _ = _fly(
        ros, spawn, tmp_path, partial, {"mute_streams": ["flight_state"], "mute_from_run": 2},
        ground_station=True)
    flagged = [0, 2, 3]
    for r in range(RUNS):
        revs = [d for d in decs if d.run == r]
        assert len(revs) == REVS
        if r in flagged:
            assert all(d.identified_index == -1 and d.identified_name == NO_BASELINE
                       and not d.detected and all(math.isnan(q) for q in d.fitness)
                       and d.samples_used == 0 and d.samples_rejected == N for d in revs)
        else:
            assert all(d.identified_index >= 0 and d.identified_name != NO_BASELINE
                       for d in revs)
    runs = summary["flight_regimes"]["runs"]
    assert [e["flags"] for e in runs] == [[NO_BASELINE], [], [NO_BASELINE], [NO_BASELINE]]
    assert "outside every calibrated regime" in runs[0]["reason"]
    assert "no flight state received for run 2" in runs[2]["reason"]
    assert summary["flight_regimes"]["flagged_runs"] == 3
    assert "no_baseline_for_regime" not in summary["rejected"]   # not an input rejection
    errors = [msg for lv, msg in statuses if lv == bytes([diagnostics.ERROR])]
    assert any("run 0 not decided" in m and "outside every calibrated regime" in m
               for m in errors), statuses
    assert any("no flight state received" in m for m in errors), statuses
    # the ground station counts the decided run only; the flagged ones apart
    assert gs["counts"]["no baseline for regime [count]"] == 3
    assert gs["counts"]["counted [count]"] == 1 and gs["counts"]["malformed [count]"] == 0
    assert [r["run"] for r in gs["runs"]] == [1]
