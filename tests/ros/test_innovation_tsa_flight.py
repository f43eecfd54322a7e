"""The MMAE node with the innovation-average decision (E37), from a calibration made on a
recording (issue 27; docs/method.md section 4, "E37 in the MMAE node").

A healthy flight of 5 runs is recorded; `hums calibrate BAG --decision innovation_tsa
--design-p-fa 0.25 --folds 2` learns E36's signatures, shrunk covariance and E37's leave-one-out
threshold on its runs (5 runs set the threshold at p_FA 0.25: the 5th of 5; 0.05 needs 19). A
pitch-link flight of 3 runs is then flown with that calibration and `--decision innovation_tsa`:
the node's final decisions are InnovationTSADecision.decide of the offline bank on the flight's
own samples, its other revolutions' decisions E11's, and /diagnostics reports the runs' E37
statistic against the threshold. A healthy flight of 2 runs whose hub stream is muted from its
second run: that run's final decision is flagged (not decided: its average has no sample with
every channel), and the ground station counts it apart. Kept short: 5-revolution runs, the tip
and hub sensors, 4x.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from launched import fly_json

from hums_mmae.core.calibration import Calibration
from hums_mmae.core.decisions import single_run_decision
from hums_mmae.core.innovation_average import NO_INNOVATION_AVERAGE
from hums_mmae.core.innovation_decision import InnovationTSADecision, realized_pfa_interval
from hums_mmae.nodes.mmae_params import bank_setup
from hums_mmae.tools import bagio, fly
from hums_runtime import environment, system_topics
from hums_sensors import messages as sm

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
SEED, N, REVS, P_FA = 5, 128, 5, 0.25
HEALTHY_RUNS, FAULT_RUNS = 5, 3
TOPICS = ["/hums/sensors/tip", "/hums/sensors/hub", system_topics.DECISION_TOPIC,
          system_topics.EVIDENCE_TOPIC, system_topics.MMAE_CONFIG_TOPIC, system_topics.DIAG_TOPIC]


def _fly(out, dom, *extra):
    # the per-sample wake-up (--intake-period 0), as test_warm_start_evidence_flight.py: what
    # is tested is E37's final decision, not the intake
    return fly_json(out, dom, "--sensors", "tip,hub", "--seed", str(SEED), "--rtf", "4",
                    "--intake-period", "0", *extra)


@pytest.fixture(scope="module")
def flights(tmp_path_factory, warm_models, domain_picker):
    tmp = tmp_path_factory.mktemp("innovation_tsa")
    dom = domain_picker("innovation-tsa")
    _fly(tmp / "healthy", dom, "--fault", "none", "--runs", str(HEALTHY_RUNS))
    cal = tmp / "cal.json"
    c = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate", str(tmp / "healthy"),
                        "--sensors", "tip,hub", "--decision", "innovation_tsa", "--design-p-fa",
                        str(P_FA), "--folds", "2", "--out", str(cal)],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=900)
    assert c.returncode == 0, c.stderr[-3000:]
    res = _fly(tmp / "damaged", dom, "--fault", "pitch_link", "--level", "3", "--runs",
               str(FAULT_RUNS), "--calibration", str(cal), "--decision", "innovation_tsa",
               "--design-p-fa", str(P_FA), "--design-fault", "pitch_link")
    muted = _fly(tmp / "muted", dom, "--fault", "none", "--runs", "2", "--calibration", str(cal),
                 "--decision", "innovation_tsa", "--design-p-fa", str(P_FA), "--mute", "hub",
                 "--ros-args", "-p", "hums_truth:mute_from_run:=1")
    return cal, res, bagio.load_messages(res["bag"], TOPICS), c.stdout, muted


def _samples(msgs, setup):
    """(runs, samples, m) the flight's sensor samples, every stream decoded by the node's codec."""
    codec = sm.SensorCodec.from_sensor_set(setup.sensors)
    by_stamp = {}
    for s in codec.streams:
        for _, m in msgs[s.topic]:
            stamp, idx, v = s.from_msg(m)
            by_stamp.setdefault(stamp, np.full(len(codec.channels), np.nan))[idx] = v
    z = np.stack([by_stamp[t] for t in sorted(by_stamp)])
    return z.reshape(FAULT_RUNS, REVS * N, -1)


def test_recorded_calibration_holds_e37(flights):
    cal_path, _, _, text, _ = flights
    learnt = Calibration.load(cal_path).evidence_decision
    assert learnt["rule"] == "E37" and learnt["design_p_fa"] == P_FA
    rule = InnovationTSADecision.from_dict(learnt)
    # 12 channels x harmonics 0..2; the threshold the 5th of the 5 runs' held-out maxima
    assert rule.mean.size == 12 * 5 and rule.signatures.shape == (4, 60)
    assert np.isfinite(rule.threshold) and (rule.separability > 0).all()
    assert "innovation-average decision (E37): threshold" in text
    # E48: the calibration's own p_FA spread, from its K runs
    assert rule.calibration_runs == HEALTHY_RUNS
    low, high = realized_pfa_interval(HEALTHY_RUNS, P_FA)
    assert learnt["realized_p_fa_90"] == pytest.approx([low, high])
    assert f"this aircraft's own p_FA lies in {low:.3f}-{high:.3f}" in text
    design = Calibration.load(cal_path).monte_carlo
    assert "E37" in design["description"] and design["cells"]["none"]["n_runs"] == HEALTHY_RUNS


def test_node_final_decisions_are_the_offline_e37(flights):
    cal, res, msgs = flights[:3]
    assert res["bank_decision"] == "innovation_tsa"
    cfg = json.loads(msgs[system_topics.MMAE_CONFIG_TOPIC][0][1].data)
    assert cfg["decision"] == "innovation_tsa" and cfg["evidence_decision"][0]["rule"] == "E37"
    setup = bank_setup(cfg["params"])   # the node's own bank set-up
    assert setup.calibration_path == str(cal) and setup.decision == "innovation_tsa"
    z = _samples(msgs, setup)
    assert np.isfinite(z).all()
    hist = setup.bank().run(z, store_residuals=True)
    rule = setup.evidence_decision(setup.calibration())
    used = (hist.rejected == 0) & ~hist.missing.any(axis=-1)
    offline = rule.decide(hist.log_lik, hist.norm_residual[:, :, 0, :], hist.phase, used)
    decisions = [m for _, m in msgs[system_topics.DECISION_TOPIC]]
    finals = {m.run: m for m in decisions if m.final}
    evidence = {m.run: m for _, m in msgs[system_topics.EVIDENCE_TOPIC]}
    assert sorted(finals) == sorted(evidence) == list(range(FAULT_RUNS))
    assert offline.tolist() == [1] * FAULT_RUNS    # the pitch link, named by E37
    for r in range(FAULT_RUNS):
        assert finals[r].identified_index == evidence[r].identified_index == offline[r]
        assert finals[r].detected
    # the other revolutions' decisions stay E11's
    for rev in range(REVS - 1):
        e11 = single_run_decision(hist.prob, N, 0, rev + 1).identified
        node = {m.run: m.identified_index for m in decisions if m.revolution == rev}
        assert [node[r] for r in range(FAULT_RUNS)] == e11.tolist()
    statuses = [s for _, a in msgs[system_topics.DIAG_TOPIC] for s in a.status
                if s.name == "hums_mmae: innovation average"]
    values = [{kv.key: kv.value for kv in st.values} for st in statuses]
    assert values and int(float(values[-1]["runs decided by E31 instead [count]"])) == 0
    assert float(values[-1]["threshold"]) == pytest.approx(rule.threshold, rel=1e-5)
    assert int(values[-1]["calibration's healthy runs K [count]"]) == HEALTHY_RUNS
    assert float(values[-1]["this calibration's p_FA, 90 % high (E48)"]) == pytest.approx(
        realized_pfa_interval(HEALTHY_RUNS, P_FA)[1], rel=1e-5)
    # the live average's statistic is the offline one (E11 names the pitch link here too: the
    # statistic is what shows the final decision was E37's, on the node's own innovations)
    t, _, _ = rule.statistics(hist.norm_residual[:, :, 0, :], hist.phase, used)
    assert t[-1] > rule.threshold
    # (diagnostics print 6 significant digits)
    assert float(values[-1]["latest run's statistic"]) == pytest.approx(t[-1], rel=1e-5)
    summary = json.loads((Path(res["flight_dir"]) / "summaries" / "mmae.json").read_text())
    assert summary["innovation_average"]["runs_decided_by_e31"] == 0


def test_the_node_refuses_an_e37_calibration_of_another_p_fa(flights, ros_env):
    """The MMAE node alone: exit 2, one line naming the parameters, before any topic."""
    cal = flights[0]
    r = subprocess.run([sys.executable, "-m", "hums_mmae.nodes.mmae_node", "--ros-args",
                        "-p", f"calibration_path:={cal}", "-p", "decision:=innovation_tsa",
                        "-p", "sensors:=[tip,hub]"],
                       env=ros_env, capture_output=True, text=True, timeout=300)
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "design p_FA 0.25" in lines[-1], r.stderr[-2000:]
    assert "'decision' / 'calibration_path'" in lines[-1], r.stderr[-2000:]


def test_analyze_reruns_the_flight_with_its_e37_decision(flights, tmp_path):
    """hums analyze's streaming and batch re-runs of the bag decide each run as the node did."""
    from hums_mmae.tools import analyze
    cal, res = flights[0], flights[1]
    r = analyze.analyze(res["bag"], tmp_path / "analysis", plots=False,
                        flown_calibration=str(cal))
    assert r["max_abs_prob_diff_stream"] < 1e-9 and r["max_abs_prob_diff_batch"] < 1e-9, r
    assert r["final_decisions_agree"]
    assert [x["offline_batch"] for x in r["runs"]] == [x["recorded"] for x in r["runs"]] \
        == ["pitch_link"] * FAULT_RUNS


def test_a_run_whose_sensor_is_lost_is_flagged_and_not_counted(flights):
    """The hub muted from run 1: run 0 decided by E37, run 1 flagged (not decided: no sample of
    its average has every channel; E31 on the tip's evidence alone would not be the decision
    its statistics were learnt for), on /diagnostics and apart in the ground station."""
    muted = flights[4]
    msgs = bagio.load_messages(muted["bag"], [system_topics.DECISION_TOPIC,
                                              system_topics.DIAG_TOPIC])
    finals = {m.run: m for _, m in msgs[system_topics.DECISION_TOPIC] if m.final}
    assert finals[0].identified_name == "baseline" and finals[0].identified_index == 0
    assert finals[1].identified_index == -1 and not finals[1].detected
    assert finals[1].identified_name == NO_INNOVATION_AVERAGE
    statuses = [s for _, a in msgs[system_topics.DIAG_TOPIC] for s in a.status
                if s.name == "hums_mmae: innovation average"]
    assert any("not decided" in s.message for s in statuses), [s.message for s in statuses]
    flight = Path(muted["flight_dir"])
    mmae = json.loads((flight / "summaries" / "mmae.json").read_text())
    assert mmae["innovation_average"]["runs_not_decided"] == 1
    gs = json.loads((flight / "summaries" / "ground_station.json").read_text())
    counts = gs["counts"]
    assert counts["not decided, incomplete innovation average [count]"] == 1, counts
    assert counts["malformed [count]"] == 0, counts


def test_hums_fly_refuses_an_e37_calibration_of_another_p_fa_with_one_line(flights, tmp_path):
    """Before any node starts: exit 2, one line naming both p_FA, no flight directory."""
    says = "--decision innovation_tsa: the calibration's E37 threshold is for design p_FA 0.25"
    r = subprocess.run([sys.executable, str(LAUNCH), "--sensors", "tip,hub", "--runs", "1",
                        "--decision", "innovation_tsa", "--calibration", str(flights[0]),
                        "--design-from-defaults", "--design-p-fa", "0.05",
                        "--out", str(tmp_path / "f"), "--domain-id", "0"],
                       env=environment.localhost_env(0), capture_output=True, text=True,
                       timeout=120)
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert says in lines[-1], r.stderr[-2000:]
    assert not (tmp_path / "f").exists()
