"""FilterBank fast path (complete samples, every run on the periodic cache): the same results
as the general sample-by-sample path, with the floor, p_min = 0, dropouts, rejections, the gate,
any block split, few runs (scalar recursion) and many runs (numpy over runs), and step == run
(several runs; one run: test_core_live_step.py)."""

import numpy as np
import pytest

from hums_mmae.core import bank as bank_module
from hums_mmae.core.bank import REJECT_GATE, REJECT_NONFINITE, FilterBank

FIELDS = ("log_prob", "prob", "log_lik", "norm_residual", "rejected", "missing", "phase")


@pytest.fixture
def general_path(monkeypatch):
    """Context in which every sample goes through the general path (the reference)."""
    def run(bank, z, **kwargs):
        with monkeypatch.context() as patch:
            patch.setattr(FilterBank, "_fast_ready", lambda self: False)
            return bank.run(z, **kwargs)
    return run


@pytest.fixture
def count_general(monkeypatch):
    """Counts the samples that go through the general path (FilterBank._advance)."""
    calls = {"n": 0}
    advance = FilterBank._advance

    def counted(self, z, u=None):
        calls["n"] += 1
        return advance(self, z, u)
    monkeypatch.setattr(FilterBank, "_advance", counted)
    return calls


def _models(random_model, rng, dims=(3, 5, 4, 5), m=3, n_phases=8, correlated=True):
    return [random_model(rng, n_phases=n_phases, n=n, m=m, name=f"m{j}", correlated=correlated,
                         stability=0.95) for j, n in enumerate(dims)]


def _assert_same(fast, general, atol=1e-12):
    """Probabilities to atol; the rest to rounding (log_prob relative: it can be -1e4)."""
    np.testing.assert_allclose(fast.prob, general.prob, rtol=0, atol=atol)
    np.testing.assert_allclose(fast.log_prob, general.log_prob, rtol=1e-12, atol=atol)
    np.testing.assert_allclose(fast.log_lik, general.log_lik, rtol=1e-11, atol=1e-11)
    if general.norm_residual is not None:
        np.testing.assert_allclose(fast.norm_residual, general.norm_residual, rtol=0, atol=1e-11)
    for name in ("rejected", "missing", "phase"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(general, name))


@pytest.mark.parametrize("n_runs", [1, 3, 7])
@pytest.mark.parametrize("floor_fraction", [0.0, 0.05, 0.5, 0.99])
def test_fast_path_equals_general_path(random_model, simulate, rng, general_path, count_general,
                                       n_runs, floor_fraction):
    models = _models(random_model, rng)
    p_min = floor_fraction / len(models)
    z = simulate(models[1], n_runs, 5 * 8 + 3, rng)
    bank = FilterBank(models, p_min=p_min)
    fast = bank.run(z, phase0=3)
    assert count_general["n"] == 0  # complete data: the fast path did every sample
    _assert_same(fast, general_path(bank, z, phase0=3))
    if p_min > 0:
        assert np.all(fast.prob >= p_min * (1 - 1e-12))
        np.testing.assert_allclose(fast.prob.sum(axis=-1), 1.0, rtol=1e-12)
        floored = fast.log_prob == np.log(p_min)  # floored hypotheses are exactly at p_min
        assert floored.any() or floor_fraction < 0.5


@pytest.mark.parametrize("n_runs", [1, 6])
def test_fast_path_with_a_huge_common_log_likelihood(offset_models, simulate, general_path,
                                                     n_runs):
    """Every hypothesis is 1000 sigma off (log f ~ -5e5 per sample) and they differ by ~0.1:
    the posterior still sums to one to rounding (b - max b is formed before renormalising).
    Both paths carry rounding errors ~ eps |log f| ~ 1e-10 in log f here, hence the tolerance."""
    truth = offset_models([0.0])[0]
    models = offset_models([1000.0, 1000.0001, 1000.0002])
    z = simulate(truth, n_runs, 40, np.random.default_rng(1))
    for p_min in (0.0, 0.01, 0.3):
        bank = FilterBank(models, p_min=p_min)
        fast = bank.run(z)
        assert fast.log_lik.max() < -4e5 and fast.prob[:, -1].min() < 0.9 * fast.prob[:, -1].max()
        np.testing.assert_allclose(fast.prob.sum(axis=-1), 1.0, rtol=1e-14)
        general = general_path(bank, z)
        np.testing.assert_allclose(fast.prob, general.prob, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.log_lik, general.log_lik, rtol=1e-14, atol=0)


@pytest.mark.parametrize("n_runs", [1, 6])
def test_fast_path_floor_and_log_domain_on_separated_models(offset_models, simulate, general_path,
                                                           n_runs):
    """40-sigma signatures and a switch of the truth: floor active at every sample (p_min > 0),
    log-probabilities down to about -1e4 (p_min = 0); both paths agree."""
    models = offset_models([0.0, 40.0, 6.0])
    rng = np.random.default_rng(3)
    z = np.concatenate([simulate(models[0], n_runs, 32, rng), simulate(models[1], n_runs, 32, rng),
                        simulate(models[2], n_runs, 48, rng)], axis=1)
    for p_min in (5e-4, 0.0):
        bank = FilterBank(models, p_min=p_min)
        fast = bank.run(z)
        _assert_same(fast, general_path(bank, z))
        assert np.all(np.isfinite(fast.log_prob))
        if p_min == 0:
            assert fast.log_prob.min() < -1e3
        else:
            assert fast.prob[:, 40:60, 1].min() > 0.99 and fast.prob[:, -1, 2].min() > 0.99


@pytest.mark.parametrize("n_runs", [1, 6])
@pytest.mark.parametrize("p_min", [1e-3, 0.0])
def test_fast_path_mixed_with_dropouts_and_rejections(random_model, simulate, rng, general_path,
                                                      count_general, n_runs, p_min):
    """Complete stretches (fast path) between dropouts, a rejected sample, runs off the cache
    and rejoining it; the general path does only the samples that need it."""
    models = _models(random_model, rng)
    n_samples = 200
    z = simulate(models[0], n_runs, n_samples, rng)
    z[0, 20:23, 1] = np.nan  # a channel dropout: run 0 leaves the cache, later rejoins
    z[-1, 90, :] = np.nan  # all channels missing: predict-only
    z[0, 150, 2] = 1e200  # finite, but its squared residual overflows: rejected
    z[:, 170] = np.inf  # missing in every run
    bank = FilterBank(models, p_min=p_min)
    fast = bank.run(z)
    general_samples = count_general["n"]
    assert 4 <= general_samples < n_samples // 2  # most samples went the fast way
    count_general["n"] = 0
    reference = general_path(bank, z)
    assert count_general["n"] == n_samples
    _assert_same(fast, reference)
    assert fast.rejected[0, 150] == REJECT_NONFINITE and (fast.rejected > 0).sum() == 1
    assert np.all(np.isfinite(fast.norm_residual)) and np.all(np.isfinite(fast.log_prob))


def test_fast_path_rejection_in_the_first_sample_of_a_block(random_model, simulate, rng,
                                                            general_path):
    models = _models(random_model, rng, dims=(3, 3), m=2, n_phases=4)
    z = simulate(models[0], 2, 30, rng)
    z[1, 0, 0] = 1e200
    z[0, 1, 1] = -1e250
    z[:, 29, 0] = 1e300
    bank = FilterBank(models, p_min=1e-3)
    fast = bank.run(z)
    _assert_same(fast, general_path(bank, z))
    assert fast.rejected[1, 0] == fast.rejected[0, 1] == REJECT_NONFINITE
    assert np.all(fast.rejected[:, 29] == REJECT_NONFINITE)


def test_fast_path_outlier_gate(random_model, simulate, rng, general_path):
    models = _models(random_model, rng, dims=(3, 4), m=3)
    z = simulate(models[0], 3, 60, rng)
    z[0, 9, 1] += 1e4
    z[2, 40, 0] -= 1e3
    bank = FilterBank(models, p_min=1e-3, gate=1e-9)
    fast = bank.run(z)
    _assert_same(fast, general_path(bank, z))
    assert fast.rejected[0, 9] == fast.rejected[2, 40] == REJECT_GATE
    assert (fast.rejected > 0).sum() == 2


def test_fast_path_block_split_and_store_residuals_do_not_change_results(
        random_model, simulate, rng, monkeypatch):
    models = _models(random_model, rng)
    z = simulate(models[2], 5, 70, rng)
    z[3, 33, 0] = np.nan
    bank = FilterBank(models, p_min=1e-3)
    whole = bank.run(z)
    monkeypatch.setattr(bank_module, "_FAST_CHUNK_BYTES", 1)  # one sample per block
    split = bank.run(z)
    monkeypatch.setattr(bank_module, "_FAST_CHUNK_BYTES", 8 * 5 * 4 * (2 * 3 + 5 + 1) * 7)
    blocks_of_7 = bank.run(z)
    bare = bank.run(z, store_residuals=False)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(split, name), getattr(whole, name))
        np.testing.assert_array_equal(getattr(blocks_of_7, name), getattr(whole, name))
    assert bare.norm_residual is None
    np.testing.assert_array_equal(bare.log_prob, whole.log_prob)


@pytest.mark.parametrize("n_runs", [2, 8])
def test_fast_live_step_matches_run_bit_for_bit(random_model, simulate, rng, n_runs):
    """Several runs step through the batch's own block path. (One run has its compiled step:
    the batch to rounding, tests/core/test_core_live_step.py.)"""
    models = _models(random_model, rng)
    z = simulate(models[3], n_runs, 60, rng)
    z[0, 25, 2] = np.nan
    z[-1, 40, 1] = 1e200
    bank = FilterBank(models, p_min=1e-3)
    hist = bank.run(z, phase0=5)
    bank.reset(n_runs, phase=5)
    for i in range(z.shape[1]):
        step = bank.step(z[:, i], phase=(5 + i) % 8)
        np.testing.assert_array_equal(step.log_prob, hist.log_prob[:, i])
        np.testing.assert_array_equal(step.prob, hist.prob[:, i])
        np.testing.assert_array_equal(step.log_lik, hist.log_lik[:, i])
        np.testing.assert_array_equal(step.norm_residual, hist.norm_residual[:, i])
        np.testing.assert_array_equal(step.rejected, hist.rejected[:, i])
        np.testing.assert_array_equal(step.missing, hist.missing[:, i])
        assert step.phase == hist.phase[i]
    np.testing.assert_array_equal(bank.log_prob, hist.log_prob[:, -1])


def test_a_run_alone_equals_the_run_in_a_batch(random_model, simulate, rng):
    """The same run filtered alone or among others: the same numbers to rounding (BLAS may sum
    a batch's matmul in another order; the compiled E9 runs per run either way)."""
    models = _models(random_model, rng)
    z = simulate(models[1], 9, 50, rng)
    for p_min in (0.0, 1e-3, 0.2):
        bank = FilterBank(models, p_min=p_min)
        together = bank.run(z)
        for r in range(z.shape[0]):
            alone = bank.run(z[r:r + 1])
            np.testing.assert_allclose(alone.prob[0], together.prob[r], rtol=0, atol=1e-14)
            np.testing.assert_allclose(alone.log_prob[0], together.log_prob[r], rtol=1e-13,
                                       atol=1e-13)


def test_fast_path_with_uneven_state_dimensions_and_prior(random_model, simulate, rng,
                                                          general_path):
    models = _models(random_model, rng, dims=(1, 6, 2), m=2, n_phases=5)
    prior = np.log([0.6, 0.3, 0.1])
    z = simulate(models[1], 4, 33, rng)
    for p_min in (0.0, 0.02):
        bank = FilterBank(models, p_min=p_min, log_prior=prior)
        _assert_same(bank.run(z, phase0=4), general_path(bank, z, phase0=4))
    with np.errstate(divide="ignore"):
        impossible = np.log([0.5, 0.5, 0.0])  # -inf prior, p_min = 0: stays -inf
    bank = FilterBank(models, p_min=0.0, log_prior=impossible)
    fast = bank.run(z)
    _assert_same(fast, general_path(bank, z))
    assert np.all(fast.log_prob[..., 2] == -np.inf) and np.all(fast.prob[..., 2] == 0.0)


def test_periodic_bank_started_at_p0_uses_the_fast_path_once_joined(random_model, simulate, rng,
                                                                    general_path, count_general):
    models = _models(random_model, rng, dims=(3, 3, 3), m=3)
    z = simulate(models[0], 3, 400, rng)
    bank = FilterBank(models, p_min=1e-3, start="p0")
    fast = bank.run(z)
    assert not bank.off_cache.any() and count_general["n"] < 300
    _assert_same(fast, general_path(bank, z))
    riccati = FilterBank(models, p_min=1e-3, gains="riccati")  # never on the cache: general
    count_general["n"] = 0
    riccati.run(z)
    assert count_general["n"] == 400
