"""The compiled single-run step (hums_mmae.core.live_step, FilterBank.step on one run): the
batch's numbers to rounding over long runs, with the floor, p_min = 0, missing channels,
non-finite and huge samples, the gate and resets; bit for bit between two live banks (what
makes a replay reproduce the recorded probabilities); results never change afterwards."""

import numpy as np
import pytest

from hums_mmae.core import live_step
from hums_mmae.core.bank import REJECT_GATE, REJECT_NONFINITE, FilterBank

RTOL = 1e-12  # BLAS's order of summation against the kernel's: a few ulps, not growing


def _models(random_model, rng, dims=(3, 6, 4, 6), m=4, n_phases=8):
    return [random_model(rng, n_phases=n_phases, n=n, m=m, name=f"m{j}", stability=0.97)
            for j, n in enumerate(dims)]


def _live(bank, z, phase0=0):
    bank.reset(1, phase0)
    steps = [bank.step(z[:, i], (phase0 + i) % bank.n_phases) for i in range(z.shape[1])]
    return {name: np.stack([getattr(s, name)[0] for s in steps])
            for name in ("log_prob", "prob", "log_lik", "norm_residual", "rejected", "missing")}


def _assert_close_to_batch(live, hist):
    for name in ("log_prob", "prob", "log_lik", "norm_residual"):
        np.testing.assert_allclose(live[name], getattr(hist, name)[0], rtol=RTOL, atol=RTOL,
                                   err_msg=name)
    for name in ("rejected", "missing"):
        np.testing.assert_array_equal(live[name], getattr(hist, name)[0], err_msg=name)


@pytest.mark.parametrize("p_min", [0.0, 1e-3, 0.2])
def test_live_step_is_the_batch_to_rounding(random_model, simulate, rng, p_min):
    models = _models(random_model, rng)
    z = simulate(models[2], 1, 400, rng, phase0=3)
    bank = FilterBank(models, p_min=p_min)
    hist = bank.run(z, phase0=3)
    _assert_close_to_batch(_live(bank, z, phase0=3), hist)
    assert (hist.rejected == 0).all()
    # the kernel's own |w|^2 (the node's normalized residual reads it): the residual's
    bank.reset(1, 3)
    res = bank.step(z[:, 0], 3)
    np.testing.assert_allclose(res.residual_norm_sq, (res.norm_residual ** 2).sum(-1),
                               rtol=RTOL)
    if p_min == 0.2:  # the floor is active: some hypotheses sit on it
        assert np.isclose(hist.prob, p_min).any()


def test_live_step_through_missing_nonfinite_and_huge_samples(random_model, simulate, rng):
    """Samples the kernel cannot take go the general way; the kernel resumes from its state."""
    models = _models(random_model, rng)
    z = simulate(models[1], 1, 300, rng)
    z[0, 40, 1] = np.nan  # a missing channel: leaves the periodic cache for a while
    z[0, 150] = np.inf
    z[0, 220, 0] = 1e200  # finite but |w|^2 overflows: a non-finite likelihood
    bank = FilterBank(models, p_min=1e-3)
    hist = bank.run(z)
    live = _live(bank, z)
    _assert_close_to_batch(live, hist)
    assert live["rejected"][220] == REJECT_NONFINITE and live["missing"][40, 1]


def test_live_step_gate(random_model, simulate, rng):
    models = _models(random_model, rng)
    z = simulate(models[0], 1, 200, rng)
    z[0, 77] += 40.0  # implausible under every hypothesis
    bank = FilterBank(models, p_min=1e-3, gate=1e-6)
    hist = bank.run(z)
    live = _live(bank, z)
    _assert_close_to_batch(live, hist)
    assert live["rejected"][77] == REJECT_GATE


def test_two_live_banks_agree_bit_for_bit_and_results_stay(random_model, simulate, rng):
    models = _models(random_model, rng)
    z = simulate(models[3], 1, 260, rng)
    a, b = FilterBank(models, p_min=1e-3), FilterBank(models, p_min=1e-3)
    b.prepare_live()  # prepared or not: the same numbers
    a.reset(1)
    first = a.step(z[:, 0])
    kept = {n: np.array(getattr(first, n)) for n in ("log_prob", "prob", "log_lik",
                                                      "norm_residual")}
    assert not first.log_prob.flags.writeable
    la = _live(a, z)
    lb = _live(b, z)
    for name in la:
        np.testing.assert_array_equal(la[name], lb[name], err_msg=name)
    for name, value in kept.items():  # a result is never written by later steps
        np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


def test_reset_mid_run_restarts_from_the_prior(random_model, simulate, rng):
    models = _models(random_model, rng)
    z = simulate(models[1], 1, 120, rng)
    bank = FilterBank(models, p_min=1e-3)
    _live(bank, z[:, :50])  # a run cut short, then a new one
    fresh = FilterBank(models, p_min=1e-3)
    again, ref = _live(bank, z[:, 50:], phase0=2), _live(fresh, z[:, 50:], phase0=2)
    for name in again:
        np.testing.assert_array_equal(again[name], ref[name], err_msg=name)


def test_kernel_refuses_a_nonfinite_sample_without_a_state():
    """The kernel's own contract: NONFINITE, and the probability columns left alone."""
    rng = np.random.default_rng(3)
    n_hyp, n, m = 3, 4, 2
    map_t = rng.standard_normal((n_hyp, n + m + 1, m + n))
    out = np.full((n_hyp, n + m + 4), -7.0)
    z = np.array([np.nan, 1.0])
    status = live_step.single_step(map_t, np.zeros((n_hyp, m)), np.zeros(n_hyp), z, np.zeros(0),
                                   np.zeros((n_hyp, n)), np.log(np.full(n_hyp, 1 / 3)),
                                   np.ones(n_hyp), 0.0, -np.inf, out)
    assert status == live_step.NONFINITE
    assert (out[:, n + m + 2:] == -7.0).all()
