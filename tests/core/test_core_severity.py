"""Severity per run (E21-E23) and the trend across flights (E24-E26), pure core: the units are
the truth's fault table's, the posterior of an exactly quadratic profile is the truncated normal
and its 90 % interval covers 90 % of seeded draws, the level-and-slope tracker finds a linear
growth's rate and time to the limit, a constant severity raises no advisory, and the
severity sub-bank's hypotheses are the fault at the grid's changes."""

import numpy as np
import pytest
from scipy.stats import norm

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr
from hums_mmae.core.errors import ParameterError
from hums_truth.rigid.faults import CASE3_SEVERITY, FAULTS, Fault, change_factor, fault_change


def test_units_from_the_truths_fault_table():
    for name, (parameter, kind, levels) in FAULTS.items():
        q = sv.quantity(name)
        assert q['parameter'] == parameter
        f = Fault(name, severity=levels[0])
        c = sv.change_of(f)
        assert c == fault_change(f) > 0
        assert sv.fault_of_change(name, c) == Fault(name, severity=levels[0])
        assert sv.fault_of_change(name, 0.0) is None
        assert change_factor(name, c) == pytest.approx(f.factor())
        if kind == 'multiply':
            assert q['unit'] == 'x' and sv.physical(name, c) == pytest.approx(levels[0])
        else:
            assert q['unit'] == '%' and sv.physical(name, c) == pytest.approx(100 * levels[0])
    assert sv.case3_references()['pitch_bearing'] == pytest.approx(CASE3_SEVERITY['pitch_bearing'] - 1)


def test_grid():
    g = sv.change_grid('pitch_link', 0.05)
    assert len(g) == sv.DEFAULT_POINTS and g[0] == 0.0 and g[-1] == pytest.approx(0.10)
    assert sv.change_grid('lag_damper', 0.68)[-1] == sv.REDUCE_MAX
    with pytest.raises(ParameterError):
        sv.change_grid('pitch_link', 0.0)
    with pytest.raises(ParameterError):
        sv.change_grid('pitch_link', 0.05, points=2)


def _quadratic_profile(y_mean, sigma, grid):
    return -0.5 * ((np.asarray(grid)[None, :] - np.asarray(y_mean)[:, None]) / sigma) ** 2


def test_posterior_of_a_quadratic_profile_is_the_truncated_normal():
    grid = sv.change_grid('pitch_link', 0.05)
    est = sv.estimate('pitch_link', _quadratic_profile([0.05], 0.006, grid), grid)[0]
    # far from the bounds: the normal's median and quantiles
    assert est.change == pytest.approx(0.05, abs=2e-4)
    assert est.low == pytest.approx(0.05 - 1.6449 * 0.006, abs=3e-4)
    assert est.high == pytest.approx(0.05 + 1.6449 * 0.006, abs=3e-4)
    assert est.sd == pytest.approx(0.006, rel=0.02)
    assert not est.at_bound
    # near zero: one-sided, within the range
    est = sv.estimate('pitch_link', _quadratic_profile([-0.01], 0.01, grid), grid)[0]
    assert 0.0 <= est.low < est.change < est.high
    a = (0 - -0.01) / 0.01
    b = (0.1 - -0.01) / 0.01
    q50 = -0.01 + 0.01 * norm.ppf(norm.cdf(a) + 0.5 * (norm.cdf(b) - norm.cdf(a)))
    assert est.change == pytest.approx(q50, abs=5e-4)


def test_interval_covers_ninety_percent_of_seeded_draws():
    rng = np.random.default_rng(31)
    grid = sv.change_grid('moisture', 0.005)
    true, sigma, n = 0.004, 0.0012, 4000
    y = true + sigma * rng.standard_normal(n)             # the sufficient statistic of a run
    est = sv.estimate('moisture', _quadratic_profile(y, sigma, grid), grid)
    inside = np.mean([e.low <= true <= e.high for e in est])
    assert abs(inside - 0.90) < 3 * np.sqrt(0.09 / n) + 0.01
    assert abs(np.mean([e.change for e in est]) - true) < 3 * sigma / np.sqrt(n) + 1e-4


def test_estimate_text_and_dict():
    grid = sv.change_grid('pitch_bearing', 0.5)
    e = sv.estimate('pitch_bearing', _quadratic_profile([0.5], 0.05, grid), grid)[0]
    assert e.text().startswith('pitch_bearing: pitch damping factor x1.50')
    d = e.to_dict()
    assert d['value'] == pytest.approx(1.5, abs=0.01) and d['unit'] == 'x'


def test_severity_setup_hypotheses_are_the_grid():
    from hums_mmae.core.bank_setup import BankSetup
    from hums_sensors import SensorSet
    base = BankSetup(SensorSet.from_names(['hub']), level=None, severities=CASE3_SEVERITY)
    grid = sv.change_grid('pitch_bearing', 0.5, points=5)
    s = sv.SeveritySetup.of(base, 'pitch_bearing', grid)
    hyps = s.hypotheses()
    assert hyps[0] is None and [sv.change_of(f) for f in hyps[1:]] == pytest.approx(grid[1:])
    assert s.sensors is base.sensors and s.known_inputs == base.known_inputs
    with pytest.raises(ParameterError):
        sv.SeveritySetup.of(base, 'pitch_bearing', (0.1, 0.2, 0.3))


def test_trend_finds_a_linear_growth_and_its_time_to_the_limit():
    rng = np.random.default_rng(7)
    hours = np.arange(2.0, 101.0, 2.0)
    rate, limit, sd = 0.002, 0.30, 0.01                     # 0.2 % per hour, 30 % limit
    true = rate * hours
    y = true + sd * rng.standard_normal(hours.size)
    # the straight line's rate (E24; E39's exponential laws off): their mixture's rate is the
    # laws' grown one as well (measured +16 % on this series, its interval 30-53 h still
    # holding the truth's 50 h, its advisory at 76 h for the line's 80 h)
    t_true = (limit - true[-1]) / rate
    advised = {}
    for name, settings in (('line', tr.TrendSettings(growth_time_constants_h=())),
                           ('default', tr.TrendSettings())):
        last = tr.track('pitch_link', limit, hours, y, np.full(hours.size, sd), settings)[-1]
        if name == 'line':
            assert last.rate == pytest.approx(rate, rel=0.15)
        assert last.time_to_limit_low_h <= t_true <= last.time_to_limit_high_h
        assert last.advisory and last.advisory_hours < 100
        assert 'reaches the 30.0 % limit in' in last.text()
        advised[name] = last.advisory_hours
    assert advised['default'] <= advised['line']


def test_constant_severity_raises_no_advisory():
    rng = np.random.default_rng(11)
    advised = 0
    for _ in range(40):
        hours = np.arange(2.0, 121.0, 2.0)
        y = 0.01 + 0.01 * rng.standard_normal(hours.size)
        advised += tr.track('pitch_link', 0.30, hours, y, np.full(hours.size, 0.01))[-1].advisory
    assert advised <= 2


def test_trend_refuses_bad_input():
    t = tr.TrendTracker('moisture', 0.04)
    with pytest.raises(ParameterError):
        t.update(1.0, np.nan, 0.1)
    t.update(2.0, 0.0, 0.01)
    with pytest.raises(ParameterError):
        t.update(1.0, 0.0, 0.01)
    with pytest.raises(ParameterError):
        tr.TrendTracker('moisture', -1.0)
    assert tr.default_limits()['pitch_bearing'] == pytest.approx(7.0)
