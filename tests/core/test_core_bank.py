"""FilterBank: equivalence with filterpy, log-domain robustness, periodic vs time-varying paths,
missing data, rejections, the probability floor, identification."""

import numpy as np
import pytest

from hums_mmae.bench.core import run_filterpy
from hums_mmae.core.bank import REJECT_GATE, REJECT_NONFINITE, FilterBank, apply_floor
from hums_mmae.core.decisions import fitness_per_revolution
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.model import DiscreteModel


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_probabilities_as_filterpy(random_model, simulate, seed):
    rng = np.random.default_rng(seed)
    models = [random_model(rng, n_phases=5, n=n, m=2, name=f"m{j}", correlated=False, r_scale=5.0)
              for j, n in enumerate((2, 3, 3))]
    z = simulate(models[1], 1, 30, rng)
    ours = FilterBank(models, p_min=0.0, gains="riccati").run(z)
    theirs = run_filterpy(models, z[0])
    assert theirs.min() > 1e-250  # linear-domain products have not underflowed here
    np.testing.assert_allclose(ours.prob[0], theirs, rtol=1e-9, atol=1e-14)


def test_filterpy_underflows_where_the_log_domain_bank_does_not(offset_models, simulate):
    """40-sigma signature: filterpy's linear likelihoods underflow, the wrong hypothesis gets
    probability exactly 0 and can never come back when the truth switches to it."""
    models = offset_models([0.0, 40.0])
    rng = np.random.default_rng(3)
    z = np.concatenate([simulate(models[0], 1, 32, rng), simulate(models[1], 1, 32, rng)], axis=1)
    theirs = run_filterpy(models, z[0])
    assert theirs[5:32, 1].max() == 0.0  # exact zero
    assert theirs[40:, 1].max() == 0.0  # ... for ever: still certain of the wrong model
    plain = FilterBank(models, p_min=0.0, gains="riccati").run(z)
    assert np.all(np.isfinite(plain.log_prob)) and plain.log_prob[0, 31, 1] < -1e4
    floored = FilterBank(models, p_min=5e-4).run(z)
    assert floored.prob[0, 40:, 1].min() > 0.99  # follows the switch


def test_filterpy_overflows_where_the_bank_does_not():
    """Tiny-variance units: densities exp(+900) do not fit a float. filterpy's
    likelihood = math.exp(log-likelihood) raises; the log-domain bank is unaffected."""
    tiny = 1e-200
    models = [DiscreteModel.create(phi=[[0.5]], h=np.ones((4, 1)), qd=[[tiny]], r=tiny * np.eye(4),
                                   p0=[[tiny]], y0=np.full(4, d), name=f"m{d}", n_phases=1)
              for d in (0.0, 1e-99)]
    z = 1e-100 * np.random.default_rng(0).standard_normal((1, 5, 4))  # from model 0
    with pytest.raises(OverflowError):
        run_filterpy(models, z[0])
    ours = FilterBank(models, p_min=0.0, gains="riccati").run(z)
    assert np.all(np.isfinite(ours.prob)) and ours.prob[0, -1, 0] > 0.99
    assert np.all(ours.log_lik[0, :, 0] > 709)  # exp() of it would overflow


def test_periodic_and_riccati_paths_agree(random_model, simulate, rng):
    models = [random_model(rng, n_phases=8, n=n, m=3, name=f"m{j}", stability=0.97)
              for j, n in enumerate((3, 4, 2))]
    z = simulate(models[2], 4, 80, rng)
    periodic = FilterBank(models, p_min=1e-3).run(z)
    steady = FilterBank(models, p_min=1e-3, gains="riccati", start="steady").run(z)
    np.testing.assert_allclose(periodic.log_prob, steady.log_prob, rtol=0, atol=1e-10)
    np.testing.assert_allclose(periodic.norm_residual, steady.norm_residual, rtol=1e-8, atol=1e-10)
    from_p0 = FilterBank(models, p_min=1e-3, gains="riccati").run(z)  # starts at p0
    gap = np.abs(from_p0.log_lik - periodic.log_lik).max(axis=(0, 2))
    assert gap[0] > 1e-3 and gap[-10:].max() < 1e-8  # converges to the periodic solution
    assert np.abs(from_p0.prob[:, -1] - periodic.prob[:, -1]).max() < 1e-6  # floor forgets
    # the periodic path started at p0 runs off-cache, then joins the cache once converged
    joining = FilterBank(models, p_min=1e-3, start="p0")
    joined = joining.run(z)
    assert not joining.off_cache.any()
    np.testing.assert_allclose(joined.log_prob, from_p0.log_prob, rtol=0, atol=1e-7)


def test_periodic_path_leaves_and_rejoins_the_cache(random_model, simulate, rng):
    models = [random_model(rng, n_phases=8, n=3, m=3, name=f"m{j}") for j in range(3)]
    z = simulate(models[0], 6, 120, rng)
    z[0, 20:25, 1] = np.nan
    z[1, 30, :] = np.nan
    z[2, 50:60, :2] = np.inf
    z[3, ::7, 0] = np.nan
    bank = FilterBank(models, p_min=1e-3)
    bank.reset(6)
    off_seen = []
    for i in range(z.shape[1]):
        bank.step(z[:, i])
        off_seen.append(bank.off_cache)
    off_seen = np.array(off_seen)
    assert off_seen[20:25, 0].all() and not off_seen[:20, 0].any() and not off_seen[-1, :3].any()
    assert not off_seen[:, 4:].any()  # complete runs never leave the cache
    reference = FilterBank(models, p_min=1e-3, gains="riccati", start="steady").run(z)
    periodic = bank.run(z)
    np.testing.assert_allclose(periodic.log_prob, reference.log_prob, rtol=0, atol=1e-7)
    assert periodic.missing[0, 20:25, 1].all() and periodic.missing.sum() == 5 + 3 + 20 + 18


def test_missing_channel_uses_the_reduced_channel_filter(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, n=3, m=3, name=f"m{j}") for j in range(2)]
    z = simulate(models[0], 3, 40, rng)
    z[:, :, 1] = np.nan
    full = FilterBank(models, p_min=0.0, gains="riccati").run(z)
    reduced_models = [m.select_channels([0, 2]) for m in models]
    reduced = FilterBank(reduced_models, p_min=0.0, gains="riccati").run(z[:, :, [0, 2]])
    np.testing.assert_allclose(full.log_prob, reduced.log_prob, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(full.log_lik, reduced.log_lik, rtol=1e-10, atol=1e-10)
    assert np.all(full.norm_residual[..., 1] == 0.0)
    # the value in a missing slot never matters (it is not fed as zero or anything else)
    for fill in (np.inf, -np.inf):
        other = z.copy()
        other[:, :, 1] = fill
        np.testing.assert_array_equal(FilterBank(models, 0.0, "riccati").run(other).log_prob, full.log_prob)


def test_all_missing_is_predict_only(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, name=f"m{j}") for j in range(3)]
    z = simulate(models[0], 2, 12, rng)
    z[:, 5] = np.nan
    hist = FilterBank(models, p_min=1e-3).run(z)
    assert np.all(hist.log_lik[:, 5] == 0.0)
    np.testing.assert_array_equal(hist.log_prob[:, 5], hist.log_prob[:, 4])


def test_nonfinite_likelihood_is_rejected_not_propagated(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, name=f"m{j}") for j in range(3)]
    z = simulate(models[0], 3, 20, rng)
    bad = z.copy()
    bad[1, 7, 0] = 1e200  # finite, but its squared residual overflows
    as_missing = z.copy()
    as_missing[1, 7, :] = np.nan
    for gains in ("periodic", "riccati"):
        hist = FilterBank(models, p_min=1e-3, gains=gains).run(bad)
        assert hist.rejected[1, 7] == REJECT_NONFINITE and (hist.rejected > 0).sum() == 1
        assert hist.rejected_counts["nonfinite_likelihood"].tolist() == [0, 1, 0]
        assert np.all(np.isfinite(hist.log_prob)) and np.all(np.isfinite(hist.norm_residual))
        expected = FilterBank(models, p_min=1e-3, gains=gains).run(as_missing)
        np.testing.assert_allclose(hist.log_prob, expected.log_prob, rtol=0, atol=1e-12)


def test_optional_outlier_gate(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, name=f"m{j}") for j in range(2)]
    z = simulate(models[0], 2, 20, rng)
    z[0, 9, 1] += 1e4
    plain = FilterBank(models, p_min=1e-3).run(z)
    gated = FilterBank(models, p_min=1e-3, gate=1e-9).run(z)
    assert (plain.rejected > 0).sum() == 0
    assert gated.rejected[0, 9] == REJECT_GATE and (gated.rejected > 0).sum() == 1


def test_floor_lets_a_hypothesis_recover_after_a_switch(offset_models, simulate):
    models = offset_models([0.0, 3.0])
    rng = np.random.default_rng(7)
    n = models[0].n_phases
    z = np.concatenate([simulate(models[0], 20, 3 * n, rng), simulate(models[1], 20, 2 * n, rng)], axis=1)
    floored = fitness_per_revolution(FilterBank(models, p_min=5e-4).run(z).prob, n)
    plain = fitness_per_revolution(FilterBank(models, p_min=0.0).run(z).prob, n)
    assert floored[:, 2, 0].min() > 0.95 and plain[:, 2, 0].min() > 0.95  # model 0 before the switch
    assert floored[:, 4, 1].min() > 0.95  # after: the floor lets model 1 take over
    assert plain[:, 4, 1].max() < 0.05  # without it, it is still buried


def test_identifies_a_clearly_separated_hypothesis(offset_models, simulate):
    models = offset_models([0.0, 2.0, 4.0, 6.0])
    z = simulate(models[2], 10, 5 * 16, np.random.default_rng(11))
    q = fitness_per_revolution(FilterBank(models).run(z).prob, 16)[:, 4]
    assert np.all(np.argmax(q, axis=1) == 2) and np.median(q[:, 2]) > 0.99


def test_probabilities_stay_equal_when_noise_swamps_differences(offset_models, simulate):
    models = offset_models([0.0, 1e-3, 2e-3], r=100.0)
    z = simulate(models[1], 10, 5 * 16, np.random.default_rng(5))
    prob = FilterBank(models).run(z).prob
    assert np.abs(prob - 1 / 3).max() < 0.01


def test_floor_definition():
    with np.errstate(divide="ignore"):
        log_p = np.log(np.array([[0.9999, 1e-5, 9e-5], [0.5, 0.3, 0.2], [1.0, 0.0, 0.0]]))
        floored = np.exp(apply_floor(log_p, 1e-3))
    np.testing.assert_allclose(floored.sum(axis=1), 1.0, rtol=1e-14)
    assert floored.min() >= 1e-3 * (1 - 1e-12)
    np.testing.assert_allclose(floored[0], [1 - 2e-3, 1e-3, 1e-3])
    np.testing.assert_allclose(floored[1], [0.5, 0.3, 0.2])  # nothing below the floor
    np.testing.assert_array_equal(apply_floor(log_p, 0.0), log_p)  # p_min = 0: untouched


def test_prior_and_live_step_match_run(random_model, simulate, rng):
    models = [random_model(rng, n_phases=4, name=f"m{j}") for j in range(3)]
    prior = np.log([0.7, 0.2, 0.1])
    z = simulate(models[1], 2, 10, rng)
    z[:, 0] = np.nan
    bank = FilterBank(models, p_min=1e-3, log_prior=prior)
    hist = bank.run(z, phase0=2)
    np.testing.assert_allclose(hist.prob[:, 0], [[0.7, 0.2, 0.1]] * 2)  # nothing measured yet
    bank.reset(2, phase=2)
    for i in range(10):
        step = bank.step(z[:, i], phase=(2 + i) % 4)
        np.testing.assert_array_equal(step.log_prob, hist.log_prob[:, i])
        np.testing.assert_array_equal(step.norm_residual, hist.norm_residual[:, i])
    with pytest.raises(ParameterError, match="expected phase"):
        bank.step(z[:, 0], phase=1)  # the bank expects phase (2 + 10) % 4 = 0


@pytest.mark.parametrize("kwargs, error", [
    ({"p_min": 0.5}, ParameterError), ({"p_min": -1e-3}, ParameterError),
    ({"gains": "kalman"}, ParameterError), ({"start": "zero"}, ParameterError),
    ({"log_prior": [0.0, 0.0]}, DimensionError), ({"log_prior": [np.nan, 0.0, 0.0]}, ParameterError),
])
def test_bank_parameter_errors(random_model, rng, kwargs, error):
    models = [random_model(rng, name=f"m{j}") for j in range(3)]
    with pytest.raises(error):
        FilterBank(models, **kwargs)


def test_bank_dimension_errors(random_model, rng):
    a = random_model(rng, n_phases=4, m=2, name="a")
    with pytest.raises(DimensionError):
        FilterBank([a, random_model(rng, n_phases=4, m=3, name="b")])
    with pytest.raises(DimensionError):
        FilterBank([a, random_model(rng, n_phases=5, m=2, name="c")])
    bank = FilterBank([a, a])
    with pytest.raises(DimensionError):
        bank.run(np.zeros((2, 5, 3)))
    bank.reset(2)
    with pytest.raises(DimensionError):
        bank.step(np.zeros((3, 2)))


def test_gate_tail_is_scipy_chi2_survival_bit_for_bit():
    from scipy import stats

    from hums_mmae.core.bank import chi2_tail

    x = np.concatenate([[0.0, 1e-300, np.inf], np.logspace(-6, 4, 4001)])
    for dof in (1, 2, 3, 6, 11, 18, 40):
        assert np.array_equal(chi2_tail(x, dof), stats.chi2.sf(x, dof)), dof
    assert chi2_tail(-1e-15, 6) == 1.0  # a quadratic form rounded below zero
    assert np.array_equal(chi2_tail(np.array([1.0, 2.0]), np.array([1, 3])),
                          stats.chi2.sf([1.0, 2.0], [1, 3]))
