"""study/onset.py's counting (no simulation): false-alarm episodes, the CUSUM's alarms with
restarts, censored delay percentiles with their bootstrap errors, the CLI wiring."""

import numpy as np
import pytest

from hums_mmae.study import onset as st


def test_alarm_episodes_count_rising_edges():
    alarm = np.array([[0, 1, 1, 0, 1, 0], [1, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]], bool)
    np.testing.assert_array_equal(st.alarm_episodes(alarm), [2, 1, 0])
    # the start's alarm still on at the skip is not one, nor its flicker before the first
    # revolution without an alarm
    np.testing.assert_array_equal(st.alarm_episodes(alarm, skip=1), [1, 0, 0])
    np.testing.assert_array_equal(st.alarm_episodes(alarm, skip=4), [0, 0, 0])
    flicker = np.array([[1, 1, 0, 1, 1, 0, 0, 1]], bool)
    np.testing.assert_array_equal(st.alarm_episodes(flicker, skip=2), [2])
    np.testing.assert_array_equal(st.alarm_episodes(np.array([[1, 1, 1, 0, 1]], bool), 1), [1])


def test_cusum_alarms_restart_after_each_alarm():
    inc = np.zeros((1, 10, 2))
    inc[0, [1, 2], 0] = 3.0     # 3, 6: an alarm at h = 5 (at revolution 2)
    inc[0, 3, 0] = 3.0          # restarted: 3 < 5, no second alarm
    inc[0, 6:9, 1] = 2.0        # 2, 4, 6: the other fault's alarm
    assert st.cusum_alarms(inc, 5.0) == 2
    assert st.cusum_alarms(inc, 100.0) == 0
    assert st.cusum_alarms(inc, 2.0) == 6   # every increment alarms (each resets)


def test_delay_stats_with_censored_runs():
    rng = np.random.default_rng(9201)
    d = np.array([1.0] * 90 + [2.0] * 8 + [np.inf] * 2)
    out = st.delay_stats(d, 8, rng)
    assert out['median'] == 1.0 and out['p95'] == 2.0
    assert out['detected'] == pytest.approx(0.98)
    assert out['median_se'] == pytest.approx(0.0)
    late = st.delay_stats(np.array([1.0] * 90 + [np.inf] * 10), 8, rng)
    assert late['p95'] is None and late['p95_se'] is None    # not reached within the run
    assert st._first_at_or_after(np.array([[0, 1, 0, 1], [0, 0, 0, 0]], bool), 2).tolist() \
        == [3, np.inf]


def test_poisson_upper_bound():
    assert st._poisson_upper(0) == pytest.approx(2.9957, abs=1e-3)
    assert st._poisson_upper(5) == pytest.approx(10.513, abs=1e-2)


def test_study_options_and_cli():
    from hums_mmae.cli import build_parser
    with pytest.raises(ValueError):
        st.OnsetStudy(onset_rev=1, skip_revs=2)
    with pytest.raises(ValueError):
        st.OnsetStudy(settings=('nope',))
    args = build_parser().parse_args(['study', 'onset', '--sensors', 'tip', '--truths', 'ideal',
                                      '--onset-runs', '3', '--json'])
    assert args.command == 'cmd_study_onset' and args.onset_runs == 3 and args.json
    with pytest.raises(ValueError):
        st.OnsetStudy(realistic_banks=('nope',))
    with pytest.raises(ValueError):
        st.OnsetStudy(drift_sd_fraction=float('nan'))
    args = build_parser().parse_args(['study', 'onset', '--banks', 'disturbance_aware',
                                      '--drift-sd-fraction', '1'])
    assert args.banks == 'disturbance_aware' and args.drift_sd_fraction == 1.0
    with pytest.raises(SystemExit):
        build_parser().parse_args(['study', 'onset', '--drift-sd-fraction', '-1'])


def test_cusum_drift_puts_the_healthy_mean_below_zero():
    rng = np.random.default_rng(9301)
    # fault 0: healthy mean +0.1 (a model error that favours it); fault 1: far below 0
    inc = np.stack([rng.normal(0.1, 0.5, (6, 200)), rng.normal(-5.0, 1.0, (6, 200))], axis=-1)
    drift = st.cusum_drift(inc, 0.5)
    m, sd = inc[..., 0].mean(), inc[..., 0].std(ddof=1)
    assert drift[0] == pytest.approx(m + 0.5 * sd)
    assert drift[1] == 0.0                      # already -k sd below 0: the plain LR CUSUM
    shifted = inc - drift
    assert shifted[..., 0].mean() == pytest.approx(-0.5 * sd)
    # the threshold designed on the drifted fit exists; on the raw one (mean > 0) it does not
    from hums_mmae.core import onset as core
    sds = inc.reshape(-1, 2).std(axis=0, ddof=1)
    h = core.design_threshold(inc.reshape(-1, 2).mean(axis=0) - drift, sds, 0.1)
    assert 0 < h < 100
    with pytest.raises(core.ParameterError):
        core.design_threshold(inc.reshape(-1, 2).mean(axis=0), sds, 0.1, h_max=100.0)


def test_a_cell_with_an_onset():
    """CellSpec.onset_s (a step in each run) reaches the cell's truth: the verdict of a run whose
    pitch link fails in its 2nd revolution names it; the default keeps the cells' keys."""
    import math

    from hums_mmae.study.cells import CellSpec
    from hums_mmae.study.rigid import study_cell
    from hums_truth.rigid.onset import FaultOnset

    plain = CellSpec(sensors='tip', severities='case3', level=None, truth='pitch_link')
    assert 'onset_s' not in plain.as_dict()
    with pytest.raises(ValueError):
        CellSpec(truth='none', onset_s=0.1)
    setup = plain.bank_setup()
    rev_s = 2 * math.pi / setup.params().rotor_speed
    cell = study_cell(setup, 'pitch_link', runs=6, seed=9202, min_runs=6,
                      severity=setup.severities['pitch_link'], onset=FaultOnset(1.5 * rev_s))
    assert cell['onset'] == {'onset_s': 1.5 * rev_s, 'ramp_s': 0.0}
    assert cell['p_i'] == 1.0


def test_scan_fit_recovers_an_exponential_tail_and_checks_it():
    """Counts drawn from rate(h) = 2000 exp(-1.2 h) per hour over 0.2 h: the local fit's slope
    and its extrapolation to a setting's threshold, the held-out point's prediction near its
    count; too few counted points give no fit (an error, not a number)."""
    rng = np.random.default_rng(9203)
    hs = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    counts = rng.poisson(0.2 * 2000 * np.exp(-1.2 * hs))
    fit = st.scan_fit([(h, int(c), 0.2) for h, c in zip(hs, counts)], {'x': 8.0})
    assert abs(fit['slope'] - 1.2) < 0.3
    assert fit['rates_per_hour']['x'] == pytest.approx(2000 * np.exp(-9.6), rel=1.5)
    assert abs(fit['check']['predicted'] - fit['check']['counted']) < \
        4 * np.sqrt(fit['check']['counted']) + 2
    assert 'error' in st.scan_fit([(1.0, 5, 0.2), (2.0, 1, 0.2)], {'x': 8.0})
    assert st.effective_threshold('floor', 5) == pytest.approx(np.log((1 - 4 * 5e-4) / 5e-4))


def test_onset_diagnosis_increment_stats():
    from hums_mmae.study.onset_diagnosis import increment_stats
    rng = np.random.default_rng(9302)
    airspeed = np.array([130.0, 135.0, 140.0, 145.0, 150.0, 155.0])
    # a per-flight bias that follows the airspeed, and a swing of period 10 revolutions
    bias = -0.1 * (airspeed - 140.0)
    swing = np.sin(2 * np.pi * np.arange(60) / 10.0)
    inc = bias[:, None] + swing[None, :] + rng.normal(0.0, 0.1, (6, 60))
    st = increment_stats(inc, airspeed=airspeed, gross_weight=np.full(6, 4200.0))
    assert st['corr_flight_mean_airspeed'] < -0.99
    assert st['corr_flight_mean_gross_weight'] is None      # a constant: no correlation
    assert st['autocorrelation'][4] < -0.8                   # half the swing's period
    assert st['flights_positive'] == pytest.approx(0.5)
    assert st['mean'] == pytest.approx(inc.mean())
    with pytest.raises(ValueError):
        increment_stats(inc[:1])
