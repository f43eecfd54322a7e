"""Gust shaping states (E18): the shaping filter has the Dryden gust's variance and the disk's
slope (E17), augments a model as a dimension-checked part of it, changes nothing when the gust
does not reach the rotor, and its intensity is found back by the calibration's likelihood."""

import dataclasses

import numpy as np
import pytest

from hums_mmae.core import gust
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import DimensionError, ParameterError

# the packaged articulated rotor's flight (data/articulated.yaml): V, R, Omega R, Omega, N
SPEED, RADIUS, TIP, OMEGA, N = 72.42, 7.1, 241.4, 34.0, 128
DT = 2 * np.pi / (OMEGA * N)


def _run_shaping(shaping, n_samples, n_runs, rng):
    g_n = shaping.phi.shape[0]
    chol = np.linalg.cholesky(shaping.qd + 1e-18 * np.eye(g_n))
    g = rng.standard_normal((n_runs, g_n)) @ np.linalg.cholesky(shaping.p_stationary).T
    out = np.empty((n_runs, n_samples, 2))
    for k in range(n_samples):
        out[:, k] = g @ shaping.to_inflow.T
        g = g @ shaping.phi.T + rng.standard_normal((n_runs, g_n)) @ chol.T
    return out


def test_shaping_is_stationary_with_the_dryden_variance():
    sh = gust.shaping(gust.GustModel(0.8, 30.0), SPEED, RADIUS, TIP, DT)
    np.testing.assert_allclose(sh.phi @ sh.p_stationary @ sh.phi.T + sh.qd, sh.p_stationary,
                               rtol=1e-8, atol=1e-14)
    # lambda_0 = -w_g / (Omega R): its stationary variance is sigma_w^2 / (Omega R)^2
    lam0_var = sh.to_inflow[0] @ sh.p_stationary @ sh.to_inflow[0]
    assert lam0_var == pytest.approx((0.8 / TIP) ** 2, rel=1e-9)


@pytest.mark.parametrize('length', [30.48, 304.8])
def test_the_slope_state_matches_the_disks_fit_of_a_dryden_gust(length):
    """E18's lags on w_g' against E17's disk fit (the truth's) of the same Dryden gust, at the
    low-altitude scales of 100 ft and 1000 ft: the same rms fore-aft slope below 1/rev to 10 %
    (where 97 % of it lies), in all to 25 % (above 1/rev the disk's slope all but vanishes)."""
    from hums_truth.fidelity import disk_inflow_weights, dryden_vertical_gust
    sigma = 0.77
    rng = np.random.default_rng(1)
    lam = _run_shaping(gust.shaping(gust.GustModel(sigma, length), SPEED, RADIUS, TIP, DT),
                       20 * N, 16, rng)
    w = dryden_vertical_gust(rng.standard_normal((16, 20 * N + 1, 2)), DT, sigma, length, SPEED)
    _, _, slope = disk_inflow_weights(RADIUS, SPEED, DT)
    truth_slope = np.array([np.correlate(x, slope, 'valid') for x in w]) / TIP
    def below_one_per_rev(y):
        f = np.fft.rfftfreq(y.shape[1], DT)
        spectrum = np.fft.rfft(y - y.mean(axis=1, keepdims=True), axis=1)
        spectrum[:, f > OMEGA / (2 * np.pi)] = 0
        return np.fft.irfft(spectrum, y.shape[1], axis=1).std()

    assert below_one_per_rev(lam[..., 1]) == pytest.approx(below_one_per_rev(truth_slope), rel=0.10)
    assert lam[..., 1].std() == pytest.approx(truth_slope.std(), rel=0.25)
    assert lam[..., 0].std() == pytest.approx(sigma / TIP, rel=0.10)


def test_augment_is_dimension_checked_and_names_its_states(random_model):
    rng = np.random.default_rng(2)
    model = random_model(rng, n_phases=4, n=3, m=2)
    sh = gust.shaping(gust.GustModel(0.5, 50.0), SPEED, RADIUS, TIP, DT)
    aug = gust.augment(model, rng.standard_normal((4, 3, 2)), rng.standard_normal((4, 2, 2)), sh)
    assert aug.n_states == 3 + len(gust.GUST_STATES) and aug.augmented_states == gust.GUST_STATES
    assert aug.n_augmented == len(gust.GUST_STATES)
    with pytest.raises(DimensionError, match='gust inflow matrices'):
        gust.augment(model, np.zeros((4, 2, 2)), np.zeros((4, 2, 2)), sh)
    with pytest.raises(ParameterError, match='already has the gust states'):
        gust.augment(aug, np.zeros((4, aug.n_states, 2)), np.zeros((4, 2, 2)), sh)
    with pytest.raises(DimensionError, match='augmented_states'):
        dataclasses.replace(model, augmented_states=('a', 'b', 'c'))


@pytest.mark.parametrize('gains', ['periodic', 'riccati'])
def test_a_gust_that_does_not_reach_the_rotor_changes_nothing(gains, random_model, simulate):
    """Zero inflow matrices decouple the gust states: the same likelihoods as without them."""
    rng = np.random.default_rng(3)
    model = random_model(rng, n_phases=4, n=3, m=2)
    sh = gust.shaping(gust.GustModel(0.5, 50.0), SPEED, RADIUS, TIP, DT)
    aug = gust.augment(model, np.zeros((4, 3, 2)), np.zeros((4, 2, 2)), sh)
    z = simulate(model, 3, 40, rng)
    plain = FilterBank([model], p_min=0.0, gains=gains).run(z)
    augmented = FilterBank([aug], p_min=0.0, gains=gains).run(z)
    np.testing.assert_allclose(augmented.log_lik, plain.log_lik, rtol=1e-9, atol=1e-9)


def test_the_likelihood_finds_the_gusts_intensity_back(random_model, simulate):
    """Data from an augmented model with sigma_w = 0.8 m/s: fit_gust's best intensity is within
    one grid step (x2) of it; the search lists every candidate."""
    rng = np.random.default_rng(4)
    model = random_model(rng, n_phases=8, n=3, m=3, noise_scale=0.01, r_scale=0.01)
    b = 200.0 * rng.standard_normal((8, 3, 2))
    d = 200.0 * rng.standard_normal((8, 3, 2))
    true = gust.GustModel(0.8, 30.0)
    data = simulate(gust.augment(model, b, d, gust.shaping(true, SPEED, RADIUS, TIP, DT)),
                    6, 600, rng)

    def model_for(g):
        return gust.augment(model, b, d, gust.shaping(g, SPEED, RADIUS, TIP, DT))

    best, search = gust.fit_gust(model_for, data, 50)
    assert 0.4 <= best.sigma_w <= 1.6
    # every grid candidate is accounted for: scored, or skipped with its reason
    grid = {(s, ln) for s in gust.SIGMA_GRID_M_S for ln in gust.LENGTH_GRID_M}
    listed = {(row['sigma_w_m_s'], row['length_m']) for row in search}
    assert grid <= listed
    assert all('mean_log_likelihood' in row or row['skipped'] for row in search)


def test_gust_parameters_are_range_checked():
    with pytest.raises(ParameterError, match='sigma_w'):
        gust.GustModel(-1.0, 30.0)
    with pytest.raises(ParameterError, match='length_m'):
        gust.GustModel(0.5, 1e5)
    assert gust.GustModel.from_dict(gust.GustModel(0.5, 30.0).to_dict()) == gust.GustModel(0.5, 30.0)


def test_a_gust_at_the_edge_of_the_search_is_flagged():
    """The tip sensors' model error drove the likelihood to sigma_w 4.5 m/s, L_w 5.8 m: past the
    grid's light-to-severe turbulence, which says the states absorb something else."""
    assert gust.on_search_edge(gust.GustModel(4.5, 5.8))
    assert gust.on_search_edge(gust.GustModel(0.5, 300.0))
    assert not gust.on_search_edge(gust.GustModel(0.57, 30.0))   # the demo aircraft's
