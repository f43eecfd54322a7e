"""Per-run evidence (E19, docs/method.md 6.1): the MMAE node publishes, with each run's final
decision, every hypothesis's summed log-likelihood over the run's accepted samples and its ratio
to the baseline on /hums/mmae/run_evidence (hums_interfaces/RunEvidence, latched), and the
recorder keeps it. A flight of the ideal truth through every node: one message per run, equal to
core.sequential.run_evidence of the offline bank on the same runs (to rounding), the identified
model that of the run's final decision."""

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.sequential import run_evidence
from hums_mmae.tools import bagio
from hums_runtime import system_topics

pytestmark = pytest.mark.ros
RUNS, N, REVS = 3, 128, 5   # conftest.PITCH_LINK_FLIGHT's, at the default samples per revolution


@pytest.fixture(scope="module")
def flight(pitch_link_flight):
    _, res = pitch_link_flight
    msgs = bagio.load_messages(res["bag"], [system_topics.EVIDENCE_TOPIC,
                                            system_topics.DECISION_TOPIC])
    return res, msgs


def test_run_evidence_is_the_offline_banks_summed_log_likelihoods(flight,
                                                                 pitch_link_flight_truth):
    res, msgs = flight
    ev = [m for _, m in msgs[system_topics.EVIDENCE_TOPIC]]
    assert [m.run for m in ev] == list(range(RUNS))
    rec, sensors = pitch_link_flight_truth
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
