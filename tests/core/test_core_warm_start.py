"""The warm start from the measured rotor-speed history (E30, core/warm_start.py) and the
evidence decision (E31, core/decisions.EvidenceDecision)."""

import dataclasses

import numpy as np
import pytest

from hums_mmae.core import warm_start
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.decisions import EvidenceDecision
from hums_mmae.core.errors import DimensionError, ParameterError

INPUTS = ("rotor_speed_deviation", "rotor_acceleration")


def _with_inputs(model, rng):
    n_ph, n, m = model.n_phases, model.n_states, model.n_channels
    return dataclasses.replace(model, inputs=INPUTS, b=rng.standard_normal((n_ph, n, 2)),
                               d=rng.standard_normal((n_ph, m, 2)))


def _response(model, u):
    """(y^u (runs, samples, m), x after the last sample) of the model's input dynamics from
    rest at phase 0 (the input's part of the state: the model's c and x0 are the rest's)."""
    x = np.zeros((u.shape[0], model.n_states))
    y = np.empty((u.shape[0], u.shape[1], model.n_channels))
    for i in range(u.shape[1]):
        k = i % model.n_phases
        y[:, i] = x @ model.h[k].T + u[:, i] @ model.d[k].T
        x = x @ model.phi[k].T + u[:, i] @ model.b[k].T
    return y, x


@pytest.fixture
def models(random_model, rng):
    return [_with_inputs(random_model(rng, n_phases=8, n=n, m=3, name=f"h{j}", stability=0.97),
                         rng) for j, n in enumerate((3, 5))]


def test_input_response_is_each_models_own_propagation_padded(models, rng):
    u = rng.standard_normal((2, 3 * 8, 2))
    x0 = warm_start.input_response(models, u)
    assert x0.shape == (2, 2, 5)
    for j, model in enumerate(models):
        _, x = _response(model, u)
        np.testing.assert_allclose(x0[:, j, :model.n_states], model.x0 + x, rtol=1e-12,
                                   atol=1e-12)
        assert not x0[:, j, model.n_states:].any()
    with pytest.raises(DimensionError, match="whole revolutions"):
        warm_start.input_response(models, u[:, :-1])


def test_warm_start_follows_an_input_that_began_before_the_run(models, simulate, rng):
    """Data of a model whose input began H revolutions before the run: the warm-started filter
    gives the same likelihoods as the blind filter on the data less the input's whole response
    (history included); the cold start (x = 0) does not."""
    model = models[1]
    n_runs, hist, n_run = 3, 4 * 8, 5 * 8
    u = rng.standard_normal((n_runs, hist + n_run, 2))
    y_u, _ = _response(model, u)
    noise = simulate(model.without_inputs(), n_runs, n_run, rng)
    z = noise + y_u[:, hist:]
    bank = FilterBank([model], p_min=0.0)
    warm = bank.run(z, u=u[:, hist:], u_history=u[:, :hist])
    ref = FilterBank([model.without_inputs()], p_min=0.0).run(noise)
    np.testing.assert_allclose(warm.log_lik, ref.log_lik, rtol=1e-9, atol=1e-9)
    cold = bank.run(z, u=u[:, hist:])
    assert np.abs(cold.log_lik - ref.log_lik).max() > 1e-3
    # an explicit x0 is the same start
    x0 = warm_start.input_response([model], u[:, :hist])
    np.testing.assert_allclose(bank.run(z, u=u[:, hist:], x0=x0).log_lik, warm.log_lik)
    with pytest.raises(ParameterError, match="not both"):
        bank.run(z, u=u[:, hist:], x0=x0, u_history=u[:, :hist])
    with pytest.raises(DimensionError, match="x0 must have shape"):
        bank.run(z, u=u[:, hist:], x0=x0[:, :, :2])


def test_history_sample_times_at_constant_speed_are_the_sample_clock():
    period, n = 0.2, 16
    pulses = period * np.arange(-30, 3)
    t = warm_start.history_sample_times(pulses, 5, n)
    np.testing.assert_allclose(t, -5 * period + np.arange(5 * n) * period / n, atol=1e-12)
    with pytest.raises(ParameterError, match="tacho history holds 30"):
        warm_start.history_sample_times(pulses, 31, n)
    u = warm_start.history_inputs(pulses, 5, n, 2 * np.pi / period, 10.0, 'sample_clock')
    assert u.shape == (5 * n, 2)
    np.testing.assert_allclose(u, 0.0, atol=1e-6)


def test_evidence_decision_holds_its_design_p_fa_and_names_the_fault(rng):
    """Healthy runs' ratios l_j with offsets and spreads of their own (a model error the
    argmax of E11 cannot know): the learnt threshold holds the design p_FA on fresh healthy
    runs, and a fault's run (its ratio shifted by 6 of its sd) is detected and named."""
    j, samples = 4, 10
    mean, sd = np.array([5.0, -3.0, 40.0, 0.0]), np.array([1.0, 4.0, 10.0, 0.5])

    def runs(k, shift=None):
        ratio = mean + sd * rng.standard_normal((k, j))
        if shift is not None:
            ratio[:, shift] += 6 * sd[shift]
        ll = np.zeros((k, samples, j + 1))
        ll[:, 0, 1:] = ratio            # the summed ratio on one sample, the baseline's 0
        return ll

    decision = EvidenceDecision.learn(runs(400), 0.05)
    assert decision.runs == 400 and abs(decision.threshold - 2.234) < 1e-3
    healthy = decision.decide(runs(4000))
    assert 0.035 < np.mean(healthy != 0) < 0.055           # Sidak, independent ratios: 0.05
    for fault in range(j):
        named = decision.decide(runs(200, fault))
        assert np.mean(named == fault + 1) > 0.9
    back = EvidenceDecision.from_dict(decision.to_dict())
    np.testing.assert_array_equal(back.decide(runs(50)) >= 0, True)
    assert back.threshold == decision.threshold
    with pytest.raises(ParameterError, match="at least 3"):
        EvidenceDecision.learn(runs(2))
    with pytest.raises(ParameterError, match="design_p_fa"):
        EvidenceDecision.learn(runs(10), 1.5)


# ------------------------------------------------------------ a live flight's history (E30)
def _flight_pulses(n_revs, period=0.2, wobble=0.01):
    """Pulse stamps [ns] of a flight whose revolution period oscillates by +-wobble."""
    periods = period * (1.0 + wobble * np.sin(0.7 * np.arange(n_revs)))
    return np.round(np.concatenate([[0.0], np.cumsum(periods)]) * 1e9).astype(np.int64) + 10**12


def test_flight_history_is_the_record_history_when_the_flight_has_enough_of_it():
    """With H or more revolutions before the run, a flight's history is history_inputs on the
    pulses up to the run start (the latest FLIGHT_HISTORY_PULSES of them), taken relative to
    the run's first pulse."""
    n, revs = 16, 5
    pulses = _flight_pulses(40)
    start = pulses[30]
    u, have = warm_start.flight_history_inputs(pulses, start, revs, n, 31.4, 10.0,
                                               'sample_clock')
    assert have == revs and u.shape == (revs * n, 2)
    ref = warm_start.history_inputs((pulses[:31] - start) * 1e-9, revs, n, 31.4, 10.0,
                                    'sample_clock')
    np.testing.assert_array_equal(u, ref)
    assert np.abs(u[:, 0]).max() > 1e-3       # the oscillation is in it
    # pulses after the run start are not read (causal)
    u_more, _ = warm_start.flight_history_inputs(pulses[:31], start, revs, n, 31.4, 10.0,
                                                 'sample_clock')
    np.testing.assert_array_equal(u_more, u)


def test_a_short_history_is_zero_padded_and_is_the_response_from_rest_at_the_flights_start(
        models, rng):
    """Fewer than H revolutions before the run: the h there are, the earlier inputs zero, which
    (E30 is linear from rest) is the response from rest h revolutions before the run; no
    revolution before it (the flight's first run): h = 0, every input zero, x0 the models'."""
    n, revs = 8, 6
    pulses = _flight_pulses(12)
    u, have = warm_start.flight_history_inputs(pulses, pulses[3], revs, n, 31.4, 10.0, 'tacho')
    assert have == 3
    assert not u[:(revs - have) * n].any() and np.isfinite(u).all()
    padded = warm_start.input_response(models, u[None])
    short = warm_start.input_response(models, u[None, (revs - have) * n:])
    np.testing.assert_allclose(padded, short, rtol=1e-12, atol=1e-14)
    u0, have0 = warm_start.flight_history_inputs(pulses, pulses[0], revs, n, 31.4, 10.0, 'tacho')
    assert have0 == 0 and not u0.any()
    with pytest.raises(ParameterError, match="no tacho pulse at the run start"):
        warm_start.flight_history_inputs(pulses, pulses[3] + 1, revs, n, 31.4, 10.0, 'tacho')


def test_evidence_decision_on_run_sums_and_from_ratios_are_the_per_sample_forms(rng):
    """decide_sums on the runs' summed log-likelihoods (the MMAE node's run evidence, E19) is
    decide on the per-sample ones; from_ratios on the runs' ratios is learn."""
    ll = rng.standard_normal((40, 12, 5))
    used = rng.random((40, 12)) > 0.1
    learnt = EvidenceDecision.learn(ll, 0.1, 0, used)
    sums = np.where(used[..., None], ll, 0.0).sum(axis=1)
    again = EvidenceDecision.from_ratios(sums - sums[:, :1], 0.1)
    np.testing.assert_allclose(again.mean, learnt.mean, rtol=1e-12)
    np.testing.assert_allclose(again.sd, learnt.sd, rtol=1e-12)
    fresh = rng.standard_normal((200, 12, 5)) * 1.5
    np.testing.assert_array_equal(learnt.decide_sums(fresh.sum(axis=1)), learnt.decide(fresh))
    assert (learnt.decide(fresh) != 0).any() and (learnt.decide(fresh) == 0).any()
    with pytest.raises(DimensionError, match="log_lik_sums"):
        learnt.decide_sums(sums[:, :4])
    with pytest.raises(ParameterError, match="not finite"):
        EvidenceDecision.from_ratios(np.full((5, 5), np.nan))
