"""Property tests (hypothesis) over random models, data, dropouts and p_min."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hums_mmae.core import riccati
from hums_mmae.core.bank import FilterBank, apply_floor

SETTINGS = settings(max_examples=40, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@st.composite
def bank_cases(draw):
    return {"seed": draw(st.integers(0, 2**32 - 1)), "n_phases": draw(st.integers(1, 5)),
            "dims": draw(st.lists(st.integers(1, 4), min_size=1, max_size=4)),
            "m": draw(st.integers(1, 3)), "floor_fraction": draw(st.sampled_from([0.0, 0.1, 0.9])),
            "dropout": draw(st.sampled_from([0.0, 0.2, 0.7])),
            "wild": draw(st.sampled_from([None, 1e3, 1e200, np.inf])),
            "gains": draw(st.sampled_from(["periodic", "riccati"])),
            "noise_scale": draw(st.sampled_from([1e-6, 1.0, 1e4]))}


@SETTINGS
@given(case=bank_cases())
def test_bank_outputs_are_valid_probabilities(random_model, simulate, case):
    rng = np.random.default_rng(case["seed"])
    models = [random_model(rng, n_phases=case["n_phases"], n=n, m=case["m"], name=f"m{j}",
                           noise_scale=case["noise_scale"], r_scale=case["noise_scale"])
              for j, n in enumerate(case["dims"])]
    n_hyp = len(models)
    p_min = case["floor_fraction"] / n_hyp
    z = simulate(models[rng.integers(n_hyp)], 3, 3 * case["n_phases"] + 2, rng)
    z[rng.random(z.shape) < case["dropout"]] = np.nan
    if case["wild"] is not None:
        z[rng.random(z.shape) < 0.05] = case["wild"]
    bank = FilterBank(models, p_min=p_min, gains=case["gains"])
    hist = bank.run(z, phase0=int(rng.integers(case["n_phases"])))
    prob = hist.prob
    assert np.all(np.isfinite(prob)) and np.all(prob >= 0)
    np.testing.assert_allclose(prob.sum(axis=-1), 1.0, rtol=1e-12)
    assert np.all(prob >= p_min * (1 - 1e-12))
    assert not np.isnan(hist.log_prob).any() and np.all(np.isfinite(hist.log_lik))
    assert np.all(np.isfinite(hist.norm_residual))
    cov = bank.covariances()
    np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))
    for j, model in enumerate(models):
        n = model.n_states
        eig = np.linalg.eigvalsh(cov[j, :, :n, :n])
        assert eig.min() > -1e-12 * max(eig.max(), 1e-300)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 5), m=st.integers(1, 4),
       n_phases=st.integers(1, 6))
def test_periodic_covariances_are_symmetric_positive_definite(random_model, seed, n, m, n_phases):
    model = random_model(np.random.default_rng(seed), n_phases=n_phases, n=n, m=m)
    sol = riccati.periodic_solution(model)
    for array in (sol.p_pred, sol.a):
        np.testing.assert_array_equal(array, np.swapaxes(array, -1, -2))
        assert np.linalg.eigvalsh(array).min() > 0
    np.testing.assert_allclose(sol.a_chol @ np.swapaxes(sol.a_chol, -1, -2), sol.a, rtol=1e-10)


@SETTINGS
@given(log_p=st.lists(st.floats(-800, 0), min_size=2, max_size=6),
       floor_fraction=st.floats(0, 0.999))
def test_floor_keeps_order_mass_and_bound(log_p, floor_fraction):
    log_p = np.array(log_p)
    log_p = log_p - np.logaddexp.reduce(log_p)
    p_min = floor_fraction / len(log_p)
    out = np.exp(apply_floor(log_p[None], p_min)[0])
    np.testing.assert_allclose(out.sum(), 1.0, rtol=1e-12)
    assert np.all(out >= p_min * (1 - 1e-12))
    assert np.all(np.diff(out[np.argsort(log_p)]) >= -1e-15)  # order preserved
    above = out > p_min * (1 + 1e-9)
    if above.sum() >= 2:  # unfloored hypotheses keep their ratios
        ratio = out[above] / np.exp(log_p[above])
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)


@SETTINGS
@given(log_p=st.lists(st.floats(-800, 0), min_size=2, max_size=6),
       log_lik=st.lists(st.floats(-1e6, 1e3), min_size=6, max_size=6),
       floor_fraction=st.sampled_from([0.0, 0.01, 0.5, 0.999]))
def test_compiled_e9_is_the_general_paths_update(log_p, log_lik, floor_fraction):
    """posterior.floored_update (the fast path's and the live step's E9) against the general
    path's apply_floor(normalise(log p + log f)): the same posterior to rounding, floored
    hypotheses exactly at log p_min, and a sum of 1."""
    from hums_mmae.core import posterior
    from hums_mmae.core.bank import normalise

    n_hyp = len(log_p)
    log_p = np.array(log_p) - np.logaddexp.reduce(log_p)
    lik = np.array(log_lik[:n_hyp])
    p_min = floor_fraction / n_hyp
    log_floor = float(np.log(p_min)) if p_min > 0 else -np.inf
    want = apply_floor(normalise(log_p + lik), p_min)
    got = np.empty(n_hyp)
    posterior.floored_update(log_p, lik, posterior.kept_masses(n_hyp, p_min), p_min, log_floor,
                             got, np.empty((3, n_hyp)))
    # the general path adds top back before subtracting (top + log sum): with a large common
    # log-likelihood its log p carries ~eps |top| of rounding, which the compiled form (b - top
    # first) does not; the tolerance is that rounding
    top = float(np.max(np.abs(log_p + lik)))
    np.testing.assert_allclose(np.exp(got), np.exp(want), rtol=1e-12 + 8 * np.finfo(float).eps * top,
                               atol=1e-15)
    np.testing.assert_allclose(np.exp(got).sum(), 1.0, rtol=1e-12)
    if p_min > 0:
        assert np.all(got >= log_floor) and np.array_equal(got == log_floor, want <= log_floor)
