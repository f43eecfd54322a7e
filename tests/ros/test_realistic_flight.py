"""End to end on a truth that is not the filters' model: the truth node flies the realistic
aircraft (docs/rotor.md, truth fidelity), whose rotor speed varies, so the samples (taken at fixed
azimuths) and the tacho pulses come at the times of the real rotor, not on the nominal grid. The
MMAE node must keep its phase from the tacho: checked against the simulation of the same runs,
independently of the node's alignment code."""

import json
import subprocess
import sys

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration
from hums_mmae.tools import bagio, fly
from hums_runtime import environment, system_topics
from hums_sensors import SensorSet
from hums_sensors.messages import TACHO_HISTORY_RUN
from hums_truth.fidelity import truth_spec
from hums_truth.params import RotorParams
from hums_truth.record import TACHO_HISTORY_REVS
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
RUNS, AIRCRAFT, SEED = 2, 1, 3


def _stamp(m) -> int:
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


@pytest.fixture(scope="module")
def realistic_flight(tmp_path_factory, warm_models, domain_picker):
    out = tmp_path_factory.mktemp("realistic") / "flight"
    dom = domain_picker("realistic-flight")
    r = subprocess.run([sys.executable, str(LAUNCH), "--fault", "lag_damper", "--level", "3",
                        "--sensors", "tip", "--truth", "realistic", "--aircraft", str(AIRCRAFT),
                        "--seed", str(SEED), "--rtf", "4", "--runs", str(RUNS), "--fly-all",
                        "--quiet", "--out", str(out), "--domain-id", str(dom), "--json"],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(None), Fault("lag_damper", level=3, blade=0), sensors,
                         n_runs=RUNS, n_revs=5, seed=SEED, fidelity=truth_spec("realistic"),
                         aircraft=AIRCRAFT)
    return json.loads(r.stdout), rec


def test_samples_and_tacho_carry_the_real_rotor_times(realistic_flight):
    res, rec = realistic_flight
    msgs = bagio.load_messages(res["bag"], ["/hums/sensors/tip", system_topics.TACHO_TOPIC,
                                            system_topics.TRUTH_CONFIG_TOPIC])
    tip, tacho = msgs["/hums/sensors/tip"], msgs[system_topics.TACHO_TOPIC]
    cfg = json.loads(msgs[system_topics.TRUTH_CONFIG_TOPIC][0][1].data)
    assert cfg["truth_fidelity"] == "realistic" and cfg["aircraft"] == AIRCRAFT
    z = np.array([[*m.position, *m.velocity] for _, m in tip])
    np.testing.assert_array_equal(z, rec.z.reshape(-1, rec.z.shape[-1]))   # the same runs
    # the flight's time of each sample: run r starts where run r-1's last revolution ends
    t = rec.sample_times()
    ends = t[:, -1] + (t[:, -1] - t[:, -2])
    t_flight = (np.concatenate([[0.0], np.cumsum(ends)[:-1]])[:, None] + t).ravel()
    stamps = np.array([_stamp(m) for _, m in tip])
    assert np.abs((stamps - stamps[0]) - np.round(t_flight * 1e9)).max() <= 1   # ns rounding
    # the truth's pre-roll first (pre_roll_tacho_revs: the tacho's history before run 0,
    # tests/ros/test_tacho_pre_roll.py), then the runs' own pulses, tested here
    history = [m for _, m in tacho if m.run == TACHO_HISTORY_RUN]
    assert len(history) == TACHO_HISTORY_REVS and _stamp(history[-1]) < stamps[0]
    tacho = tacho[len(history):]
    pulses = np.array([_stamp(m) for _, m in tacho])
    assert len(pulses) == RUNS * 5
    np.testing.assert_array_equal(pulses, stamps[::rec.samples_per_rev])
    # the pulse intervals follow Omega(t): they differ from the nominal period by the governor's
    # droop and oscillation (~1 %), and each pulse carries that revolution's mean speed
    nominal = 2 * np.pi / RotorParams.load(None).rotor_speed
    periods = np.diff(pulses) / 1e9
    assert 1e-4 < np.abs(periods / nominal - 1).max() < 0.03
    speeds = np.array([m.rotor_speed_rad_s for _, m in tacho])
    np.testing.assert_allclose(speeds[:-1][np.diff([m.run for _, m in tacho]) == 0],
                               2 * np.pi / periods[np.diff([m.run for _, m in tacho]) == 0],
                               rtol=1e-6)


def test_the_mmae_node_keeps_its_phase_from_the_tacho(realistic_flight):
    """Nothing rejected, and the node's probabilities are the bank run on the simulated runs
    from phase 0 (independent of the node's alignment): a phase slip of one sample would not
    reproduce them."""
    res, rec = realistic_flight
    assert all(d["samples_rejected"] == 0 for d in res["decisions"])
    got = bagio.load_messages(res["bag"], [system_topics.PROB_TOPIC])[system_topics.PROB_TOPIC]
    prob = {(m.run, m.sample): np.asarray(m.probabilities) for _, m in got}
    assert len(prob) == rec.z.shape[0] * rec.z.shape[1]
    setup = BankSetup(SensorSet.from_names(["tip"], noise={"tip": 1e-3}), level=3)
    bank = setup.bank()
    bank.reset(RUNS)
    hist = bank.run(rec.z)
    node = np.stack([[prob[(r, k)] for k in range(rec.z.shape[1])] for r in range(RUNS)])
    assert np.abs(node - hist.prob).max() < 1e-9


def test_the_demo_flies_the_realistic_aircraft_with_its_shipped_calibration(tmp_path, warm_models,
                                                                           domain_id):
    """`make demo` is `hums fly --demo` (here at 4x): the realistic aircraft, its calibration
    from the ament index, the ground station's sequential verdict from the shipped verdict
    design (issue 30), and a complete, named verdict with nothing lost."""
    from hums_mmae.tools.options import DEMO

    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fly", "--demo", "--rtf", "4",
                        "--out", str(tmp_path / "demo"), "--domain-id", str(domain_id),
                        "--json"], env=environment.localhost_env(domain_id),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    res = json.loads(r.stdout)
    assert res["truth"] == {"fidelity": DEMO["truth"], "aircraft": DEMO["aircraft"]}
    shipped = environment.resolve_package_uri(DEMO["calibration"])
    assert res["bank_calibration"] == shipped
    # the disturbance-aware bank (E16 known inputs, E18 gust states) that the file was made for
    assert (res["bank_known_inputs"], res["bank_gust_model"]) == (DEMO["known_inputs"],
                                                                  DEMO["gust_model"])
    v = res["verdict"]
    assert v["complete"] and v["decision"] == "damage" and v["last_identified"] == DEMO["fault"]
    # issue 30: the sequential verdict names the fault within 3 runs at alpha = beta = 0.01,
    # with what the N-of-n_D test would have needed
    assert v["verdict_mode"] == "sequential" and v["fault"] == DEMO["fault"]
    assert 1 <= v["runs_used"] <= 3 and (v["alpha"], v["beta"]) == (0.01, 0.01)
    assert v["n_of_nd_N"] > v["runs_used"] and "N-of-n_D at the same rates" in v["text"]
    assert v["calibration"] == environment.resolve_package_uri(DEMO["verdict_design"])
    assert res["lost_messages"] == {}
    cfg = json.loads(bagio.load_messages(res["bag"], [system_topics.TRUTH_CONFIG_TOPIC])[
        system_topics.TRUTH_CONFIG_TOPIC][0][1].data)
    assert (cfg["truth_fidelity"], cfg["aircraft"], cfg["fault"]) == (
        DEMO["truth"], DEMO["aircraft"], DEMO["fault"])


def test_calibrating_from_a_recorded_realistic_flight_equals_the_simulated_calibration(
        tmp_path, warm_models, domain_id):
    """The operator workflow on a rotor that is not the model: fly healthy runs of the realistic
    aircraft (recorded; its rotor speed varies), `hums calibrate` the bag. Flight run r is
    simulate_truth's run r of the same seed, so the calibration from the bag (through the MMAE
    node's aligner and the tacho) must be the one from the simulated runs."""
    env = environment.localhost_env(domain_id)
    flight = tmp_path / "healthy"
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fly", "--fault", "none",
                        "--runs", "5", "--sensors", "hub", "--truth", "realistic",
                        "--aircraft", str(AIRCRAFT), "--rtf", "5", "--fly-all", "--quiet",
                        "--out", str(flight), "--domain-id", str(domain_id)], env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    cals = {}
    for name, source in (("bag", [str(flight)]),
                         ("sim", ["--simulate", "--truth", "realistic", "--aircraft",
                                  str(AIRCRAFT), "--runs", "5"])):
        out = tmp_path / f"{name}.json"
        c = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate", *source,
                            "--sensors", "hub", "--out", str(out)], env=env,
                           capture_output=True, text=True, timeout=600)
        assert c.returncode == 0, c.stderr[-3000:]
        cals[name] = Calibration.load(out)    # file version 2: the figures per regime
    assert cals["bag"].provenance["runs_used"] == 5
    scale = np.abs(cals["sim"].baseline).max()
    np.testing.assert_allclose(cals["bag"].baseline, cals["sim"].baseline, rtol=0,
                               atol=1e-12 * scale)
    assert cals["bag"].measurement_noise_scale == pytest.approx(
        cals["sim"].measurement_noise_scale, rel=1e-9)
