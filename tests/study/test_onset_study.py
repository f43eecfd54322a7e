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


def test_onset_shape_and_realistic_options():
    """The ramp and the realistic bank's options (issue 32 / case 11): checked before a study
    flies, one line each; the truth's onset is a ramp of ramp_revs revolutions from onset_rev."""
    from hums_mmae.cli import build_parser
    from hums_truth.rigid.faults import Fault
    from hums_truth.rigid.onset import FaultOnset
    step = st.OnsetStudy()
    assert step.onset(0.2) == FaultOnset(step.onset_rev * 0.2, 0.0)
    ramp = st.OnsetStudy(onset_shape='ramp', ramp_revs=3)
    assert ramp.onset(0.2) == FaultOnset(ramp.onset_rev * 0.2, 3 * 0.2)
    # the truth's ramp over exactly ramp_revs one-revolution steps at the revolution's period
    dt = 0.2 / 128
    segments = ramp.onset(0.2).segments(Fault('pitch_link', severity=0.8), 128 * 12, dt, 128)
    assert [k for k, _ in segments] == [0, 512, 640, 768]
    for bad in ({'onset_shape': 'spike'}, {'ramp_revs': 0}, {'ramp_revs': 2.0},
                {'warm_start_revs': -1}, {'calibration_revs': 0}, {'calibration_revs': 101},
                {'regimes': 'airspeed'}, {'regime_airspeed_gap_kt': 0.0},
                {'regime_airspeed_gap_kt': float('nan')},
                # E30 needs the rotor speed as a known input: not today's calibrated bank
                {'warm_start_revs': 20}):
        with pytest.raises(ValueError):
            st.OnsetStudy(**bad)
    st.OnsetStudy(warm_start_revs=20, realistic_banks=('disturbance_aware',))
    st.OnsetStudy(warm_start_revs=20, truths=('ideal',))      # no realistic bank to start
    args = build_parser().parse_args([
        'study', 'onset', '--onset-shape', 'ramp', '--ramp-revs', '5', '--settings',
        'markov_1e-5', '--warm-start-revs', '20', '--calibration-runs', '15',
        '--calibration-revs', '100', '--regimes', 'flight_state', '--banks', 'disturbance_aware',
        '--regime-airspeed-gap-kt', '1.0'])
    assert (args.onset_shape, args.ramp_revs, args.settings, args.warm_start_revs,
            args.calibration_runs, args.calibration_revs, args.regimes,
            args.regime_airspeed_gap_kt) == \
        ('ramp', 5, 'markov_1e-5', 20, 15, 100, 'flight_state', 1.0)
    for bad in (['--onset-shape', 'spike'], ['--ramp-revs', '0'], ['--calibration-revs', '101'],
                ['--regimes', 'x'], ['--warm-start-revs', '-1'],
                ['--regime-airspeed-gap-kt', '0']):
        with pytest.raises(SystemExit):
            build_parser().parse_args(['study', 'onset', *bad])


def test_a_ramp_is_found_later_than_a_step(tmp_path):
    """The same seeded onset runs (ideal truth, tip, pitch link) with a step and with a ramp of
    3 revolutions: the step is found in its onset revolution, the ramp (a third of the change
    in its first revolution) only when its change has grown, and the delay is counted from the
    ramp's start. Beside the bank's columns, the classical detector's CUSUM on the same runs
    and E41's bound, in the JSON, the summary and the plot."""
    kw = dict(sensors=('tip',), faults=('pitch_link',), truths=('ideal',), settings=('floor',),
              onset_runs=3, onset_revs=10, onset_rev=4, healthy_runs=2, healthy_revs=12,
              seed=9411, calibration_runs=8)
    got, res = {}, {}
    for shape in ('step', 'ramp'):
        res[shape] = st.run_study(st.OnsetStudy(onset_shape=shape, ramp_revs=3, **kw),
                                  out_dir=tmp_path / shape if shape == 'step' else None,
                                  log=lambda *a: None)
        tr = res[shape]['truths']['ideal']
        got[shape] = tr['sensors']['tip']['faults']['pitch_link']
        assert tr['onset']['shape'] == shape
    assert got['step']['floor']['detection']['median'] == 1.0
    ramp = got['ramp']['floor']['detection']
    assert ramp['detected'] == 1.0 and ramp['median'] > 1.0
    assert ramp['median'] <= 3.0      # found by the ramp's full change at the latest
    # the classical detector (8 calibration runs of the ideal truth, one revolution at a time)
    cell = res['step']['truths']['ideal']['sensors']['tip']
    assert cell['classical']['detector']['training_revolutions'] == 8 * 5
    assert cell['classical']['cusum']['threshold'] > 0
    assert got['step']['classical']['detection']['runs'] == 3
    assert got['step']['classical']['detection']['median'] <= 2.0
    # E41: the pitch link's d' per revolution is large on the tip (a step found in its onset
    # revolution); the ramp's first third is evidence against it, found in its second
    bound = cell['bound']
    assert bound['threshold'] == pytest.approx(np.log(res['step']['revolutions_per_hour'] / 0.1))
    assert bound['d_prime']['pitch_link'] > 5.0
    assert got['step']['bound']['delay'] == 1 and got['ramp']['bound']['delay'] == 2
    assert set(bound['lag1_autocorrelation']) == set(st.FAULTS)
    lines = '\n'.join(st.summary_lines(res['step']))
    assert 'classical cusum h=' in lines and 'bound E41' in lines
    assert (tmp_path / 'step' / 'onset_tradeoff.png').stat().st_size > 0
    assert res['step']['goal']['bound']['delay'] == 1


def test_regime_of_runs():
    from hums_mmae.core.regimes import Regime
    regimes = [Regime('r0', (130.0, 138.0), (4000.0, 4300.0)),
               Regime('r1', (138.0, 146.0), (4000.0, 4300.0))]
    got = st.regime_of_runs(regimes, np.array([131.0, 145.0, 150.0, np.nan]),
                            np.array([4100.0, 4100.0, 4100.0, 4100.0]))
    assert got.tolist() == [0, 1, -1, -1]     # outside every bin, or not measured: none
    assert st.regime_of_runs([None], np.array([np.nan, 1.0]), None).tolist() == [0, 0]


def test_run_banks_per_regime_and_with_the_warm_start():
    """_run_banks filters each run with the banks of its measured flight state's regime and
    leaves a run in none out; with E30 the filters start from the rotor-speed history's
    response (FilterBank.run's u_history), not from x0."""
    import dataclasses

    from hums_mmae.core.bank import FilterBank
    from hums_mmae.core.regimes import Regime
    from hums_mmae.study.cells import CellSpec
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    setup = dataclasses.replace(
        CellSpec(sensors='tip', severities='case3', level=None).bank_setup(),
        known_inputs='rotor_speed', warm_start_revs=4)
    params = setup.params()
    rec = simulate_truth(params, None, setup.sensors, n_runs=3, n_revs=2,
                         samples_per_rev=setup.samples_per_rev, seed=9412,
                         fidelity=truth_spec('rotor_speed', setup.params_path), aircraft=94)
    rec = dataclasses.replace(rec, airspeed_kt=np.array([120.0, 145.0, 160.0]),
                              gross_weight_kg=np.full(3, 4100.0))
    bank = FilterBank(setup.models(), p_min=5e-4)
    regimes = [Regime('r0', (100.0, 140.0), (None, None)),
               Regime('r1', (140.0, 150.0), (None, None))]
    ident, rev_ll, kept = st._run_banks([(r, {'floor': bank}) for r in regimes], setup, rec,
                                        params)
    assert kept.tolist() == [True, True, False]
    assert ident['floor'].shape == (2, 2) and rev_ll.shape == (2, 2, len(setup.names))
    u = setup.inputs_from_record(rec, params)[:2]
    hist = setup.history_from_record(rec, params)[:2]
    ref = bank.run(rec.z[:2], u=u, u_history=hist, store_residuals=False)
    from hums_mmae.core import onset as onset_core
    np.testing.assert_allclose(
        rev_ll, onset_core.revolution_log_likelihoods(ref.log_lik, setup.samples_per_rev))
    cold = bank.run(rec.z[:2], u=u, store_residuals=False)
    assert not np.allclose(ref.log_lik[:, :8], cold.log_lik[:, :8])   # the start differs


def test_flight_mean_stats_follow_the_airspeed():
    rng = np.random.default_rng(9413)
    airspeed = np.array([136.0, 140.0, 144.0] * 4)
    inc = (-0.5 * (airspeed - 140.0))[:, None, None] + rng.normal(0.0, 1.0, (12, 100, 1))
    got = st.flight_mean_stats(inc, airspeed, ['pitch_link'])['pitch_link']
    assert got['corr_airspeed'] < -0.95
    assert got['sd_between_flights'] > 10 * got['sd_from_within']
    assert got['sd_from_within'] == pytest.approx(0.1, rel=0.15)
    assert st.flight_mean_stats(inc, np.full(12, 140.0), ['p'])['p']['corr_airspeed'] is None


def test_calibration_summary_reads_what_the_calibration_learnt(tmp_path):
    """The study's record of cause (1) of case 11: per regime, the noise scales and the gust the
    bank's calibration learnt, and the runs it learnt them from."""
    import dataclasses

    from hums_mmae.core.calibration import Calibration
    from hums_mmae.study.cells import CellSpec
    from hums_mmae.tools.calibrate import calibrate_runs
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    setup = CellSpec(sensors='tip', severities='case3', level=None).bank_setup()
    params = setup.params()
    rec = simulate_truth(params, None, setup.sensors, n_runs=3, n_revs=2,
                         samples_per_rev=setup.samples_per_rev, seed=9414,
                         fidelity=truth_spec('ideal', setup.params_path))
    cal = calibrate_runs(setup, rec.z, {'runs': 3, 'revs_per_run': 2}, 2)
    path = cal.save(tmp_path / 'cal.json')
    got = st.calibration_summary(dataclasses.replace(setup, calibration_path=str(path)), params)
    back = Calibration.load(path)
    assert got == [{'regime': back.regime.name, 'process_noise_scale': back.process_noise_scale,
                    'measurement_noise_scale': back.measurement_noise_scale,
                    'gust_sigma_w_m_s': None, 'gust_length_m': None, 'gust_at_search_edge': None,
                    'runs': 3, 'revs_per_run': 2, 'regime_runs': None}]


def test_alarmed_by_revolution_bands():
    """The healthy flights' alarm fraction per band of revolutions since the flight's start: a
    bank that learnt from 5-revolution runs and drifts into alarm later shows it there."""
    alarm = np.zeros((2, 150), dtype=bool)
    alarm[:, 50:] = True
    alarm[0, 3] = True
    assert st.alarmed_by_revolution(alarm, 2) == {'2-4': pytest.approx(1 / 6), '5-19': 0.0,
                                                  '20-49': 0.0, '50-149': 1.0}
    assert list(st.alarmed_by_revolution(alarm[:, :12], 2)) == ['2-4', '5-11']


def test_expected_cusum_delay_of_a_ramp():
    """E40's mean path: with the truth at a fraction a_n of the hypothesis' change a
    revolution's log-likelihood ratio has mean (2 a_n - 1) D, so a ramp's first half is
    evidence against the fault and the CUSUM waits for a_n > 1/2."""
    np.testing.assert_allclose(st.ramp_fractions(4, 6), [0.25, 0.5, 0.75, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(st.ramp_fractions(1, 2), [1.0, 1.0])      # a step
    # D = 4, h = 11: step 4, 8, 12 -> 3; ramp -2, 0, 2, 4, 4, 4 -> g 0, 0, 2, 6, 10, 14 -> 6
    assert st.expected_cusum_delay(4.0, 0.0, 11.0, 1, 8) == 3
    assert st.expected_cusum_delay(4.0, 0.0, 11.0, 4, 8) == 6
    assert st.expected_cusum_delay(4.0, 1.0, 11.0, 1, 8) == 4          # the drift: 3 a revolution
    assert st.expected_cusum_delay(4.0, 0.0, 11.0, 4, 5) is None        # beyond the run
    # the mean path against Gaussian increments of that mean: the simulated median delay
    rng = np.random.default_rng(9415)
    a = st.ramp_fractions(4, 8)
    inc = (2 * a - 1) * 36.0 + rng.normal(0.0, 8.0, (2000, 8))
    g, first = np.zeros(2000), np.full(2000, 99)
    for n in range(8):
        g = np.maximum(0.0, g + inc[:, n])
        first = np.where((g >= 11.0) & (first == 99), n + 1, first)
    assert np.median(first) == st.expected_cusum_delay(36.0, 0.0, 11.0, 4, 8) == 3
