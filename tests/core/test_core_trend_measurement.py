"""The trend's per-flight measurement (docs/method.md 4.3, E38: a flight profile's own Gaussian,
unbounded by E22's prior) and its exponential growth laws (E39), on synthetic profiles and
series with a known truth; pure core, seeded."""
import numpy as np
import pytest

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_mmae.core.errors import ParameterError

GRID = np.linspace(0.0, 0.85, 11)      # the campaign's lag-damper grid: 0 .. 1.25 x its 68 % limit


def _quadratic(m, s, grid=GRID):
    return -0.5 * ((grid - m) / s) ** 2 + 3.0


def test_a_quadratic_profile_gives_its_peak_and_sd_exactly():
    for m, s in ((0.3, 0.05), (0.3, 0.4), (-0.2, 0.3), (1.1, 0.25), (0.02, 0.01)):
        fit = sv.likelihood_fit(_quadratic(m, s), GRID)[0]
        assert fit.curved
        assert fit.change == pytest.approx(m, abs=1e-9) and fit.sd == pytest.approx(s, rel=1e-9)


def test_a_wide_profiles_posterior_median_is_pulled_to_the_grids_middle_and_the_fit_is_not():
    # the truth at 0 and at the limit, a profile as wide as the lag damper's flight (sd 0.28 of
    # the limit, 4.3): E23's median sits well inside the grid, E38's fit at the truth
    limit = 0.68
    low = sv.estimate('lag_damper', _quadratic(0.0, 0.28 * limit), GRID)[0]
    high = sv.estimate('lag_damper', _quadratic(limit, 0.28 * limit), GRID)[0]
    assert low.change > 0.1 * limit and high.change < 0.95 * limit
    assert (high.change - low.change) < 0.85 * limit          # a slope below 1
    for truth in (0.0, limit):
        assert sv.likelihood_fit(_quadratic(truth, 0.28 * limit), GRID)[0].change == \
            pytest.approx(truth, abs=1e-9)


def test_noisy_profiles_fit_without_bias_and_with_their_sd():
    # a profile quadratic in c plus a small non-quadratic wiggle per run: over many runs the
    # fit's mean is the truth and its scatter the profile's sd (E38 a likelihood, not a prior)
    rng = np.random.default_rng(3)
    truth, sd = 0.4, 0.2
    fits = []
    for _ in range(400):
        peak = truth + sd * rng.standard_normal()     # the run's own maximum-likelihood point
        fits.append(sv.likelihood_fit(_quadratic(peak, sd) + 0.02 * rng.standard_normal(GRID.size),
                                      GRID)[0])
    m = np.array([f.change for f in fits])
    assert abs(m.mean() - truth) < 3 * sd / np.sqrt(m.size)
    assert np.std(m) == pytest.approx(sd, rel=0.15)
    assert np.median([f.sd for f in fits]) == pytest.approx(sd, rel=0.1)


def test_a_sharp_profile_takes_the_three_points_about_its_peak():
    fit = sv.likelihood_fit(_quadratic(0.5, 0.01), GRID, window=6.0)[0]   # one point within 6
    assert fit.curved and fit.change == pytest.approx(0.5, abs=1e-9)
    assert fit.sd == pytest.approx(0.01, rel=1e-9)


def test_a_profile_that_does_not_curve_down_says_nothing():
    fit = sv.likelihood_fit(0.5 * ((GRID - 0.4) / 0.2) ** 2, GRID)[0]
    assert not fit.curved and fit.sd == pytest.approx(GRID[-1]) and fit.change in GRID


def test_bad_profiles_are_named_errors():
    with pytest.raises(ParameterError):
        sv.likelihood_fit(np.full(GRID.size, np.nan), GRID)
    with pytest.raises(ParameterError):
        sv.likelihood_fit(np.zeros(5), GRID)
    with pytest.raises(ParameterError):
        sv.likelihood_fit(_quadratic(0.3, 0.1), GRID, window=0.0)
    with pytest.raises(ParameterError):
        tr.TrendSettings(measurement='median')
    with pytest.raises(ParameterError):
        tr.TrendSettings(growth_time_constants_h=(50.0, -1.0))
    with pytest.raises(ParameterError):
        tr.TrendSettings(exponential_probability=1.0)


def test_trend_measurements_are_the_fit_or_the_posterior():
    profiles = np.array([_quadratic(0.1, 0.3), _quadratic(0.5, 0.05)])
    m, s = tr.trend_measurements('lag_damper', profiles, GRID, 0.68,
                                 tr.TrendSettings(measurement='likelihood', flight_sd='measurement'))
    assert m == pytest.approx([0.1, 0.5]) and s == pytest.approx([0.3, 0.05])
    post = sv.estimate('lag_damper', profiles, GRID)
    m, s = tr.trend_measurements('lag_damper', profiles, GRID, 0.68,
                                 tr.TrendSettings(measurement='posterior', flight_sd='measurement'))
    assert m == pytest.approx([e.change for e in post]) and s == pytest.approx([e.sd for e in post])
    # the sd floor (SD_FLOOR of the limit): a profile of one sharp point is still a weight
    m, s = tr.trend_measurements('lag_damper', [_quadratic(0.4, 1e-9)], GRID, 0.68,
                                 tr.TrendSettings(measurement='likelihood'))
    assert s == [tr.SD_FLOOR * 0.68]


# E39: an exponential growth from an onset, the campaign's exponential law (a tenth of the
# limit at 20 h, the limit at 120 h: tau = 100 h / ln 10), a flight every 2 h
LIMIT, ONSET_H, LIMIT_H = 0.30, 20.0, 120.0
TAU = (LIMIT_H - ONSET_H) / np.log(10.0)
HOURS = np.arange(2.0, LIMIT_H + 1e-9, 2.0)
SD = 0.02
TAUS = (25.0, 50.0, 100.0, 200.0)


def _exponential(rng):
    true = np.where(HOURS >= ONSET_H, 0.1 * LIMIT * np.exp((HOURS - ONSET_H) / TAU), 0.0)
    return true + SD * rng.standard_normal(HOURS.size)


def test_the_exponential_laws_predict_the_limit_sooner_and_advise_earlier_than_the_line():
    # the campaign's exponential law: the straight hinge assumes the rate it has seen, so its
    # time to the limit is long (measured on these 8 series: +188 % over 60-100 h); E39's laws
    # let the rate grow and predict it sooner in every series (+140 %: still optimistic, the
    # law's step to a tenth of the limit at the onset is taken by the line from the start
    # until the growth shows) and advise no later in any series, earlier in most
    rng = np.random.default_rng(11)
    exp_settings = tr.TrendSettings(growth_time_constants_h=TAUS, exponential_probability=0.5)
    at = (HOURS >= 60.0) & (HOURS <= 100.0)
    left = LIMIT_H - HOURS[at]
    err_exp, err_line, adv_exp, adv_line = [], [], [], []
    for _ in range(8):
        series = _exponential(rng)
        sds = np.full(HOURS.size, SD)
        states_exp = tr.track('pitch_link', LIMIT, HOURS, series, sds, exp_settings)
        states_line = tr.track('pitch_link', LIMIT, HOURS, series, sds,
                               tr.TrendSettings(growth_time_constants_h=()))
        mid_exp = np.minimum([s.time_to_limit_h for s in np.array(states_exp)[at]], 1e4)
        mid_line = np.minimum([s.time_to_limit_h for s in np.array(states_line)[at]], 1e4)
        err_exp.append(np.median((mid_exp - left) / left))
        err_line.append(np.median((mid_line - left) / left))
        adv_exp.append(states_exp[-1].advisory_hours or np.inf)
        adv_line.append(states_line[-1].advisory_hours or np.inf)
    assert np.all(np.array(err_exp) < np.array(err_line))
    assert np.mean(err_line) - np.mean(err_exp) > 0.3
    assert np.all(np.array(adv_exp) <= np.array(adv_line))
    assert np.median(adv_line) - np.median(adv_exp) >= 8.0


def test_on_a_linear_law_the_exponential_laws_advise_no_later_and_err_on_the_early_side():
    # tests/core/test_core_trend_hinge.py's series (the pitch link's measured scatter about a
    # linear law): the laws bend like the growth after its onset, so with them (the default)
    # the predicted time is shorter, measured -25 % for the straight hinge's -14 % over
    # 40-110 h on these seeds, its interval's coverage 0.78 for 0.81; the advisory 1.9 h
    # earlier on average (one of the 16 a flight later)
    import test_core_trend_hinge as hinge
    rng = np.random.default_rng(31)
    left = np.maximum(hinge.LIMIT_H - hinge.HOURS, 1e-9)
    err = {'straight': [], 'laws': []}
    advised = {'straight': [], 'laws': []}
    for _ in range(16):
        series = hinge._series(rng)
        sds = np.full(hinge.HOURS.size, hinge.POSTERIOR_SD)
        for name, taus in (('straight', ()), ('laws', TAUS)):
            states = tr.track('pitch_link', hinge.LIMIT, hinge.HOURS, series, sds,
                              tr.TrendSettings(growth_time_constants_h=taus,
                                               exponential_probability=0.5))
            mid = np.minimum([s.time_to_limit_h for s in states], 1e4)
            err[name].append(np.median(((mid - left) / left)[hinge.WINDOW]))
            advised[name].append(states[-1].advisory_hours)
    laws, straight = np.array(advised['laws'], float), np.array(advised['straight'], float)
    assert np.all(np.isfinite(laws)) and np.mean(laws) <= np.mean(straight) - 1.0
    assert np.sum(laws > straight) <= 1 and np.all(laws <= straight + 2.0)
    assert np.mean(err['laws']) < np.mean(err['straight']) < 0.0
    assert np.mean(err['laws']) > -0.4


def test_the_exponential_laws_weight_goes_to_the_true_time_constant():
    rng = np.random.default_rng(2)
    t = tr.HingeTracker('pitch_link', LIMIT, tr.TrendSettings(growth_time_constants_h=TAUS,
                                                            exponential_probability=0.5))
    for h, c in zip(HOURS, _exponential(rng)):
        t.update(h, c, SD)
    w = t.weights()
    taus = np.array([g.tau for g in t.segments])
    by_tau = {tau: float(w[taus == tau].sum()) for tau in (np.inf, *TAUS)}
    assert by_tau[50.0] == max(by_tau.values())       # the law's 43 h: 50 h the nearest
    assert by_tau[np.inf] < 0.05


def test_healthy_series_raise_no_advisory_with_the_exponential_laws():
    rng = np.random.default_rng(23)
    settings = tr.TrendSettings(growth_time_constants_h=TAUS, exponential_probability=0.5)
    advised = sum(tr.track('pitch_link', LIMIT, HOURS, SD * rng.standard_normal(HOURS.size),
                           np.full(HOURS.size, SD), settings)[-1].advisory for _ in range(30))
    assert advised == 0


def test_without_time_constants_the_hinge_is_the_straight_one():
    rng = np.random.default_rng(4)
    t = tr.HingeTracker('pitch_link', LIMIT, tr.TrendSettings(growth_time_constants_h=()))
    for h, c in zip(HOURS, _exponential(rng)):
        t.update(h, c, SD)
    assert len(t.segments) == HOURS.size + 1          # flat, and one line per onset (E32)
    assert all(g.tau == np.inf for g in t.segments)


def test_an_exponential_law_of_a_very_long_time_constant_is_the_straight_line():
    # E39's F -> E24's as tau -> inf, and T = tau ln(1 + (L - c) / (c' tau)) -> (L - c) / c':
    # the laws then split the growing prior between two identical hypotheses, and nothing moves
    rng = np.random.default_rng(4)
    series, sds = _exponential(rng), np.full(HOURS.size, SD)
    line = tr.track('pitch_link', LIMIT, HOURS, series, sds,
                    tr.TrendSettings(growth_time_constants_h=()))
    slow = tr.track('pitch_link', LIMIT, HOURS, series, sds,
                    tr.TrendSettings(growth_time_constants_h=(1e9,), exponential_probability=0.5))
    for a, b in zip(line, slow):
        assert b.level == pytest.approx(a.level, rel=1e-5, abs=1e-9)
        assert b.rate == pytest.approx(a.rate, rel=1e-4, abs=1e-9)
        assert b.p_growing == pytest.approx(a.p_growing, abs=1e-6)
        assert b.advisory_hours == a.advisory_hours
    # E26 on the same draws (the tracker's draws are shared out among its hypotheses by weight,
    # so the two trackers' differ by their Monte Carlo)
    draws = np.random.default_rng(5)
    level, rate = draws.uniform(0.0, 0.2, 500), draws.uniform(1e-4, 1e-2, 500)
    grow = np.ones(500, dtype=bool)
    straight = tr._time_quantiles(LIMIT, level, rate, grow)
    assert tr._time_quantiles(LIMIT, level, rate, grow, np.full(500, 1e9)) == \
        pytest.approx(straight, rel=1e-6)
    assert tr._time_quantiles(LIMIT, level, rate, grow, np.full(500, np.inf)) == straight
    # and a finite tau: the exponential's own time, shorter than the straight line's
    exp_t = tr._time_quantiles(LIMIT, level, rate, grow, np.full(500, 40.0))
    truth = np.quantile(40.0 * np.log1p((LIMIT - level) / (rate * 40.0)), [0.5, 0.05, 0.95])
    assert exp_t == pytest.approx(tuple(truth), rel=1e-12)
    assert all(e < s for e, s in zip(exp_t, straight))


def test_the_ground_stations_trend_defaults_are_the_cores():
    # ground_station_params.py is rclpy- and scipy-free, so it types its defaults: they must be
    # TrendSettings' own (E25's measurement, E39's laws among them)
    from hums_mmae.nodes import ground_station_params as gsp
    from hums_mmae.nodes import ground_station_trend as gt
    assert gt.settings_from_params({p.name: p.default for p in gsp.PARAMS}) == tr.TrendSettings()


# E45: a flight's sd from its profile's curvature at a fixed change, not at its estimate
def test_e45_is_a_quadratic_profiles_own_sd_whatever_its_peak():
    limit = 0.68
    for s in (0.05, 0.2, 0.4):
        for m in (-0.3, 0.0, 0.1, 0.34, 0.8, 1.4):
            sd = sv.curvature_sd(_quadratic(m, s), GRID, 0.5 * limit)
            assert sd == pytest.approx([s], rel=1e-9)
    # E23's posterior sd on the same wide profiles follows the peak: the cause E45 removes
    post = [sv.estimate('lag_damper', _quadratic(m, 0.2), GRID)[0] for m in (0.0, 0.34, 0.8)]
    assert post[0].sd < 0.7 * post[1].sd
    assert post[0].change < post[1].change < post[2].change


def test_e45_is_the_second_derivative_at_the_design_change_on_a_cubic_profile():
    # on an even grid the three points about c_d give a cubic's second derivative there
    # exactly: l(c) = -a (c - 0.2)^2 + b (c - 0.2)^3, l'' = -2 a + 6 b (c - 0.2)
    a, b = 20.0, 6.0
    prof = -a * (GRID - 0.2) ** 2 + b * (GRID - 0.2) ** 3
    for k in (2, 4, 7):
        cd = GRID[k]
        assert sv.curvature_sd(prof, GRID, cd) == \
            pytest.approx([(2 * a - 6 * b * (cd - 0.2)) ** -0.5], rel=1e-9)
    # a flight's profile is its runs' sum: the curvature adds, the sd falls as 1/sqrt(runs)
    one = sv.curvature_sd(_quadratic(0.3, 0.2), GRID, 0.34)[0]
    two = sv.curvature_sd(_quadratic(0.3, 0.2) + _quadratic(0.5, 0.2), GRID, 0.34)[0]
    assert two == pytest.approx(one / np.sqrt(2), rel=1e-9)


def test_e45_on_noisy_profiles_does_not_follow_the_estimate():
    # seeded runs: quadratic profiles of sd 0.2 about a scattered peak with a small
    # non-quadratic error per grid point; E45 barely varies and is uncorrelated with the
    # estimate, E23's posterior sd correlates with it
    rng = np.random.default_rng(45)
    peaks = 0.25 * rng.standard_normal(300) + 0.2
    profiles = np.array([_quadratic(m, 0.2) + 0.05 * rng.standard_normal(GRID.size)
                         for m in peaks])
    est = sv.estimate('lag_damper', profiles, GRID)
    c = np.array([e.change for e in est])
    e45 = sv.curvature_sd(profiles, GRID, 0.34)
    assert abs(np.corrcoef(c, e45)[0, 1]) < 0.15
    assert np.corrcoef(c, [e.sd for e in est])[0, 1] > 0.5
    assert np.median(e45) == pytest.approx(0.2, rel=0.05)


def test_trend_measurements_with_e45_keep_the_estimate_and_change_the_sd():
    profiles = np.array([_quadratic(0.05, 0.2), _quadratic(0.6, 0.2)])
    m0, s0 = tr.trend_measurements('lag_damper', profiles, GRID, 0.68,
                                   tr.TrendSettings(flight_sd='measurement'))
    m, s = tr.trend_measurements('lag_damper', profiles, GRID, 0.68,
                                 tr.TrendSettings(flight_sd='curvature', flight_sd_scales=()))
    assert m == m0 and s == pytest.approx([0.2, 0.2], rel=1e-9)
    m, s = tr.trend_measurements('lag_damper', profiles, GRID, 0.68)    # the default: x 0.65
    assert m == m0 and s == pytest.approx([0.2 * 0.65] * 2, rel=1e-9)
    m, s = tr.trend_measurements('pitch_link', profiles, GRID, 0.3)     # the pitch link: E45
    assert s == pytest.approx([0.2, 0.2], rel=1e-9)
    assert s0[0] < s0[1]                  # the posterior's sds, one-sided near 0
    m, s = tr.trend_measurements('lag_damper', profiles, GRID, 0.68,
                                 tr.TrendSettings(measurement='likelihood', flight_sd='curvature',
                                                  flight_sd_scales=()))
    assert m == pytest.approx([0.05, 0.6]) and s == pytest.approx([0.2, 0.2], rel=1e-9)
    # a profile that does not curve down at c_d says nothing there: the grid's range
    flat = 0.5 * ((GRID - 0.4) / 0.2) ** 2
    assert sv.curvature_sd(flat, GRID, 0.34) == pytest.approx([GRID[-1]])


def test_e45_bad_settings_are_named_errors():
    with pytest.raises(ParameterError, match='flight_sd'):
        tr.TrendSettings(flight_sd='median')
    with pytest.raises(ParameterError, match='flight_sd_scales of lag_damper'):
        tr.TrendSettings(flight_sd_scales=(('lag_damper', 0.0),))
    with pytest.raises(ParameterError, match='unknown fault'):
        tr.TrendSettings(flight_sd_scales=(('tail_rotor', 1.0),))
    with pytest.raises(ParameterError, match='pairs'):
        tr.TrendSettings(flight_sd_scales=(0.65,))
    with pytest.raises(ParameterError, match='flight_sd_at'):
        tr.TrendSettings(flight_sd_at=1.5)
    with pytest.raises(ParameterError, match='within the grid'):
        sv.curvature_sd(_quadratic(0.3, 0.1), GRID, 2.0)
    with pytest.raises(ParameterError, match='curvature points'):
        sv.curvature_sd(_quadratic(0.3, 0.1), GRID, 0.3, points=2)
    with pytest.raises(ParameterError, match='NaN'):
        sv.curvature_sd(np.full(GRID.size, np.nan), GRID, 0.3)


def test_e45_on_a_grid_that_ends_below_half_the_limit_takes_the_grids_end():
    # the MMAE node's severity grids end at twice the bank's change: the pitch link's
    # [0, 0.1] for its 30 % limit (c_d 0.15), which crashed the ground station (ParameterError
    # 'curvature at change 0.15: within the grid [0, 0.1]'); the curvature at the grid's end
    grid = np.linspace(0.0, 0.1, 9)
    profiles = np.array([-0.5 * ((grid - m) / 0.02) ** 2 for m in (0.01, 0.07)])
    m, s = tr.trend_measurements('pitch_link', profiles, grid, 0.3)
    assert s == pytest.approx([0.02, 0.02], rel=1e-9)
    assert s == pytest.approx(sv.curvature_sd(profiles, grid, 0.1).tolist(), rel=1e-12)
