"""The MMAE node with the warm start (E30) and the evidence decision (E31), from a calibration
made on a recording (issue 27; docs/method.md 2.1 and section 4).

A healthy flight of the truth whose rotor speed varies is recorded; `hums calibrate BAG
--known-inputs rotor_speed --warm-start-revs 20 --decision evidence --folds 2` takes each run's
history from the bag's tacho before it, as the node does (BankSetup.history_from_stamps), and
E31's healthy statistics from the runs held out of the cross-validation. A damaged flight is
then flown with that calibration and `--warm-start-revs 20 --decision evidence`: the node's
probabilities are the offline bank's on the flight's own u and history (the flight's first run
has the truth's tacho pre-roll, its own pre-run history: no run starts from x0, and
/diagnostics says so), its final decisions and its run
evidence are E31's on the offline bank's evidence, and flight.json records the options. Bad
combinations are one line before any node starts.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration
from hums_mmae.core.decisions import EvidenceDecision
from hums_mmae.core.sequential import run_evidence
from hums_mmae.tools import bagio, fly
from hums_runtime import environment, system_topics
from hums_sensors import SensorSet
from hums_truth.fidelity import truth_spec
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
AIRCRAFT, SEED, N, REVS, H = 1, 3, 128, 5, 20
HEALTHY_RUNS, FAULT_RUNS = 5, 3
TRUTH = "rotor_speed"
SENSORS = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
TOPICS = ["/hums/sensors/tip", system_topics.TACHO_TOPIC, system_topics.PROB_TOPIC,
          system_topics.DECISION_TOPIC, system_topics.EVIDENCE_TOPIC,
          system_topics.MMAE_CONFIG_TOPIC, system_topics.DIAG_TOPIC]


def _stamp(m) -> int:
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def _fly(out, dom, *extra, check=True):
    # the per-sample wake-up (--intake-period 0): with the batched intake on this loaded
    # machine the node fell seconds behind at 4x (latency p50 1.8 and 6.7 s in two flights,
    # 0.7 and 0.2 ms without) and its samples outran their tacho pulses (input_missing in whole
    # runs); what is tested here is E30 and E31, not the intake
    r = subprocess.run([sys.executable, str(LAUNCH), "--sensors", "tip", "--truth", TRUTH,
                        "--aircraft", str(AIRCRAFT), "--seed", str(SEED), "--rtf", "4",
                        "--fly-all", "--known-inputs", "rotor_speed", "--intake-period", "0",
                        "--quiet", "--out", str(out), "--domain-id", str(dom), "--json",
                        *extra],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=600)
    if not check:
        return r
    assert r.returncode == 0, r.stderr[-4000:]
    return json.loads(r.stdout)


def _setup(cal=None):
    return BankSetup(SENSORS, level=3, known_inputs="rotor_speed", warm_start_revs=H,
                     decision="evidence", calibration_path=None if cal is None else str(cal))


@pytest.fixture(scope="module")
def flights(tmp_path_factory, warm_models, domain_picker):
    tmp = tmp_path_factory.mktemp("warm_start_evidence")
    dom = domain_picker("warm-start-evidence")
    healthy = _fly(tmp / "healthy", dom, "--fault", "none", "--runs", str(HEALTHY_RUNS))
    cal = tmp / "cal.json"
    c = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate", str(tmp / "healthy"),
                        "--sensors", "tip", "--known-inputs", "rotor_speed", "--warm-start-revs",
                        str(H), "--decision", "evidence", "--folds", "2", "--out", str(cal)],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=900)
    assert c.returncode == 0, c.stderr[-3000:]
    res = _fly(tmp / "damaged", dom, "--fault", "pitch_link", "--level", "3", "--runs",
               str(FAULT_RUNS), "--calibration", str(cal), "--warm-start-revs", str(H),
               "--decision", "evidence", "--design-fault", "pitch_link")
    msgs = bagio.load_messages(res["bag"], TOPICS)
    rec = simulate_truth(RotorParams.load(None), Fault("pitch_link", level=3, blade=0), SENSORS,
                         n_runs=FAULT_RUNS, n_revs=REVS, seed=SEED, fidelity=truth_spec(TRUTH),
                         aircraft=AIRCRAFT)
    return healthy, cal, res, msgs, rec, tmp


def test_recorded_calibration_takes_each_runs_history_from_the_bags_tacho(flights):
    healthy, cal_path, *_ = flights
    cal = Calibration.load(cal_path)
    prov = cal.provenance
    assert prov["warm_start_revs"] == H and prov["known_inputs"] == "rotor_speed"
    bag = prov["bags"][0]
    # the truth's tacho pre-roll (160 revolutions before run 0): every run has its inputs from
    # its first sample and H revolutions of the flight's tacho before it (without the pre-roll
    # run 0 was left out and runs 1-4 had 5, 10, 15, 20): the histories the node has
    assert bag["runs_complete"] == HEALTHY_RUNS
    assert bag["warm_start_history_revs"] == [H] * HEALTHY_RUNS
    learnt = cal.evidence_decision
    assert learnt["rule"] == "E31" and learnt["runs"] == HEALTHY_RUNS
    assert "held out" in learnt["learnt_on"] and np.all(np.asarray(learnt["sd"]) > 0)
    # the held-out statistics are the cross-validation's healthy evidence, the design's too
    design = cal.monte_carlo["verdict_design"]
    assert "E31" in cal.monte_carlo["description"] and design


def test_node_with_warm_start_and_evidence_is_the_offline_bank(flights):
    _, cal, res, msgs, rec, _ = flights
    assert (res["bank_warm_start_revs"], res["bank_decision"], res["bank_design_p_fa"]) == \
        (H, "evidence", 0.05)
    recorded = json.loads((Path(res["flight_dir"]) / "flight.json").read_text())
    assert (recorded["bank_warm_start_revs"], recorded["bank_decision"]) == (H, "evidence")
    cfg = json.loads(msgs[system_topics.MMAE_CONFIG_TOPIC][0][1].data)
    assert (cfg["warm_start_revs"], cfg["decision"]) == (H, "evidence")
    tip = np.array([[*m.position, *m.velocity] for _, m in msgs["/hums/sensors/tip"]])
    np.testing.assert_array_equal(tip, rec.z.reshape(-1, rec.z.shape[-1]))   # the same runs
    stamps = np.array([_stamp(m) for _, m in msgs["/hums/sensors/tip"]]).reshape(FAULT_RUNS, -1)
    pulses = np.array([_stamp(m) for _, m in msgs[system_topics.TACHO_TOPIC]])
    setup = _setup(cal)
    u = setup.inputs_from_stamps(pulses, stamps)
    u_hist, have = setup.history_from_stamps(pulses, stamps[:, 0])
    assert have.tolist() == [H] * FAULT_RUNS   # the first run too: the truth's pre-roll
    z = rec.z.copy()
    z[~np.isfinite(u).all(axis=-1)] = np.nan
    hist = setup.bank().run(z, u=u, u_history=u_hist)
    got = {(m.run, m.sample): m for _, m in msgs[system_topics.PROB_TOPIC]}
    node = np.stack([[np.asarray(got[(r, k)].probabilities) for k in range(REVS * N)]
                     for r in range(FAULT_RUNS)])
    assert np.abs(node - hist.prob).max() < 1e-9
    # the warm start was used: the same bank from x0 gives other probabilities
    cold = setup.bank().run(z, u=u)
    assert all(np.abs(cold.prob[r] - hist.prob[r]).max() > 1e-3 for r in range(FAULT_RUNS))
    # E31 on the offline evidence is the node's final decision and its run evidence's
    rule = setup.evidence_decision(setup.calibration())
    used = hist.rejected == 0
    offline = rule.decide(hist.log_lik, used)
    finals = {m.run: m for _, m in msgs[system_topics.DECISION_TOPIC] if m.final}
    evidence = {m.run: m for _, m in msgs[system_topics.EVIDENCE_TOPIC]}
    assert sorted(finals) == sorted(evidence) == list(range(FAULT_RUNS))
    L, _, _ = run_evidence(hist.log_lik, used)
    for r in range(FAULT_RUNS):
        np.testing.assert_allclose(evidence[r].log_likelihood_sums, L[r], rtol=1e-9, atol=1e-6)
        assert finals[r].identified_index == evidence[r].identified_index == offline[r]
        assert finals[r].detected == (offline[r] != 0)
    assert isinstance(rule, EvidenceDecision) and rule.design_p_fa == 0.05


def test_the_warm_starts_history_is_on_diagnostics_and_in_the_summary(flights):
    res, msgs = flights[2], flights[3]
    statuses = [s for _, a in msgs[system_topics.DIAG_TOPIC] for s in a.status
                if s.name == "hums_mmae: warm start"]
    values = [{kv.key: kv.value for kv in st.values} for st in statuses]
    # the truth's pre-roll: the flight's first run has its history too, none from x0 (without
    # it: 1 from x0, 2 with a short history)
    assert values and all(int(float(v["runs from x0 [count]"])) == 0 for v in values), values
    summary = json.loads((Path(res["flight_dir"]) / "summaries" / "mmae.json").read_text())
    assert summary["warm_start"] == {"revs": H, "runs": FAULT_RUNS, "runs_from_x0": 0,
                                     "runs_with_short_history": 0}


@pytest.mark.parametrize("extra, says", [
    (["--decision", "evidence", "--warm-start-revs", "20", "--calibration", "NOSTATS"],
     "--decision evidence"),
    (["--warm-start-revs", "10", "--calibration", "CAL"], "warm_start_revs"),
    (["--warm-start-revs", "20", "--known-inputs", "none"], "warm_start_revs needs known inputs"),
], ids=["evidence-without-statistics", "calibration-of-another-warm-start",
        "warm-start-without-known-inputs"])
def test_bad_combinations_are_one_line_before_any_node_starts(flights, tmp_path, extra, says):
    cal, tmp = flights[1], flights[-1]
    nostats = tmp / "nostats.json"
    if not nostats.exists():   # the same recording, argmax: no E31 statistics in it
        c = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate",
                            str(tmp / "healthy"), "--sensors", "tip", "--known-inputs",
                            "rotor_speed", "--warm-start-revs", str(H), "--folds", "0",
                            "--out", str(nostats)], capture_output=True, text=True, timeout=600)
        assert c.returncode == 0, c.stderr[-2000:]
    extra = [{"NOSTATS": str(nostats), "CAL": str(cal)}.get(x, x) for x in extra]
    r = subprocess.run([sys.executable, str(LAUNCH), "--sensors", "tip", "--runs", "1",
                        "--known-inputs", "rotor_speed", *extra, "--out", str(tmp_path / "f"),
                        "--domain-id", "0", "--accept-calibration-mismatch",
                        "--design-from-defaults"],
                       env=environment.localhost_env(0), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert says in lines[-1] and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize("params, says", [
    ({"decision": "evidence"}, "parameter 'decision' / 'calibration_path'"),
    ({"warm_start_revs": 20}, "parameter 'warm_start_revs' / 'known_inputs'"),
    ({"known_inputs": "rotor_speed", "warm_start_revs": 10, "calibration_path": "CAL"},
     "'warm_start_revs'"),
], ids=["evidence-without-statistics", "warm-start-without-known-inputs",
        "calibration-of-another-warm-start"])
def test_the_node_refuses_bad_combinations_with_one_line(flights, params, says, ros_env):
    """The MMAE node alone (not through hums fly's checks): exit 2, one line naming the
    parameters, before any topic."""
    cal = flights[1]
    argv = [x for k, v in params.items()
            for x in ("-p", f"{k}:={str(cal) if v == 'CAL' else v}")]
    r = subprocess.run([sys.executable, "-m", "hums_mmae.nodes.mmae_node", "--ros-args", *argv],
                       env=ros_env, capture_output=True, text=True, timeout=300)
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and says in lines[-1], r.stderr[-2000:]


def test_analyze_reruns_the_flight_with_its_warm_start_and_evidence_decision(flights):
    """hums analyze's streaming and batch re-runs of the bag start and decide as the node did."""
    from hums_mmae.tools import analyze
    res, tmp = flights[2], flights[-1]
    r = analyze.analyze(res["bag"], tmp / "analysis", plots=False,
                        flown_calibration=str(flights[1]))
    assert r["max_abs_prob_diff_stream"] < 1e-9 and r["max_abs_prob_diff_batch"] < 1e-9, r
    assert r["final_decisions_agree"]
    assert all(x["offline_batch"] == x["recorded"] for x in r["runs"]), r["runs"]
