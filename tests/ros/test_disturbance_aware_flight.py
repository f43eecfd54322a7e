"""The disturbance-aware bank end to end (issue 27 item 8): recorded-flight calibration with
known inputs (E16) and gust states (E17, E18), the MMAE node flying it (gust_model), and
`hums analyze` setting its decisions beside the blind bank's.

One healthy flight of the realistic aircraft (its rotor speed varies, it flies turbulence) is
recorded by a blind node. `hums calibrate BAG --known-inputs rotor_speed --gust-model dryden`
takes each run's u from the bag's tacho pulses and sample stamps as the node would
(BankSetup.inputs_from_stamps): flight run r is simulate_truth's run r of the same seed, so the
calibration must be core.calibrate on those simulated runs with those inputs. The Monte Carlo's
inputs (inputs_from_record: each run its own pre-run tacho history) differ from the flight's by
the regime speed only (tests/ros/test_known_inputs.py), so the same runs calibrated with them
give the same baseline (the TSA sees z alone) and nearly the same noise scales.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from launched import fly_json

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration
from hums_mmae.tools import analyze, bagio, fly
from hums_mmae.tools.calibrate import calibrate_runs
from hums_runtime import environment, system_topics
from hums_sensors import SensorSet
from hums_truth.fidelity import truth_spec
from hums_truth.params import RotorParams
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
RUNS, AIRCRAFT, N, REVS = 4, 1, 128, 5
SENSORS = SensorSet.from_names(["hub"], noise={"hub": 1000.0})


def _stamp(m) -> int:
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def _fly(out, dom, *extra):
    return fly_json(out, dom, "--sensors", "hub", "--truth", "realistic", "--aircraft",
                    str(AIRCRAFT), "--rtf", "5", *extra)


@pytest.fixture(scope="module")
def healthy(tmp_path_factory, warm_models, domain_picker):
    """A recorded healthy flight (blind bank) and its calibration for the disturbance-aware
    bank, from the bag."""
    tmp = tmp_path_factory.mktemp("disturbance_aware")
    dom = domain_picker("disturbance-aware-healthy")
    res = _fly(tmp / "healthy", dom, "--fault", "none", "--runs", str(RUNS))
    cal = tmp / "cal.json"
    c = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate", str(tmp / "healthy"),
                        "--sensors", "hub", "--known-inputs", "rotor_speed", "--gust-model",
                        # --folds 0: no healthy statistics (cross-validated on these 4 runs
                        # they gave p_FA = p_D = 0.75: no design); the verdict is not tested
                        "dryden", "--folds", "0", "--out", str(cal)],
                       env=environment.localhost_env(dom),
                       capture_output=True, text=True, timeout=600)
    assert c.returncode == 0, c.stderr[-3000:]
    return res, cal, tmp


def _setup(**kw):
    return BankSetup(SENSORS, level=3, known_inputs="rotor_speed", gust_model="dryden", **kw)


def test_recorded_calibration_with_known_inputs_is_the_simulated_one_on_the_flights_inputs(
        healthy):
    res, cal_path, _ = healthy
    cal = Calibration.load(cal_path)
    prov = cal.provenance
    assert (prov["known_inputs"], prov["gust_model"]) == ("rotor_speed", "dryden")
    bag = prov["bags"][0]
    # every run has its rotor speed, run 0's first revolution too: the truth's tacho pre-roll
    # (before it, that revolution had one pulse and the run was left out)
    assert (bag["runs_complete"], bag["runs_without_inputs"]) == (RUNS, 0)
    assert cal.gust is not None and cal.gust["search"]        # learnt from the bag's runs
    msgs = bagio.load_messages(res["bag"], ["/hums/sensors/hub", system_topics.TACHO_TOPIC])
    stamps = np.array([_stamp(m) for _, m in msgs["/hums/sensors/hub"]]).reshape(RUNS, -1)
    pulses = np.array([_stamp(m) for _, m in msgs[system_topics.TACHO_TOPIC]])
    rec = simulate_truth(RotorParams.load(None), None, SENSORS, n_runs=RUNS, n_revs=REVS,
                         seed=0, fidelity=truth_spec("realistic"), aircraft=AIRCRAFT)
    setup = _setup()
    u = setup.inputs_from_stamps(pulses, stamps)
    assert np.isfinite(u).all()
    same = calibrate_runs(setup, rec.z, {}, 8, u=u)
    np.testing.assert_allclose(cal.baseline, same.baseline, rtol=0,
                               atol=1e-12 * np.abs(same.baseline).max())
    assert (cal.gust["sigma_w_m_s"], cal.gust["length_m"]) == pytest.approx(
        (same.gust["sigma_w_m_s"], same.gust["length_m"]), rel=1e-12)
    assert (cal.process_noise_scale, cal.measurement_noise_scale) == pytest.approx(
        (same.process_noise_scale, same.measurement_noise_scale), rel=1e-9)
    # the Monte Carlo's inputs on the same runs: the same baseline, the noise nearly the same
    mc = calibrate_runs(setup, rec.z, {}, 8, u=setup.inputs_from_record(rec))
    np.testing.assert_allclose(cal.baseline, mc.baseline, rtol=0,
                               atol=1e-12 * np.abs(mc.baseline).max())
    assert cal.measurement_noise_scale == pytest.approx(mc.measurement_noise_scale, rel=0.1)


def test_the_node_flies_the_disturbance_aware_bank_and_analyze_sets_the_blind_one_beside(
        healthy, domain_picker):
    """--known-inputs rotor_speed --gust-model dryden with the bag's calibration: the node
    flies the gust the calibration learnt; `hums analyze` re-runs it from the bag's tacho and
    stamps to rounding and sets the blind bank's verdicts beside it, per run."""
    _, cal_path, tmp = healthy
    cal = Calibration.load(cal_path)
    res = _fly(tmp / "da", domain_picker("disturbance-aware-flight"), "--fault", "moisture",
               "--runs", "2", "--known-inputs", "rotor_speed", "--gust-model", "dryden",
               "--calibration", str(cal_path),
               # a calibration without healthy statistics (--folds 0, issue 28.9): the
               # verdict is not what this test checks
               "--design-from-defaults")
    assert (res["bank_known_inputs"], res["bank_gust_model"]) == ("rotor_speed", "dryden")
    cfg = json.loads(bagio.load_messages(res["bag"], [system_topics.MMAE_CONFIG_TOPIC])[
        system_topics.MMAE_CONFIG_TOPIC][0][1].data)
    assert cfg["gust_model"] == "dryden"
    assert (cfg["gust"]["sigma_w_m_s"], cfg["gust"]["length_m"]) == (
        cal.gust["sigma_w_m_s"], cal.gust["length_m"])
    r = analyze.analyze(res["bag"], tmp / "analysis", plots=False,
                        flown_calibration=str(cal_path))  # outside the flight's directory
    assert r["max_abs_prob_diff_stream"] <= 1e-9 and r["max_abs_prob_diff_batch"] <= 1e-9
    assert r["final_decisions_agree"]
    assert r["bank"]["kind"] == "disturbance_aware"
    bc = r["bank_comparison"]
    # the blind bank calibrated as the flown one was: from the same healthy bag
    assert bc["compared_bank"]["kind"] == "blind"
    assert "recorded flights" in bc["compared_bank"]["calibration_made"]
    remade = Calibration.load(bc["compared_bank"]["calibration"])
    assert (remade.provenance["known_inputs"], remade.provenance["gust_model"]) == ("none", "none")
    assert remade.provenance["bags"][0]["runs_complete"] == RUNS   # no inputs to wait for
    uncal = analyze.analyze(res["bag"], tmp / "analysis_uncal", plots=False,
                            compare_calibration="none",
                            flown_calibration=str(cal_path))["bank_comparison"]
    assert uncal["compared_bank"]["calibration"] == "none"
    assert [x["run"] for x in bc["runs"]] == [0, 1]
    assert [x["flown"] for x in bc["runs"]] == [x["offline_batch"] for x in r["runs"]]
    report = json.loads((tmp / "analysis" / "report.json").read_text())
    assert report["bank_comparison"]["runs"] == bc["runs"]
    assert "Bank comparison" in (tmp / "analysis" / "report.md").read_text()


def test_analyze_of_a_blind_flight_runs_the_disturbance_aware_bank_on_the_bags_tacho(healthy):
    """The blind flight beside the disturbance-aware bank: its u comes from the bag (never asked
    for), the node's rule applied (no u: predict only), its calibration given. Without a
    calibration for it, the comparison is skipped and says why."""
    res, cal_path, tmp = healthy
    r = analyze.analyze(res["bag"], tmp / "blind", plots=False,
                        compare_calibration=str(cal_path))
    assert r["bank"]["kind"] == "blind"
    bc = r["bank_comparison"]
    assert bc["compared_bank"]["kind"] == "disturbance_aware"
    assert bc["compared_bank"]["gust"]["sigma_w_m_s"] == Calibration.load(cal_path).gust[
        "sigma_w_m_s"]
    msgs = bagio.load_messages(res["bag"], ["/hums/sensors/hub", system_topics.TACHO_TOPIC])
    stamps = np.array([_stamp(m) for _, m in msgs["/hums/sensors/hub"]]).reshape(RUNS, -1)
    pulses = np.array([_stamp(m) for _, m in msgs[system_topics.TACHO_TOPIC]])
    # flight run r is simulate_truth's run r (tests/ros/test_realistic_flight.py)
    z = simulate_truth(RotorParams.load(None), None, SENSORS, n_runs=RUNS, n_revs=REVS, seed=0,
                       fidelity=truth_spec("realistic"), aircraft=AIRCRAFT).z
    setup = _setup(calibration_path=str(cal_path))
    u = setup.inputs_from_stamps(pulses, stamps)
    z = np.where(np.isfinite(u).all(axis=-1)[..., None], z, np.nan)
    bank = setup.bank()
    from hums_mmae.core.decisions import fitness_per_revolution
    q = fitness_per_revolution(bank.run(z, u=u).prob, N)[:, -1]
    assert [x["compared"] for x in bc["runs"]] == [bank.names[int(np.argmax(x))] for x in q]
    np.testing.assert_allclose([x["compared_fitness"] for x in bc["runs"]], q.max(axis=-1),
                               rtol=0, atol=1e-9)
    skipped = analyze.analyze(res["bag"], tmp / "blind2", plots=False)["bank_comparison"]
    assert "--compare-calibration" in skipped["skipped"]


def test_a_gust_model_without_its_figures_is_one_line_before_any_node_starts(tmp_path):
    r = subprocess.run([sys.executable, str(LAUNCH), "--gust-model", "dryden", "--runs", "1",
                        "--out", str(tmp_path / "f"), "--domain-id", "0"],
                       env=environment.localhost_env(0), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert "--gust-model dryden" in r.stderr and "gust_sigma_w" in r.stderr
    assert not (tmp_path / "f").exists()


def test_the_node_gust_ranges_are_the_cores():
    from hums_mmae.core import gust
    from hums_mmae.nodes import mmae_params
    assert mmae_params.GUST_SIGMA_RANGE == gust.SIGMA_RANGE_M_S
    assert mmae_params.GUST_LENGTH_RANGE == gust.LENGTH_RANGE_M
