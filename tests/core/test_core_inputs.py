"""Known inputs (E16): a model's b and d are dimension-checked fields, and a bank with inputs
is exactly the bank without them run on the data less the inputs' own deterministic response.

The Kalman filter is linear and its gains do not depend on the data: the response of a known
input u, x^u_{k+1} = phi x^u_k + b u_k, y^u_k = h x^u_k + d u_k (from x^u_0 = 0), is carried by
every hypothesis's filter exactly, so filter(z, u) and filter_without_inputs(z - y^u_j) give the
same residuals and likelihoods for hypothesis j. With several hypotheses the responses differ
(each its own b, d, phi), so the equivalence is checked one hypothesis at a time through its
log-likelihood, and the bank as a whole through every path (general, fast, live step, riccati).
"""

import dataclasses

import numpy as np
import pytest

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.model import DiscreteModel

INPUTS = ("rotor_speed_deviation", "rotor_acceleration")


def _with_inputs(model, rng, p=2):
    n_ph, n, m = model.n_phases, model.n_states, model.n_channels
    return dataclasses.replace(model, inputs=INPUTS[:p], b=rng.standard_normal((n_ph, n, p)),
                               d=rng.standard_normal((n_ph, m, p)))


def _input_response(model, u, phase0=0):
    """y^u (runs, samples, m) of the model's own input dynamics from rest."""
    n_runs, n_samples, _ = u.shape
    x = np.zeros((n_runs, model.n_states))
    y = np.empty((n_runs, n_samples, model.n_channels))
    for i in range(n_samples):
        k = (phase0 + i) % model.n_phases
        y[:, i] = x @ model.h[k].T + u[:, i] @ model.d[k].T
        x = x @ model.phi[k].T + u[:, i] @ model.b[k].T
    return y


@pytest.fixture
def models(random_model, rng):
    return [_with_inputs(random_model(rng, n_phases=8, n=n, m=3, name=f"h{j}", stability=0.95),
                         rng) for j, n in enumerate((3, 5, 4))]


def test_model_checks_its_input_fields(random_model, rng):
    base = random_model(rng, n_phases=4, n=3, m=2)
    assert base.n_inputs == 0 and base.b.shape == (4, 3, 0) and base.d.shape == (4, 2, 0)
    with pytest.raises(DimensionError, match="b is missing"):
        dataclasses.replace(base, inputs=("speed",), b=None, d=None)
    with pytest.raises(DimensionError, match=r"b must have shape \(4, 3, 1\)"):
        dataclasses.replace(base, inputs=("speed",), b=np.zeros((4, 2, 1)), d=np.zeros((4, 2, 1)))
    with pytest.raises(DimensionError, match=r"d must have shape \(4, 2, 2\)"):
        dataclasses.replace(base, inputs=("a", "b"), b=np.zeros((4, 3, 2)), d=np.zeros((4, 2, 1)))
    with pytest.raises(ParameterError, match="unique"):
        dataclasses.replace(base, inputs=("a", "a"), b=np.zeros((4, 3, 2)), d=np.zeros((4, 2, 2)))
    with pytest.raises(ParameterError, match="NaN"):
        dataclasses.replace(base, inputs=("a",), b=np.full((4, 3, 1), np.nan), d=np.zeros((4, 2, 1)))
    model = _with_inputs(base, rng)
    assert model.n_inputs == 2 and not model.b.flags.writeable
    assert model.select_channels([1]).d.shape == (4, 1, 2)
    assert model.without_inputs().n_inputs == 0
    # the gains never depend on known inputs: the covariance fingerprint is the same
    assert model.fingerprint == base.fingerprint
    made = DiscreteModel.create(np.eye(2) * 0.5, np.ones((1, 2)), np.eye(2), np.eye(1),
                                n_phases=3, inputs=("speed",), b=np.ones((2, 1)))
    assert made.b.shape == (3, 2, 1) and not made.d.any()


def test_bank_refuses_mixed_or_missing_inputs(models, random_model, rng):
    blind = random_model(rng, n_phases=8, n=3, m=3)
    with pytest.raises(DimensionError, match="same known inputs"):
        FilterBank([models[0], blind])
    bank = FilterBank(models)
    z = rng.standard_normal((2, 10, 3))
    with pytest.raises(ParameterError, match="known inputs"):
        bank.run(z)
    with pytest.raises(DimensionError, match=r"u must have shape \(2, 10, 2\)"):
        bank.run(z, u=np.zeros((2, 10, 1)))
    with pytest.raises(DimensionError, match="no known inputs"):
        FilterBank([blind]).run(z, u=np.zeros((2, 10, 2)))
    assert bank.inputs == INPUTS


@pytest.mark.parametrize("gains", ["periodic", "riccati"])
@pytest.mark.parametrize("n_runs", [1, 4])
def test_inputs_equal_the_blind_filter_on_the_data_less_their_response(models, simulate, rng,
                                                                       gains, n_runs):
    """Per hypothesis j: log f_j(z, u) == log f_j of the input-blind filter on z - y^u_j, every
    sample, with missing channels (the general path) among complete stretches (the fast path).
    Tolerance: a run off the cache rejoins it once every hypothesis's covariance is within
    rejoin_rtol = 1e-9 of the cached one, so a one-hypothesis bank rejoins a few samples earlier
    than the bank of three: ~1e-9 relative in the samples between."""
    n_samples, phase0 = 5 * 8 + 3, 2
    u = rng.standard_normal((n_runs, n_samples, 2))
    z = simulate(models[1].without_inputs(), n_runs, n_samples, rng, phase0=phase0)
    z = z + _input_response(models[1], u, phase0)
    z[:, 7, 1] = np.nan          # a dropout: the general path, off the cache and back
    with_inputs = FilterBank(models, p_min=0.0, gains=gains).run(z, phase0=phase0, u=u)
    for j, model in enumerate(models):
        blind = FilterBank([model.without_inputs()], p_min=0.0, gains=gains)
        ref = blind.run(z - _input_response(model, u, phase0), phase0=phase0)
        np.testing.assert_allclose(with_inputs.log_lik[..., j], ref.log_lik[..., 0],
                                   rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(with_inputs.norm_residual[..., j, :],
                                   ref.norm_residual[..., 0, :], rtol=0, atol=1e-7)
    assert not with_inputs.input_missing.any()


def test_true_inputs_identify_the_hypothesis_that_ignoring_them_misses(random_model, rng):
    """The same hypotheses, differing only in how the input drives them: with the measured
    input the bank names the true one; blind to it (u = 0) it cannot."""
    base = random_model(rng, n_phases=8, n=3, m=2, stability=0.8, r_scale=1.0)
    n_ph, n, m = base.n_phases, base.n_states, base.n_channels
    hyps = [dataclasses.replace(base, name=f"h{j}", inputs=("speed",),
                                b=rng.standard_normal((n_ph, n, 1)),
                                d=rng.standard_normal((n_ph, m, 1)) * 3.0) for j in range(3)]
    u = rng.standard_normal((20, 80, 1))
    from tests.core.conftest import simulate as sim
    z = sim(base, 20, 80, rng) + _input_response(hyps[2], u)
    seen = FilterBank(hyps, p_min=5e-4).run(z, u=u).prob[:, -8:].mean(axis=1)
    assert (seen.argmax(axis=1) == 2).mean() >= 0.95
    blind = FilterBank(hyps, p_min=5e-4).run(z, u=np.zeros_like(u)).prob[:, -8:].mean(axis=1)
    assert (blind.argmax(axis=1) == 2).mean() < 0.7


def test_live_step_with_inputs_equals_the_batch(models, simulate, rng):
    n_samples = 3 * 8
    u = rng.standard_normal((1, n_samples, 2))
    z = simulate(models[0].without_inputs(), 1, n_samples, rng) + _input_response(models[0], u)
    batch = FilterBank(models, p_min=5e-4).run(z, u=u)
    live = FilterBank(models, p_min=5e-4)
    live.reset(1)
    probs = np.stack([live.step(z[:, i], u=u[:, i]).prob[0] for i in range(n_samples)])
    np.testing.assert_allclose(probs, batch.prob[0], rtol=0, atol=1e-12)


def test_a_lost_input_is_taken_as_zero_and_flagged(models, simulate, rng):
    u = rng.standard_normal((2, 20, 2))
    z = simulate(models[0].without_inputs(), 2, 20, rng)
    lost = u.copy()
    lost[1, 5, 0] = np.nan
    zeroed = u.copy()
    zeroed[1, 5, 0] = 0.0
    hist = FilterBank(models).run(z, u=lost)
    ref = FilterBank(models).run(z, u=zeroed)
    np.testing.assert_array_equal(hist.prob, ref.prob)
    assert hist.input_missing.sum() == 1 and hist.input_missing[1, 5]
    live = FilterBank(models)
    live.reset(2)
    steps = [live.step(z[:, i], u=lost[:, i]) for i in range(6)]
    assert [bool(s.input_missing[1]) for s in steps] == [False] * 5 + [True]
    assert not any(s.input_missing[0] for s in steps)
