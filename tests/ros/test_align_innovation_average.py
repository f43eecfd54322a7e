"""E37 in the node's live path without ROS (nodes/align.OnlineMMAE with an InnovationTSADecision):
a real bank's live steps fed sample by sample, with a lost sample and a stream lost for part of
a run, give the final decisions and statistics of the offline decide on the offline bank's runs
(docs/method.md section 4, "E37 in the MMAE node"); a run that loses a phase is E31's, counted;
one that loses a sensor is flagged, not decided."""

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.innovation_decision import InnovationTSADecision, innovation_signatures
from hums_mmae.core.sequential import run_evidence
from hums_mmae.nodes.align import OnlineMMAE, ReadySample
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

N, REVS, HEALTHY = 128, 5, 9
P_FA = 0.2           # a small calibration: the 8th of 9 leave-one-out maxima (E37)
DT = 1e6             # ns per sample: the stamps only order the samples here
SENSORS = SensorSet.from_names(["tip"], noise={"tip": 1e-3})


@pytest.fixture(scope="module")
def learnt():
    setup = BankSetup(SENSORS, level=3, decision="innovation_tsa", design_p_fa=P_FA)
    bank = setup.bank()
    params = RotorParams.load(None)
    healthy = simulate_truth(params, None, SENSORS, n_runs=HEALTHY, n_revs=REVS, seed=4701)
    hist = bank.run(healthy.z, store_residuals=True)
    rule = InnovationTSADecision.learn(hist.log_lik, hist.norm_residual[:, :, 0, :], hist.phase,
                                       N, innovation_signatures(bank, N, REVS), P_FA,
                                       hist.rejected == 0)
    return setup, rule


def _flight(params):
    """Two healthy and two pitch-link runs (level 3) of the truth."""
    healthy = simulate_truth(params, None, SENSORS, n_runs=2, n_revs=REVS, seed=4702)
    damaged = simulate_truth(params, Fault("pitch_link", level=3, blade=0), SENSORS, n_runs=2,
                             n_revs=REVS, seed=4703)
    return np.concatenate([healthy.z, damaged.z])


def _stream(online, z, skip=()):
    """Every sample of every run through OnlineMMAE.process as the aligner releases them; the
    samples in ``skip`` (run, sample) never arrive (the node's predict-only gap)."""
    decisions = []
    for r in range(z.shape[0]):
        for k in range(z.shape[1]):
            if (r, k) in skip:
                continue
            i = r * z.shape[1] + k
            rs = ReadySample(int(i * DT), i, r, k // N, k % N, z[r, k].copy(), (), 0.0)
            decisions += online.process(rs, DT)[1]
    return {d.run: d for d in decisions if d.final}


def test_live_final_decisions_are_the_offline_e37(learnt):
    setup, rule = learnt
    z = _flight(RotorParams.load(None))
    z[1, 200:400, :3] = np.nan          # run 1: the tip position stream lost for 200 samples
    skip = {(2, 77), (3, 300), (3, 301)}
    bank = setup.bank()
    online = OnlineMMAE(bank, N, REVS, evidence=rule)
    finals = _stream(online, z, skip)
    offline_z = z.copy()
    for r, k in skip:
        offline_z[r, k] = np.nan       # a lost sample: predict only, offline as live
    hist = setup.bank().run(offline_z, store_residuals=True)
    accepted = (hist.rejected == 0) & ~hist.missing.all(axis=-1)
    used = accepted & ~hist.missing.any(axis=-1)   # E36: the samples with every channel
    t, nearest, ok = rule.statistics(hist.norm_residual[:, :, 0, :], hist.phase, used)
    offline = rule.decide(hist.log_lik, hist.norm_residual[:, :, 0, :], hist.phase, used)
    assert ok.all() and offline.tolist()[2:] == [1, 1] and offline.tolist()[:2] == [0, 0]
    assert sorted(finals) == [0, 1, 2, 3]
    sums = run_evidence(hist.log_lik, accepted)[0]
    for r, d in finals.items():
        assert d.identified == offline[r] and d.detected == (offline[r] != 0)
        np.testing.assert_allclose(d.log_lik_sum, sums[r], rtol=1e-9, atol=1e-6)
    assert online.last_average.statistic == pytest.approx(t[3], rel=1e-9)
    assert online.last_average.nearest == nearest[3] and online.e31_fallback_runs == 0


def test_a_run_that_loses_a_sensor_is_flagged_not_decided(learnt):
    """The tip position stream lost for a whole run: every accepted sample lacks its channels,
    E36 has no sample and E31's evidence is of the other channels only: the final decision is
    flagged (identified -1, not detected), the other revolutions stay E11's, it is counted."""
    from hums_mmae.core.innovation_average import NO_INNOVATION_AVERAGE
    setup, rule = learnt
    z = _flight(RotorParams.load(None))[:2]
    z[1, :, :3] = np.nan
    online = OnlineMMAE(setup.bank(), N, REVS, evidence=rule)
    finals = _stream(online, z)
    assert not finals[0].flagged and finals[0].identified == 0
    f = finals[1]
    assert f.flagged and f.flag == NO_INNOVATION_AVERAGE and f.identified == -1 and not f.detected
    assert "640 of 640 accepted samples lacked one" in f.flag_reason
    assert online.undecided_runs == 1 and online.e31_fallback_runs == 0


def test_a_run_that_loses_a_phase_is_decided_by_e31_and_counted(learnt):
    setup, rule = learnt
    z = _flight(RotorParams.load(None))[2:3]
    skip = {(0, k) for k in range(40, REVS * N, N)}   # phase 40 lost in every revolution
    online = OnlineMMAE(setup.bank(), N, REVS, evidence=rule)
    final = _stream(online, z, skip)[0]
    assert online.e31_fallback_runs == 1 and not online.last_average.complete
    assert online.last_average.missing_phases == 1
    assert final.identified == int(rule.evidence.decide_sums(final.log_lik_sum[None])[0])
