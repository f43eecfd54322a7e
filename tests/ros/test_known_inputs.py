"""The MMAE node with known inputs (E16, docs/method.md 2.1): the tacho-measured rotor speed.

A flight of a truth whose rotor speed varies (the governor's droop and oscillation, effect
``rotor_speed``) through every node with ``--known-inputs rotor_speed``: the node's per-sample
probabilities are the offline bank (the same BankSetup) run on the same runs with the inputs
computed from the flight's own tacho pulses and sample stamps (BankSetup.inputs_from_stamps,
core/tacho.py's batch form), to rounding. A lost tacho: samples rejected ``input_missing``, a
'known inputs' diagnostic, no crash.

Why not ``inputs_from_record`` (the Monte Carlo's inputs) sample for sample: a record's run is
an acquisition with its own pre-run tacho history (160 revolutions and the settle revolutions at
its own governor phase, TruthRecord.tacho_before_s), while the live flight's tacho has run 0's
last 160 of them (the truth node's pre-roll, pre_roll_tacho_revs) and then its runs, which follow
one another, each at its own governor phase. So run 0 is the record's with the pre-roll's
history (tested below: the offline bank on it, to 1e-9); from run 1 on the node's regime speed
R (the 10 s average) has the flight's history, and the first revolution of a run extrapolates
the previous run's last revolutions. Past the first N / 4 samples of a run (the sample clock takes over) the two u
differ only by the regime speed: the same rate, and a speed deviation offset that is constant
within each revolution (it changes at the pulses). Tested below; the probabilities then differ
(the MMAE's probabilities swing on small input offsets) though the decisions of this flight
agree from the second revolution on.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.tools import bagio, fly
from hums_runtime import diagnostics, environment, system_topics
from hums_sensors import SensorSet
from hums_sensors.messages import TACHO_HISTORY_RUN
from hums_truth.fidelity import truth_spec
from hums_truth.params import RotorParams
from hums_truth.record import TACHO_HISTORY_REVS
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
RUNS, AIRCRAFT, SEED, N, REVS = 2, 1, 3, 128, 5
TRUTH = "rotor_speed"


def _stamp(m) -> int:
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def _setup():
    return BankSetup(SensorSet.from_names(["tip"], noise={"tip": 1e-3}), level=3,
                     known_inputs="rotor_speed")


@pytest.fixture(scope="module")
def flight(tmp_path_factory, warm_models, domain_picker):
    out = tmp_path_factory.mktemp("known_inputs") / "flight"
    dom = domain_picker("known-inputs-flight")
    r = subprocess.run([sys.executable, str(LAUNCH), "--fault", "lag_damper", "--level", "3",
                        "--sensors", "tip", "--truth", TRUTH, "--aircraft", str(AIRCRAFT),
                        "--seed", str(SEED), "--rtf", "4", "--runs", str(RUNS), "--fly-all",
                        "--known-inputs", "rotor_speed", "--quiet", "--out", str(out),
                        "--domain-id", str(dom), "--json"],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    res = json.loads(r.stdout)
    rec = simulate_truth(RotorParams.load(None), Fault("lag_damper", level=3, blade=0),
                         SensorSet.from_names(["tip"], noise={"tip": 1e-3}), n_runs=RUNS,
                         n_revs=REVS, seed=SEED, fidelity=truth_spec(TRUTH), aircraft=AIRCRAFT)
    msgs = bagio.load_messages(res["bag"], ["/hums/sensors/tip", system_topics.TACHO_TOPIC,
                                            system_topics.PROB_TOPIC,
                                            system_topics.MMAE_CONFIG_TOPIC])
    return res, rec, msgs


def _offline(setup, rec, msgs):
    """The flight's u (from its bag's pulses and stamps) and the offline bank's history on it,
    the node's rule applied: a sample without u is predict-only (all channels missing)."""
    stamps = np.array([_stamp(m) for _, m in msgs["/hums/sensors/tip"]]).reshape(RUNS, -1)
    pulses = np.array([_stamp(m) for _, m in msgs[system_topics.TACHO_TOPIC]])
    u = setup.inputs_from_stamps(pulses, stamps)
    z = rec.z.copy()
    z[~np.isfinite(u).all(axis=-1)] = np.nan
    bank = setup.bank()
    bank.reset(RUNS)
    return u, bank.run(z, u=u)


def test_node_with_known_inputs_is_the_offline_bank_on_the_flights_tacho(flight):
    res, rec, msgs = flight
    assert res["bank_known_inputs"] == "rotor_speed"
    cfg = json.loads(msgs[system_topics.MMAE_CONFIG_TOPIC][0][1].data)
    assert (cfg["known_inputs"], cfg["speed_source"]) == ("rotor_speed", "sample_clock")
    tip = np.array([[*m.position, *m.velocity] for _, m in msgs["/hums/sensors/tip"]])
    np.testing.assert_array_equal(tip, rec.z.reshape(-1, rec.z.shape[-1]))   # the same runs
    got = {(m.run, m.sample): m for _, m in msgs[system_topics.PROB_TOPIC]}
    assert len(got) == RUNS * REVS * N
    node = np.stack([[np.asarray(got[(r, k)].probabilities) for k in range(REVS * N)]
                     for r in range(RUNS)])
    reasons = np.array([[got[(r, k)].reject_reason for k in range(REVS * N)]
                        for r in range(RUNS)])
    u, hist = _offline(_setup(), rec, msgs)
    # the truth's pre-roll (160 pulses before the first sample): every sample has its rotor
    # speed, run 0's first revolution too (without it those 128 were rejected input_missing)
    pulses = [m for _, m in msgs[system_topics.TACHO_TOPIC]]
    assert sum(m.run == TACHO_HISTORY_RUN for m in pulses) == TACHO_HISTORY_REVS
    assert np.isfinite(u).all() and (reasons == "").all()
    assert np.abs(node - hist.prob).max() < 1e-9
    # every pulse agreed with the phase of the samples before it: with the batched intake (the
    # default) a pulse taken ahead of its revolution's last queued samples did not, 5-6 of the
    # flight's 10 under this truth's varying rotor speed (and in 1 of 4 flights a revolution's
    # first 7 samples went without known inputs); the intake now adds it in stamp order
    summary = json.loads((Path(res["bag"]).parent / "summaries" / "mmae.json").read_text())
    assert cfg["params"]["intake_period_s"] > 0  # the default, batched
    assert "tacho_mismatch" not in summary["rejected"], summary["rejected"]
    # the input-blind bank gives other probabilities on this truth: the inputs were used
    blind = BankSetup(_setup().sensors, level=3).bank()
    blind.reset(RUNS)
    assert np.abs(node - blind.run(rec.z).prob).max() > 1e-3


def test_run_0_is_the_offline_bank_on_the_truth_record_with_the_pre_rolls_history(flight):
    """Run 0, its first revolution included: the node's probabilities are the offline bank's on
    the record's run 0 with the inputs from the record's own pulse times (its last 160 pre-run
    pulses, what the truth published, and the run's), not from the bag."""
    _, rec, msgs = flight
    got = {(m.run, m.sample): m for _, m in msgs[system_topics.PROB_TOPIC]}
    node = np.stack([np.asarray(got[(0, k)].probabilities) for k in range(REVS * N)])
    setup = _setup()
    pulses = rec.tacho_pulses()[0]
    published = pulses[pulses.size - REVS - TACHO_HISTORY_REVS:]
    u = setup.inputs_from_stamps(np.round(published * 1e9).astype(np.int64),
                                 np.round(rec.sample_times()[:1] * 1e9).astype(np.int64))
    assert np.isfinite(u).all()
    bank = setup.bank()
    bank.reset(1)
    assert np.abs(node - bank.run(rec.z[:1], u=u).prob[0]).max() < 1e-9
    # the Monte Carlo's inputs (the record's whole history: 10 settle revolutions before those
    # 160 too) differ by the regime speed's start alone: the same rate, the speed deviation
    # offset by the 10 s average's memory of those 10 revolutions (3.5e-3 rad/s measured at
    # run 0's start, 3.2e-3 at its end, on this flight)
    u_mc = setup.inputs_from_record(rec)[0]
    assert np.abs(u_mc[:, 1] - u[0, :, 1]).max() < 1e-9
    offset = np.abs(u_mc[:, 0] - u[0, :, 0])
    assert 1e-4 < offset.max() < 1e-2 and np.ptp(offset) < 0.2 * offset.max()


def test_the_flights_inputs_differ_from_the_records_by_the_regime_speed_only(flight):
    """The difference to the Monte Carlo's inputs (module docstring), made precise."""
    _, rec, msgs = flight
    setup = _setup()
    u, _ = _offline(setup, rec, msgs)
    u_rec = setup.inputs_from_record(rec)
    late = np.arange(REVS * N) >= N // 4     # the sample clock's own estimate
    seen = np.isfinite(u).all(axis=-1)[:, late]
    # the rates agree but for the stamps' rounding to ns (the flight's stamps are rounded in
    # flight time, the record's from the run's start: 1 ns in a 1/8-rev block, ~3e-5 rad/s^2)
    rate_diff = np.abs(u[:, late, 1] - u_rec[:, late, 1])[seen]
    assert rate_diff.max() < 1e-3
    by_rev = (u - u_rec)[:, :, 0].reshape(RUNS, REVS, N)[:, :, N // 4:]
    spread = np.ptp(by_rev, axis=-1)                             # NaN: the first revolution
    assert np.nanmax(spread) < 1e-4                              # constant per revolution
    offset = np.abs(by_rev[np.isfinite(by_rev)])
    assert 1e-4 < offset.max() < 0.01 * RotorParams.load().rotor_speed   # the regime speed


def test_lost_tacho_rejects_input_missing_with_a_diagnostic(ros, spawn, tmp_path, warm_models):
    """The tacho falls silent from run 1: the node carries on (phase extrapolated), every such
    sample rejected input_missing (probabilities carried over), decisions count them rejected,
    /diagnostics says the rotor speed is unknown (ERROR); exit 0."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hums_interfaces.msg import HypothesisProbabilities, RevolutionDecision

    probs, decs, diags = [], [], []
    ros.node.create_subscription(HypothesisProbabilities, system_topics.PROB_TOPIC, probs.append,
                                 system_topics.qos("stream"))
    ros.node.create_subscription(RevolutionDecision, system_topics.DECISION_TOPIC, decs.append,
                                 system_topics.qos("latched"))
    ros.node.create_subscription(DiagnosticArray, system_topics.DIAG_TOPIC, diags.append,
                                 system_topics.qos("diagnostics"))
    mm = spawn("hums_mmae.nodes.mmae_node", {
        "known_inputs": "rotor_speed", "sensor_timeout_s": 0.2, "diagnostics_period_s": 0.2,
        "summary_path": str(tmp_path / "mmae.json")}).wait_ready(120)
    t = spawn("hums_truth.truth_node", {
        "n_runs": RUNS, "fault": "lag_damper", "truth": TRUTH, "aircraft": AIRCRAFT,
        "real_time_factor": 4.0, "min_subscribers": 1, "mute_streams": ["tacho"],
        "mute_from_run": 1})
    ros.spin_until(lambda: t.proc.poll() is not None, 120, "truth flight")
    ros.spin_until(lambda: len(probs) >= RUNS * REVS * N, 30, "every sample's probabilities")
    ros.spin_for(0.6)
    assert mm.stop() == 0, mm.output()
    run1 = [m for m in probs if m.run == 1]
    assert len(run1) == REVS * N
    assert all(m.rejected and m.reject_reason == "input_missing" for m in run1)
    p0 = np.asarray(run1[0].probabilities)
    assert all(np.allclose(m.probabilities, p0, rtol=0, atol=1e-12) for m in run1)  # carried
    assert [d.samples_rejected for d in decs if d.run == 1] == [N] * REVS
    statuses = [(s.level, s.message) for a in diags for s in a.status
                if s.name == "hums_mmae: known inputs"]
    assert any(lv == bytes([diagnostics.ERROR]) and "rotor speed unknown" in msg
               for lv, msg in statuses), statuses
    summary = json.loads((tmp_path / "mmae.json").read_text())
    # run 1 only: run 0's first revolution has its rotor speed from the truth's pre-roll
    assert summary["rejected"]["input_missing"] == REVS * N
