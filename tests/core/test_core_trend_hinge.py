"""The trend's hinge model (docs/method.md 4.3, E32-E33) against the straight line of E24 alone,
on synthetic per-flight estimate series, pure core, seeded.

The series are drawn from the scatter measured in the Monte-Carlo pitch-link campaigns (12
campaigns of `hums campaign --fault pitch_link`, the demo aircraft, seeds 2000-2011): the
flights' estimates sit +1.5 % stiffness loss above the law on average and scatter 3.1 % about it,
while their posteriors say 2.3 % (1.4 x: E25's covariance matching has something to match),
lag-one correlation 0.06 (independent draws here). The law: 0 until 20 h, then linear to the
30 % limit at 120 h; a flight every 2 h."""
import numpy as np
import pytest

from hums_mmae.core import trend as tr
from hums_mmae.core.errors import ParameterError

LIMIT, ONSET_H, LIMIT_H = 0.30, 20.0, 120.0
BIAS, SCATTER, POSTERIOR_SD = 0.015, 0.031, 0.023
HOURS = np.arange(2.0, LIMIT_H + 1e-9, 2.0)
WINDOW = (HOURS >= 40.0) & (HOURS <= 110.0)


def _series(rng, growing=True):
    true = LIMIT * np.maximum(HOURS - ONSET_H, 0.0) / (LIMIT_H - ONSET_H) if growing else 0 * HOURS
    return true + BIAS + SCATTER * rng.standard_normal(HOURS.size)


def _scores(model, campaigns=16, seed=31):
    """Per campaign: the fraction of the window's flights whose 90 % interval of E26 holds the
    true time left, and the median relative error of the median (> 0: optimistic)."""
    rng = np.random.default_rng(seed)
    # the straight hinge of E32-E33 (E39's exponential laws off: tests/core/
    # test_core_trend_measurement.py compares them on these series)
    settings = tr.TrendSettings(model=model, growth_time_constants_h=())
    coverage, error, advised = [], [], []
    for _ in range(campaigns):
        states = tr.track('pitch_link', LIMIT, HOURS, _series(rng),
                          np.full(HOURS.size, POSTERIOR_SD), settings)
        left = np.maximum(LIMIT_H - HOURS, 1e-9)
        lo = np.array([s.time_to_limit_low_h for s in states])
        hi = np.array([s.time_to_limit_high_h for s in states])
        mid = np.minimum([s.time_to_limit_h for s in states], 1e4)
        coverage.append(np.mean(((lo <= left) & (left <= hi))[WINDOW]))
        error.append(np.median(((mid - left) / left)[WINDOW]))
        advised.append(states[-1].advisory_hours)
    return np.array(coverage), np.array(error), advised


def test_the_hinge_predicts_the_time_to_the_limit_the_line_lags():
    cov_line, err_line, adv_line = _scores('line')
    cov_hinge, err_hinge, adv_hinge = _scores('hinge')
    # the line through the flat flights lags the growth: optimistic, its interval misses
    # (measured on these seeds: +24 % and 0.63; the hinge -14 % and 0.81)
    assert np.mean(err_line) > 0.15 and np.mean(cov_line) < 0.7
    # the hinge: the median within +-20 % on average, the interval holding most of the truths
    assert abs(np.mean(err_hinge)) < 0.2 and np.mean(err_hinge) < np.mean(err_line) - 0.2
    assert np.mean(cov_hinge) > 0.72 and np.mean(cov_hinge) > np.mean(cov_line) + 0.1
    # every campaign advised, the hinge no later than the line on average
    assert None not in adv_line and None not in adv_hinge
    assert np.mean(adv_hinge) <= np.mean(adv_line)


def test_the_hinge_finds_the_onset():
    # the straight hinge (E32-E33): with E39's laws an exponential from the first flight also
    # bends like a hinge, and the most probable onset is no longer the hinge's (2 h on this seed)
    rng = np.random.default_rng(5)
    state = tr.track('pitch_link', LIMIT, HOURS, _series(rng), np.full(HOURS.size, POSTERIOR_SD),
                     tr.TrendSettings(growth_time_constants_h=()))[-1]
    assert state.p_onset > 0.99 and abs(state.onset_hours - ONSET_H) <= 12.0
    assert state.rate == pytest.approx(LIMIT / (LIMIT_H - ONSET_H), rel=0.25)


def test_healthy_series_raise_no_hinge_advisory():
    rng = np.random.default_rng(17)
    advised = 0
    for _ in range(30):
        advised += tr.track('pitch_link', LIMIT, HOURS, _series(rng, growing=False),
                            np.full(HOURS.size, POSTERIOR_SD))[-1].advisory
    assert advised == 0


def test_hinge_settings_and_input_refused():
    with pytest.raises(ParameterError):
        tr.TrendSettings(model='spline')
    with pytest.raises(ParameterError):
        tr.TrendSettings(onset_rate_per_h=0.0)
    with pytest.raises(ParameterError):
        tr.TrendSettings(initial_growing_probability=1.0)
    t = tr.HingeTracker('pitch_link', LIMIT)
    with pytest.raises(ParameterError):
        t.update(2.0, np.nan, 0.01)
    t.update(4.0, 0.0, 0.01)
    with pytest.raises(ParameterError):
        t.update(2.0, 0.0, 0.01)
    with pytest.raises(ParameterError):
        tr.HingeTracker('pitch_link', 0.0)
    assert isinstance(tr.make_tracker('pitch_link', LIMIT, tr.TrendSettings(model='line')),
                      tr.TrendTracker)


def test_prediction_stats_of_a_campaign_summary():
    """study/campaign.py prediction_stats on a campaign.json's shape: a damaged series is scored
    against its law's limit hours, a healthy one counts advisories."""
    from hums_mmae.study.campaign import prediction_stats
    rng = np.random.default_rng(2)

    def summary(fault, growing):
        series = [{'seed': i, 'hours': HOURS.tolist(), 'faults': {'pitch_link': {
            'change': _series(rng, growing).tolist(), 'sd': [POSTERIOR_SD] * HOURS.size,
            'limit_hours': LIMIT_H if growing else None}}} for i in range(3)]
        return {'spec': {'fault': fault, 'onset_h': ONSET_H},
                'limits': {'pitch_link': {'change': LIMIT}}, 'series': series}
    damaged = prediction_stats(summary('pitch_link', True), tr.TrendSettings())['pitch_link']
    assert damaged['campaigns'] == 3 and damaged['coverage']['n'] == 3
    assert 0.0 <= damaged['coverage']['min'] <= damaged['coverage']['max'] <= 1.0
    assert damaged['advisories'] == 3 and damaged['in_time'] == 3
    assert damaged['lead_fraction']['min'] >= 0.2
    healthy = prediction_stats(summary('none', False), tr.TrendSettings())['pitch_link']
    assert healthy == {'campaigns': 3, 'advisories': 0}


def test_ground_station_parameters_choose_the_model():
    from hums_mmae.nodes import ground_station_trend as gt
    p = {'trend_horizon_h': 70.0, 'trend_growth_probability': 0.99, 'trend_min_flights': 5,
         'trend_model': 'line', 'trend_onset_rate_per_h': 0.01, 'trend_measurement': 'likelihood',
         'trend_growth_time_constants_h': [30, 60.0], 'trend_exponential_probability': 0.3,
         'trend_flight_sd': 'measurement', 'trend_flight_sd_scales': [1.0, 0.8, 1.0, 1.0],
         'trend_flight_combination': 'huber', 'trend_huber_threshold': 3.0}
    s = gt.settings_from_params(p)
    assert (s.flight_combination, s.huber_threshold) == ('huber', 3.0)     # E49
    assert (s.model, s.onset_rate_per_h, s.flight_sd, s.flight_sd_scales) == \
        ('line', 0.01, 'measurement', (('lag_damper', 0.8),))
    assert (s.measurement, s.growth_time_constants_h, s.exponential_probability) == \
        ('likelihood', (30.0, 60.0), 0.3)
    # [0.0]: no exponential law (an empty list has no type among ROS parameters)
    s = gt.settings_from_params({**p, 'trend_model': 'hinge', 'trend_growth_time_constants_h': [0.0]})
    assert s.growth_time_constants_h == ()
    with pytest.raises(ParameterError):
        gt.settings_from_params({**p, 'trend_measurement': 'median'})
    with pytest.raises(ParameterError):
        gt.settings_from_params({**p, 'trend_model': 'spline'})
    with pytest.raises(ParameterError):
        gt.settings_from_params({**p, 'trend_flight_sd': 'median'})
