"""The transition model between hypotheses (core/switching.py, E27) in FilterBank: the matrix
and its per-sample spread, the log-domain mixing against a dense reference, the fast path, the
general path, step and the live single-run step agree with it on; off (None) the bank is what
it was; it speeds up the switch to a fault that starts mid-run; named errors. Seeded."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.switching import Switching, mix, mix_runs

SETTINGS = settings(max_examples=40, deadline=None, database=None)


def _models(random_model, rng, dims=(3, 5, 4, 5), m=3, n_phases=8):
    return [random_model(rng, n_phases=n_phases, n=n, m=m, name=f"m{j}", stability=0.95)
            for j, n in enumerate(dims)]


@SETTINGS
@given(n_hyp=st.integers(2, 6), p_onset=st.floats(0.0, 0.15), p_recover=st.floats(0.0, 0.5),
       healthy=st.integers(0, 5), n=st.integers(1, 64))
def test_matrix_is_stochastic_and_spreads_exactly(n_hyp, p_onset, p_recover, healthy, n):
    healthy %= n_hyp
    sw = Switching(p_onset, p_recover, healthy=healthy)
    t = sw.matrix(n_hyp)
    assert (t >= 0).all()
    np.testing.assert_allclose(t.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    assert np.isclose(t[healthy, (healthy + 1) % n_hyp], p_onset)
    per_sample = Switching(p_onset, 0.0, "sample", healthy).matrix(n_hyp, n)
    np.testing.assert_allclose(np.linalg.matrix_power(per_sample, n),
                               Switching(p_onset, 0.0, healthy=healthy).matrix(n_hyp),
                               rtol=1e-9, atol=1e-13)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_hyp=st.integers(2, 6))
def test_log_mixing_is_the_dense_product(seed, n_hyp):
    rng = np.random.default_rng(seed)
    log_p = np.log(rng.dirichlet(np.full(n_hyp, 0.3), size=4) + 1e-300)
    log_p -= np.log(np.exp(log_p).sum(axis=1, keepdims=True))
    sw = Switching(float(rng.uniform(0, 0.9 / n_hyp)), float(rng.uniform(0, 0.9)))
    t, log_t = sw.matrix(n_hyp), sw.log_matrix(n_hyp)
    dense = np.exp(log_p) @ t
    np.testing.assert_allclose(np.exp(mix_runs(log_p, log_t)), dense, rtol=1e-12, atol=1e-300)
    out = np.empty(n_hyp)
    for r in range(4):
        mix(log_p[r], log_t, out)
        np.testing.assert_allclose(out, mix_runs(log_p, log_t)[r], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("every", ["revolution", "sample"])
@pytest.mark.parametrize("p_min", [0.0, 5e-4, 0.1])
@pytest.mark.parametrize("n_runs", [1, 4])
def test_fast_general_step_and_live_paths_agree(random_model, simulate, rng, monkeypatch,
                                                every, p_min, n_runs):
    models = _models(random_model, rng)
    z = simulate(models[2], n_runs, 6 * 8 + 5, rng, phase0=3)
    bank = FilterBank(models, p_min=p_min, switching=Switching(0.02, 0.01, every))
    fast = bank.run(z, phase0=3)
    with monkeypatch.context() as patch:
        patch.setattr(FilterBank, "_fast_ready", lambda self: False)
        general = bank.run(z, phase0=3)
    np.testing.assert_allclose(fast.prob, general.prob, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.log_prob, general.log_prob, rtol=1e-12, atol=1e-12)
    bank.reset(n_runs, 3)
    steps = np.stack([bank.step(z[:, i], (3 + i) % 8).log_prob for i in range(z.shape[1])], 1)
    np.testing.assert_allclose(steps, fast.log_prob, rtol=1e-12, atol=1e-12)
    if p_min > 0:
        assert (fast.prob >= p_min * (1 - 1e-12)).all()
    np.testing.assert_allclose(fast.prob.sum(axis=-1), 1.0, rtol=1e-12)
    # it does something: the same bank without a transition model differs
    plain = FilterBank(models, p_min=p_min).run(z, phase0=3)
    assert np.abs(plain.prob - fast.prob).max() > 1e-6


def test_general_path_with_dropouts_and_missing_samples(random_model, simulate, rng,
                                                        monkeypatch):
    models = _models(random_model, rng)
    z = simulate(models[0], 3, 80, rng)
    z[0, 10:13, 1] = np.nan
    z[1, 16] = np.nan   # a predict-only sample at phase 0: E27 still applies, floored
    z[2, 40, 0] = 1e200
    bank = FilterBank(models, p_min=1e-3, switching=Switching(0.05))
    fast = bank.run(z)
    with monkeypatch.context() as patch:
        patch.setattr(FilterBank, "_fast_ready", lambda self: False)
        general = bank.run(z)
    np.testing.assert_allclose(fast.prob, general.prob, rtol=0, atol=1e-12)
    before, after = fast.prob[1, 15], fast.prob[1, 16]
    mixed = before @ Switching(0.05).matrix(4)
    np.testing.assert_allclose(after, np.maximum(mixed, 1e-3) / np.maximum(mixed, 1e-3).sum(),
                               rtol=1e-9)


def test_off_is_the_bank_it_was(random_model, simulate, rng):
    models = _models(random_model, rng)
    z = simulate(models[1], 2, 50, rng)
    plain, off = FilterBank(models), FilterBank(models, switching=None)
    for name in ("log_prob", "log_lik"):
        np.testing.assert_array_equal(getattr(plain.run(z), name), getattr(off.run(z), name))
    assert plain.fingerprint() == off.fingerprint()
    on = FilterBank(models, switching=Switching(1e-3))
    assert on.fingerprint() != plain.fingerprint()
    zero = FilterBank(models, switching=Switching(0.0))  # T = I: the same probabilities
    np.testing.assert_allclose(zero.run(z).prob, plain.run(z).prob, rtol=0, atol=1e-13)


def test_transition_model_speeds_up_a_mid_run_switch(offset_models, simulate):
    """The truth switches from the baseline to a fault at sample 160 (revolution 10) with
    p_min = 0: without E27 the fault's probability has to climb from where the healthy
    revolutions drove it; with it, it climbs from pi every revolution."""
    models = offset_models([0.0, 0.6])
    rng = np.random.default_rng(9103)
    z = np.concatenate([simulate(models[0], 20, 160, rng), simulate(models[1], 20, 64, rng)],
                       axis=1)
    plain = FilterBank(models, p_min=0.0).run(z)
    with_t = FilterBank(models, p_min=0.0, switching=Switching(1e-3)).run(z)

    def first_above_half(h):
        above = h.prob[:, 160:, 1] > 0.5
        return np.where(above.any(axis=1), above.argmax(axis=1), 10**6)
    assert np.median(first_above_half(with_t)) < np.median(first_above_half(plain))
    assert with_t.prob[:, 150, 1].max() < 0.5   # and still healthy before the switch


def test_bad_options_raise_named_errors(random_model, rng):
    models = _models(random_model, rng)
    for kwargs in ({"p_onset": -0.1}, {"p_onset": 1.0}, {"p_onset": np.nan},
                   {"p_onset": 0.1, "p_recover": 1.5}, {"p_onset": 0.1, "every": "hour"},
                   {"p_onset": 0.1, "healthy": -1}, {"p_onset": True}):
        with pytest.raises(ParameterError):
            Switching(**kwargs)
    with pytest.raises(ParameterError):
        FilterBank(models, switching=Switching(0.34))   # (J - 1) pi >= 1
    with pytest.raises(ParameterError):
        FilterBank(models, switching=Switching(0.1, healthy=4))
    with pytest.raises(ParameterError):
        FilterBank(models, switching={"p_onset": 0.1})
