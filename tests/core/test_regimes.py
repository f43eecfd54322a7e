"""Regime-aware baselines (core/regimes.py, core/regime_decisions.py, the calibration file of
several regimes): selection of a regime from a measured flight state, learning regime bins from
healthy runs' states, one file holding several regimes (and the version-1 file still read),
and a run in a regime without a baseline flagged instead of decided against another regime."""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.core import calibration as C
from hums_mmae.core import regimes as R
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.regime_decisions import FLAGGED, decide_by_regime, monte_carlo_cell_by_regime

N = 16
REVS = 5
# a version-1 file: the demo calibration as shipped before the demo flew the disturbance-aware
# bank (its file, written again, is version 2)
DEMO = Path(__file__).resolve().parent / 'data' / 'calibration_v1.json'
SLOW = R.Regime('slow', airspeed_kt=(100.0, 120.0), gross_weight_kg=(3900.0, 4300.0))
FAST = R.Regime('fast', airspeed_kt=(120.0, 140.0), gross_weight_kg=(3900.0, 4300.0))


def test_selection_names_the_regime_or_says_why_not():
    regimes = (SLOW, FAST)
    assert R.select_regime(regimes, R.FlightState(110.0, 4000.0)).index == 0
    assert R.select_regime(regimes, R.FlightState(120.0, 4000.0)).index == 1   # [low, high)
    out = R.select_regime(regimes, R.FlightState(150.0, 4000.0))
    assert not out.found and 'outside every calibrated regime' in out.reason
    assert '150.0 kt' in out.reason and 'slow' in out.reason and 'fast' in out.reason
    heavy = R.select_regime(regimes, R.FlightState(110.0, 4500.0))
    assert not heavy.found and '4500 kg' in heavy.reason
    missing = R.select_regime(regimes, R.FlightState(110.0, math.nan))
    assert not missing.found and 'gross weight not measured' in missing.reason
    assert 'no flight state' in R.select_regime(regimes, None).reason
    # one baseline for every flight state (a version-1 file) takes any run, measured or not
    assert R.select_regime((R.EVERY_FLIGHT_STATE,), None).found
    assert R.select_regime((R.EVERY_FLIGHT_STATE,), R.FlightState(300.0, 1.0)).found


def test_overlapping_or_empty_regimes_refused():
    with pytest.raises(R.RegimeError, match='overlap'):
        R.check_regimes((SLOW, R.Regime('mid', airspeed_kt=(115.0, 125.0))))
    with pytest.raises(R.RegimeError, match='empty'):
        R.Regime('bad', airspeed_kt=(120.0, 110.0))
    with pytest.raises(R.RegimeError, match='unique'):
        R.check_regimes((SLOW, dataclasses.replace(FAST, name='slow')))


def test_regimes_learnt_from_grouped_flight_states():
    rng = np.random.default_rng(3)
    # three flight conditions (airspeed, weight), ten runs each with measurement noise
    conditions = [(136.0, 4050.0), (141.0, 4250.0), (146.0, 4120.0)]
    a = np.concatenate([c[0] + 0.5 * rng.standard_normal(10) for c in conditions])
    w = np.concatenate([c[1] * (1 + 0.005 * rng.standard_normal(10)) for c in conditions])
    labels = R.group_flight_states(a, w)
    regimes, labels = R.regimes_from_groups(a, w, labels)
    assert len(regimes) == 3
    np.testing.assert_array_equal(labels, np.repeat([0, 1, 2], 10))
    for i, regime in enumerate(regimes):
        assert all(regime.contains(R.FlightState(x, y)) for x, y in zip(a[labels == i], w[labels == i]))
    # fresh runs of a condition fall in its regime; a condition never flown in none
    assert R.select_regime(regimes, R.FlightState(141.2, 4240.0)).index == 1
    assert not R.select_regime(regimes, R.FlightState(160.0, 4100.0)).found
    # two conditions closer than the gaps are one regime (the HUMS cannot tell them apart)
    close_a = np.concatenate([136.0 + 0.3 * rng.standard_normal(5), 137.5 + 0.3 * rng.standard_normal(5)])
    close_w = np.full(10, 4100.0)
    reg2, lab2 = R.regimes_from_groups(close_a, close_w, R.group_flight_states(close_a, close_w))
    assert len(reg2) == 1 and np.all(lab2 == 0)


def _model(random_model, rng):
    model = random_model(rng, n_phases=N, n=3, m=2, name='baseline', channels=('a', 'b'),
                         correlated=False)
    return dataclasses.replace(model, c=np.zeros_like(model.c))


def _calibration(model, z, regime):
    cal = C.calibrate(z, np.arange(z.shape[1]) % N, model,
                      lambda q, r: dataclasses.replace(model, qd=model.qd * q ** 2,
                                                       r=model.r * r ** 2, s=model.s * q * r,
                                                       p0=model.p0 * q ** 2),
                      sensors=('s',), sensor_sigma=np.sqrt(np.diagonal(model.r[0])),
                      rotor_params_hash='h0', provenance={'source': 'test'}, harmonics=3,
                      fit_noise=False)
    return dataclasses.replace(cal, regime=regime)


def test_one_file_holds_several_regimes(random_model, simulate, rng, tmp_path):
    model = _model(random_model, rng)
    z_slow = simulate(model, 4, REVS * N, np.random.default_rng(1))
    z_fast = simulate(dataclasses.replace(model, y0=model.y0 + 2.0), 4, REVS * N,
                      np.random.default_rng(2))
    cals = C.CalibrationSet((_calibration(model, z_slow, SLOW), _calibration(model, z_fast, FAST)))
    path = cals.save(tmp_path / 'regimes.json')
    doc = json.loads(path.read_text())
    assert doc['version'] == C.CALIBRATION_VERSION == 2 and len(doc['regimes']) == 2
    back = C.CalibrationSet.load(path)
    assert back.regime_names == ('slow', 'fast') and back.regimes == (SLOW, FAST)
    for a, b in zip(cals.calibrations, back.calibrations):
        np.testing.assert_array_equal(a.baseline, b.baseline)
        np.testing.assert_array_equal(a.baseline_se, b.baseline_se)
        assert a.process_noise_scale == b.process_noise_scale
    assert np.mean(back.for_regime('fast').baseline - back.for_regime('slow').baseline) > 1.5
    cal, sel = back.select(R.FlightState(130.0, 4000.0))
    assert sel.index == 1 and cal.regime == FAST
    cal, sel = back.select(R.FlightState(90.0, 4000.0))
    assert cal is None and 'outside every calibrated regime' in sel.reason
    # a reader of one baseline refuses the file: its baseline depends on the flight state
    with pytest.raises(C.CalibrationMismatchError, match='2 flight regimes'):
        C.Calibration.load(path)
    with pytest.raises(C.CalibrationMismatchError, match='no regime'):
        back.for_regime('hover')
    with pytest.raises(C.CalibrationMismatchError, match='overlap'):
        C.CalibrationSet((cals.calibrations[0], dataclasses.replace(cals.calibrations[1], regime=SLOW.__class__(
            'slow2', airspeed_kt=(110.0, 130.0)))))
    # a single-regime calibration round-trips through Calibration as before
    one = cals.calibrations[0]
    back_one = C.Calibration.load(one.save(tmp_path / 'one.json'))
    assert back_one.regime == SLOW
    np.testing.assert_array_equal(back_one.baseline, one.baseline)


def test_version_1_files_still_load(random_model, simulate, rng):
    cal = C.Calibration.load(DEMO)                   # the demo calibration of version 1
    assert cal.version == 1 and cal.regime == R.EVERY_FLIGHT_STATE
    assert cal.monte_carlo is not None and cal.baseline.shape == (cal.samples_per_rev, len(cal.channels))
    cal_set = C.CalibrationSet.load(DEMO)
    assert cal_set.regime_names == ('all',) and cal_set.select(None)[0] is not None
    # re-written, it is a version-2 file of one regime carrying the ground station's figures
    doc = cal.to_dict()
    assert doc['version'] == 2 and doc['monte_carlo'] == cal.monte_carlo
    np.testing.assert_array_equal(C.Calibration.from_dict(doc).baseline, cal.baseline)
    doc['version'] = 99
    with pytest.raises(C.CalibrationMismatchError, match='version'):
        C.Calibration.from_dict(doc)


def test_run_in_a_regime_without_baseline_is_flagged_not_a_false_alarm(random_model, simulate, rng):
    base = _model(random_model, rng)
    shift = 1.5 * np.sqrt(np.diagonal(base.r[0]))
    slow = dataclasses.replace(base, name='baseline')
    # the faster condition's healthy output is where the slow regime's damage hypothesis is
    fast_healthy = dataclasses.replace(base, y0=base.y0 + shift, name='baseline')
    banks = {0: FilterBank([slow, dataclasses.replace(base, y0=base.y0 + shift, name='damage')]),
             1: FilterBank([fast_healthy, dataclasses.replace(base, y0=base.y0 + 2 * shift,
                                                                name='damage')])}
    z = np.concatenate([simulate(slow, 20, REVS * N, np.random.default_rng(4)),
                        simulate(fast_healthy, 20, REVS * N, np.random.default_rng(5)),
                        simulate(fast_healthy, 10, REVS * N, np.random.default_rng(6))])
    states = [R.FlightState(110.0, 4000.0)] * 20 + [R.FlightState(130.0, 4000.0)] * 20
    fast_only = (FAST,)     # a calibration that never flew the slow condition
    sel_both = [R.select_regime((SLOW, FAST), s) for s in states] + [
        R.select_regime((SLOW, FAST), R.FlightState(150.0, 4000.0))] * 10
    dec = decide_by_regime(z, sel_both, banks.__getitem__, N)
    assert np.mean(dec.detected[:40]) <= 0.1          # each run against its own regime: healthy
    assert np.all(dec.flagged[40:]) and not np.any(dec.flagged[:40])
    assert np.all(dec.identified[40:] == FLAGGED) and not np.any(dec.detected[40:])
    assert dec.flags[45] == [R.NO_BASELINE] and '150.0 kt' in dec.reasons[45]
    assert np.all(np.isnan(dec.fitness[40:]))
    # the silent false alarm the flag prevents: the fast runs against the slow baseline
    wrong = decide_by_regime(z[20:40], [R.select_regime((SLOW,), R.FlightState(110.0, 4000.0))] * 20,
                             banks.__getitem__, N)
    assert np.mean(wrong.detected) >= 0.9
    # a Monte-Carlo cell in an uncalibrated regime: every run flagged, no p_FA claimed
    def sim(n_runs, seed):
        zz = simulate(slow, n_runs, REVS * N, np.random.default_rng(seed))
        return zz, None, [R.select_regime(fast_only, R.FlightState(110.0, 4000.0))] * n_runs
    cell = monte_carlo_cell_by_regime(sim, {0: banks[1]}.__getitem__, ('baseline', 'damage'),
                                      fast_only, 0, max_runs=20, batch=10, n_revs=REVS,
                                      samples_per_rev=N, min_runs=10)
    assert cell['flagged_runs'] == 20 and cell['n_runs'] == 0 and cell['p_fa'] is None
    assert cell['flags'] == [R.NO_BASELINE] and 'outside every calibrated regime' in cell['flag_reasons'][0]
