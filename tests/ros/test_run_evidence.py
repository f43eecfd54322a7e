"""Per-run evidence (E19, docs/method.md 6.1): the MMAE node publishes, with each run's final
decision, every hypothesis's summed log-likelihood over the run's accepted samples and its ratio
to the baseline on /hums/mmae/run_evidence (hums_interfaces/RunEvidence, latched), and the
recorder keeps it. A flight of the ideal truth through every node: one message per run, equal to
core.sequential.run_evidence of the offline bank on the same runs (to rounding), the identified
model that of the run's final decision."""

import json
import subprocess
import sys

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.sequential import run_evidence
from hums_mmae.tools import bagio, fly
from hums_runtime import environment, system_topics
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
RUNS, SEED, N, REVS = 3, 5, 128, 5


@pytest.fixture(scope="module")
def flight(tmp_path_factory, warm_models, domain_picker):
    out = tmp_path_factory.mktemp("evidence") / "flight"
    dom = domain_picker("run-evidence-flight")
    r = subprocess.run([sys.executable, str(LAUNCH), "--fault", "pitch_link", "--level", "3",
                        "--sensors", "tip", "--seed", str(SEED), "--rtf", "4", "--runs",
                        str(RUNS), "--fly-all", "--quiet", "--out", str(out),
                        "--domain-id", str(dom), "--json"],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    res = json.loads(r.stdout)
    msgs = bagio.load_messages(res["bag"], [system_topics.EVIDENCE_TOPIC,
                                            system_topics.DECISION_TOPIC])
    return res, msgs


def test_run_evidence_is_the_offline_banks_summed_log_likelihoods(flight):
    res, msgs = flight
    ev = [m for _, m in msgs[system_topics.EVIDENCE_TOPIC]]
    assert [m.run for m in ev] == list(range(RUNS))
    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(None), Fault("pitch_link", level=3, blade=0), sensors,
                         n_runs=RUNS, n_revs=REVS, seed=SEED)
    bank = BankSetup(sensors, level=3).bank()
    bank.reset(RUNS)
    hist = bank.run(rec.z)
    L, lr, used = run_evidence(hist.log_lik, hist.rejected == 0)
    finals = {m.run: m for _, m in msgs[system_topics.DECISION_TOPIC] if m.final}
    for m in ev:
        assert list(m.hypothesis_names) == list(bank.names)
        np.testing.assert_allclose(m.log_likelihood_sums, L[m.run], rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(m.log_likelihood_ratios, lr[m.run], rtol=1e-9, atol=1e-6)
        assert m.log_likelihood_ratios[0] == 0.0
        assert m.samples_used == used[m.run] == REVS * N and m.samples_rejected == 0
        d = finals[m.run]
        assert (m.identified_index, m.identified_name, m.detected) == \
            (d.identified_index, d.identified_name, d.detected)
        assert m.header.stamp == d.header.stamp
    # the evidence names the fault flown: pitch link's ratio is the largest in every run
    assert all(int(np.argmax(m.log_likelihood_ratios)) == 1 for m in ev)
