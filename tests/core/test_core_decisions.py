"""Per-revolution fitness (E10), decisions (E11), the live revolution decider."""

import numpy as np
import pytest

from hums_mmae.core.decisions import (
    RevolutionDecider,
    decide,
    fitness_per_revolution,
    revolution_layout,
    single_run_decision,
)
from hums_mmae.core.errors import DimensionError, ParameterError


def _random_prob(rng, runs, samples, n_hyp):
    p = rng.random((runs, samples, n_hyp))
    return p / p.sum(axis=-1, keepdims=True)


def test_fitness_is_e10_over_aligned_revolutions(rng):
    prob = _random_prob(rng, 2, 4 * 6 + 3, 3)
    q = fitness_per_revolution(prob, 6)
    assert q.shape == (2, 4, 3)
    rev2 = prob[:, 12:18]
    np.testing.assert_allclose(q[:, 2], rev2.sum(axis=1) / rev2.sum(axis=(1, 2))[:, None])
    np.testing.assert_allclose(q.sum(axis=-1), 1.0)


def test_partial_first_revolution_is_skipped(rng):
    prob = _random_prob(rng, 1, 20, 2)
    layout = revolution_layout(20, 6, phase0=4)
    assert (layout.first_sample, layout.n_revs, layout.skipped_leading, layout.dropped_trailing) == (2, 3, 2, 0)
    q = fitness_per_revolution(prob, 6, phase0=4)
    np.testing.assert_allclose(q[0, 0], prob[0, 2:8].mean(axis=0))
    assert revolution_layout(5, 6, phase0=0).n_revs == 0
    with pytest.raises(ParameterError):
        revolution_layout(10, 6, phase0=6)
    with pytest.raises(DimensionError):
        fitness_per_revolution(prob[0], 6)


def test_decide_and_single_run_verdict(rng):
    decision = decide(np.array([[0.2, 0.5, 0.3], [0.6, 0.3, 0.1], [0.4, 0.4, 0.2]]), baseline=0)
    assert decision.identified.tolist() == [1, 0, 0]  # a tie goes to the lower index
    assert decision.detected.tolist() == [True, False, False]
    with pytest.raises(ParameterError):
        decide(np.ones((2, 3)) / 3, baseline=3)
    prob = np.zeros((1, 5 * 4, 3))
    prob[0, :, 0] = 1.0
    prob[0, 16:, :] = [0.1, 0.1, 0.8]  # only the 5th revolution favours model 2
    verdict = single_run_decision(prob, 4)
    assert verdict.identified.tolist() == [2] and verdict.detected.tolist() == [True]
    with pytest.raises(ParameterError, match="5 complete revolutions"):
        single_run_decision(prob[:, 1:], 4)


def test_live_decider_matches_batch_fitness(rng):
    prob = _random_prob(rng, 3, 33, 4)
    phase0 = 5
    expected = fitness_per_revolution(prob, 7, phase0=phase0)
    decider = RevolutionDecider(7, baseline=0, verdict_revolution=3)
    decisions = []
    for i in range(prob.shape[1]):
        out = decider.push(prob[:, i], (phase0 + i) % 7)
        if out is not None:
            decisions.append(out)
    # the last 3 samples are an open revolution
    assert len(decisions) == expected.shape[1] == 4 and decider.skipped == 2
    for rev, decision in enumerate(decisions):
        np.testing.assert_allclose(decision.fitness, expected[:, rev])
        np.testing.assert_array_equal(decision.identified, np.argmax(expected[:, rev], axis=-1))
    np.testing.assert_allclose(decider.verdict.fitness, expected[:, 2])


def test_live_decider_drops_a_revolution_with_a_gap():
    decider = RevolutionDecider(4)
    p = np.array([0.5, 0.5])
    out = [decider.push(p, phase) for phase in (0, 1, 3, 0, 1, 2, 3)]
    assert out[2] is None and out[-1] is not None and decider.revolutions == 1
    assert decider.skipped == 3  # the two samples of the broken revolution and the orphan
