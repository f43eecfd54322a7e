"""E36's average kept as a run streams (core/innovation_average.py): the running per-phase sum
of the baseline filter's whitened innovations gives the offline E36 features and E37 decision
of the same samples (InnovationTSADecision.statistics / decide), samples with a missing channel
are left out, a run whose average misses a phase for dropped samples is E31's and one that
misses it for a lost sensor is not decided, said so."""

import numpy as np
import pytest

from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.innovation_average import RunInnovationAverage
from hums_mmae.core.innovation_decision import InnovationTSADecision, innovation_features
from hums_mmae.core.sequential import run_evidence

N, REVS, M = 16, 12, 3
PSI = 2.0 * np.pi * np.arange(N) / N
SIGNATURES = np.zeros((2, N, M))             # the faults' periodic means in the innovations
SIGNATURES[0, :, 0] = 0.6 * np.cos(PSI)
SIGNATURES[0, :, 1] = 0.4 * np.cos(2 * PSI)
SIGNATURES[1, :, 2] = 0.5 * np.sin(PSI)
PHASE = np.arange(REVS * N) % N


def runs(rng, n, fault=None):
    """(log_lik (n, samples, 3), innovations (n, samples, M)): white innovations, a run-constant
    periodic offset on channel 0 (the flight condition's misfit), fault j's periodic mean."""
    nu = rng.standard_normal((n, REVS * N, M))
    nu[:, :, 0] += 1.5 * rng.standard_normal(n)[:, None] * np.cos(PSI)[PHASE][None]
    if fault is not None:
        nu += SIGNATURES[fault][PHASE][None]
    means = np.concatenate([np.zeros((1, N, M)), SIGNATURES])[:, PHASE]   # (3, samples, M)
    log_lik = -0.5 * np.sum((nu[:, :, None, :] - np.moveaxis(means, 0, 1)[None]) ** 2, axis=-1)
    return log_lik, nu


@pytest.fixture(scope='module')
def learnt():
    log_lik, nu = runs(np.random.default_rng(4601), 30)
    return InnovationTSADecision.learn(log_lik, nu, PHASE, N,
                                       innovation_features(SIGNATURES[:, PHASE], PHASE, N), 0.05)


def stream(average, nu, accepted, complete):
    """Feed one run as the node does: an accepted sample with every channel enters, one with
    a missing channel is counted (skip)."""
    average.reset()
    for k in range(nu.shape[0]):
        if accepted[k] and complete[k]:
            average.add(PHASE[k], nu[k])
        elif accepted[k]:
            average.skip()


def test_streamed_average_is_the_offline_decision(learnt):
    rng = np.random.default_rng(4602)
    parts = [runs(rng, 8), runs(rng, 8, fault=0), runs(rng, 8, fault=1)]
    log_lik = np.concatenate([p[0] for p in parts])
    nu = np.concatenate([p[1] for p in parts])
    accepted = rng.random(nu.shape[:2]) > 0.05          # dropped / rejected samples
    complete = rng.random(nu.shape[:2]) > 0.05          # samples with a channel missing
    nu_live = np.where(complete[..., None], nu, 0.0)    # the general path's zeros there
    used = accepted & complete
    t, nearest, ok = learnt.statistics(nu_live, PHASE, used)
    offline = learnt.decide(log_lik, nu_live, PHASE, used)
    assert ok.all() and len(set(offline.tolist())) == 3     # every hypothesis named somewhere
    average = RunInnovationAverage(N, M)
    sums = run_evidence(log_lik, accepted)[0]
    for r in range(nu.shape[0]):
        stream(average, nu_live[r], accepted[r], complete[r])
        d = average.decide(learnt, sums[r])
        assert d.complete and d.missing_phases == 0
        assert d.identified == offline[r] and d.nearest == nearest[r]
        assert d.statistic == pytest.approx(t[r], rel=1e-12, abs=1e-12)
    # the memory is (N, m) sums and N counts, whatever the run's length
    assert average.sums.shape == (N, M) and average.counts.sum() == used[-1].sum()


def test_samples_with_a_missing_channel_are_left_out(learnt):
    """The whitened innovation of a subset of the channels is another statistic: averaged as
    zeros it would shrink the run's features toward zero (toward a detection of -mu)."""
    rng = np.random.default_rng(4603)
    log_lik, nu = runs(rng, 1, fault=0)
    complete = np.ones(REVS * N, bool)
    complete[: REVS * N // 2] = False                    # a stream lost for half the run
    average = RunInnovationAverage(N, M)
    stream(average, nu[0], np.ones(REVS * N, bool), complete)
    np.testing.assert_allclose(average.tsa(), nu[0, complete].reshape(-1, N, M).mean(axis=0),
                               rtol=1e-12, atol=1e-12)


def test_a_run_missing_a_phase_is_decided_by_e31_and_says_so(learnt):
    rng = np.random.default_rng(4604)
    log_lik, nu = runs(rng, 1, fault=1)
    accepted = np.ones(REVS * N, bool)
    accepted[5::N] = False                               # phase 5 dropped in every revolution
    average = RunInnovationAverage(N, M)
    stream(average, nu[0], accepted, np.ones(REVS * N, bool))
    sums = run_evidence(log_lik, accepted[None])[0][0]
    d = average.decide(learnt, sums)
    assert not d.complete and d.missing_phases == 1 and np.isnan(d.statistic)
    assert d.identified == learnt.decide(log_lik, nu, PHASE, accepted[None])[0] \
        == learnt.evidence.decide_sums(sums[None])[0]


def test_a_run_whose_sensor_is_lost_is_not_decided(learnt):
    """A phase missing for a missing channel: E31's evidence is of fewer channels than the runs
    its statistics were learnt from, so the run is flagged, not decided (nor is a run without
    an accepted sample)."""
    rng = np.random.default_rng(4605)
    log_lik, nu = runs(rng, 1)
    accepted = np.ones(REVS * N, bool)
    average = RunInnovationAverage(N, M)
    stream(average, nu[0], accepted, np.zeros(REVS * N, bool))     # a stream lost all run
    d = average.decide(learnt, log_lik[0].sum(axis=0))
    assert d.flagged and d.identified == -1 and not d.complete and d.missing_phases == N
    assert f'{REVS * N} of {REVS * N} accepted samples lacked one' in d.reason
    stream(average, nu[0], np.zeros(REVS * N, bool), accepted)     # nothing accepted
    d = average.decide(learnt, np.zeros(3))
    assert d.flagged and d.identified == -1 and d.reason == 'no sample accepted'


def test_bad_inputs_are_named_errors(learnt):
    with pytest.raises(ParameterError, match='>= 1'):
        RunInnovationAverage(0, M)
    with pytest.raises(DimensionError, match='samples per rev'):
        RunInnovationAverage(2 * N, M).decide(learnt, np.zeros(3))
