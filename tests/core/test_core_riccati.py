"""Riccati step (correlated noise, missing channels) and the cached periodic solution."""

import numpy as np
import pytest

from hums_mmae.core import riccati
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import ConvergenceError
from hums_mmae.core.model import DiscreteModel


def _random_step_inputs(rng, n=3, m=2):
    g = rng.standard_normal((n, n))
    p = g @ g.T + 0.1 * np.eye(n)
    joint = rng.standard_normal((n + m, n + m))
    joint = joint @ joint.T + 0.1 * np.eye(n + m)
    return (p, rng.standard_normal((n, n)), rng.standard_normal((m, n)),
            joint[:n, :n], joint[n:, n:], joint[:n, n:])


def test_step_matches_gaussian_conditioning(rng):
    """K and P+ of the one-step predictor = conditioning (x_k+1, z_k) on z_k (correlated w, v)."""
    p, phi, h, qd, r, s = _random_step_inputs(rng)
    out = riccati.riccati_step(p, phi, h, qd, r, s)
    cov_xz = phi @ p @ h.T + s
    cov_zz = h @ p @ h.T + r
    gain = cov_xz @ np.linalg.inv(cov_zz)
    np.testing.assert_allclose(out.a, cov_zz, rtol=1e-12)
    np.testing.assert_allclose(out.gain, gain, rtol=1e-10)
    np.testing.assert_allclose(out.p_next, phi @ p @ phi.T + qd - gain @ cov_zz @ gain.T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out.logdet_a, np.linalg.slogdet(cov_zz)[1], rtol=1e-12)
    np.testing.assert_allclose(out.p_next, out.p_next.T, rtol=0, atol=0)


def test_masked_step_equals_reduced_channel_step(rng):
    p, phi, h, qd, r, s = _random_step_inputs(rng, n=3, m=3)
    present = np.array([True, False, True])
    masked = riccati.riccati_step(p, phi, h, qd, r, s, present=present)
    keep = np.nonzero(present)[0]
    reduced = riccati.riccati_step(p, phi, h[keep], qd, r[np.ix_(keep, keep)], s[:, keep])
    np.testing.assert_allclose(masked.p_next, reduced.p_next, rtol=1e-12)
    np.testing.assert_allclose(masked.gain[:, keep], reduced.gain, rtol=1e-12)
    np.testing.assert_array_equal(masked.gain[:, 1], 0.0)
    np.testing.assert_allclose(masked.logdet_a, reduced.logdet_a, rtol=1e-12)
    none = riccati.riccati_step(p, phi, h, qd, r, s, present=np.zeros(3, bool))
    np.testing.assert_allclose(none.p_next, phi @ p @ phi.T + qd, rtol=1e-12)  # predict-only
    assert none.logdet_a == 0.0


def test_periodic_solution_is_a_fixed_point(random_model, rng):
    model = random_model(rng, n_phases=6, n=4, m=2, stability=0.98)
    sol = riccati.periodic_solution(model)
    p = sol.p_pred[0]
    for k in range(model.n_phases):
        np.testing.assert_allclose(p, sol.p_pred[k], rtol=1e-8, atol=1e-12)
        out = riccati.riccati_step(p, model.phi[k], model.h[k], model.qd[k], model.r[k], model.s[k])
        np.testing.assert_allclose(out.gain, sol.gain[k], rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(sol.a_inv[k] @ sol.a[k], np.eye(2), atol=1e-10)
        np.testing.assert_allclose(sol.a_chol[k] @ sol.a_chol[k].T, sol.a[k], rtol=1e-12)
        p = out.p_next
    np.testing.assert_allclose(p, sol.p_pred[0], rtol=1e-8, atol=1e-12)  # periodic
    assert np.linalg.eigvalsh(sol.p_pred).min() > 0
    assert sol.rel_change <= riccati.RICCATI_RTOL and sol.periods >= 2


def test_bank_built_twice_does_not_resolve(random_model, rng):
    models = [random_model(rng, name=f"m{j}") for j in range(3)]
    FilterBank(models)
    assert riccati.cache_info()["solves"] == 3
    FilterBank(models)
    FilterBank(models, gains="riccati", start="steady")
    info = riccati.cache_info()
    assert info["solves"] == 3 and info["hits"] == 6


def test_disk_cache_gives_the_solved_arrays_back_bit_for_bit(random_model, rng, tmp_path):
    """A second process (here: the memory cache cleared) reads the solutions from the disk
    cache instead of solving them; the bank built on them filters identically; an unreadable
    file is solved again."""
    models = [random_model(rng, name=f"m{j}") for j in range(2)]
    z = rng.standard_normal((1, 20, models[0].n_channels))
    riccati.clear_cache()
    riccati.set_disk_cache(tmp_path)
    try:
        first = riccati.periodic_solutions(models)
        solved = FilterBank(models).run(z)
        assert riccati.cache_info()["solves"] == 2 and len(list(tmp_path.glob("riccati-*.npz"))) == 2
        riccati.clear_cache()
        again = riccati.periodic_solutions(models)
        info = riccati.cache_info()
        assert info["solves"] == 0 and info["disk_hits"] == 2
        for a, b in zip(first, again):
            for name in ("p_pred", "a", "a_chol", "a_chol_inv", "a_inv", "logdet_a", "gain"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            assert (a.periods, a.rel_change) == (b.periods, b.rel_change)
        np.testing.assert_array_equal(FilterBank(models).run(z).log_prob, solved.log_prob)
        for f in tmp_path.glob("riccati-*.npz"):
            f.write_bytes(b"not a numpy file")
        riccati.clear_cache()
        riccati.periodic_solutions(models)
        assert riccati.cache_info()["solves"] == 2
    finally:
        riccati.set_disk_cache(None)
        riccati.clear_cache()


def test_undetectable_unstable_model_raises(random_model):
    # state 0 grows (1.2) and is not measured: its covariance never converges
    model = DiscreteModel.create(phi=np.diag([1.2, 0.5]), h=[[0.0, 1.0]], qd=0.1 * np.eye(2),
                                 r=[[1.0]], n_phases=4, name="unstable")
    with pytest.raises(ConvergenceError, match="unstable"):
        riccati.periodic_solution(model, max_periods=50)
    with pytest.raises(ConvergenceError):
        FilterBank([model, model], max_periods=50)


def test_doubling_gives_the_recursion_iterated_to_convergence(random_model, rng):
    """The periodic solution (doubling of the one-period map) is the plain recursion of
    riccati_step iterated period after period from p0 until it stops moving: slowly converging
    models, an odd number of phases, correlated noise."""
    for n_phases, stability in ((7, 0.995), (16, 0.98), (5, 0.9)):
        model = random_model(rng, n_phases=n_phases, n=4, m=2, stability=stability)
        sol = riccati.periodic_solution(model)
        p = model.p0
        for _ in range(20000):
            start = p
            for k in range(n_phases):
                p = riccati.riccati_step(p, model.phi[k], model.h[k], model.qd[k], model.r[k],
                                         model.s[k]).p_next
            if np.abs(p - start).max() <= 1e-15 * np.abs(p).max():
                break
        np.testing.assert_allclose(sol.p_pred[0], p, rtol=1e-9, atol=1e-14 * np.abs(p).max())
        assert sol.rel_change <= riccati.RICCATI_RTOL
