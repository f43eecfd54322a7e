"""Calibrated baseline (core/calibration.py) on small random periodic models: the TSA recovers a
noise-free periodic output exactly, its error falls as 1/sqrt(K), outlier runs are flagged, the
noise scales whiten the innovations, a file for another bank is rejected."""
import dataclasses

import numpy as np
import pytest

from hums_mmae.core import calibration as C
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.decisions import single_run_decision

N = 16          # phases per revolution of the small models
REVS = 5


def _setup(random_model, rng, **kw):
    model = random_model(rng, n_phases=N, n=3, m=2, name="baseline", channels=("a", "b"),
                         correlated=False, **kw)
    # the bank's rotor models have c = 0 (docs/method.md section 2): the periodic output is y0
    return dataclasses.replace(model, c=np.zeros_like(model.c))


def _calibrate(model, z, harmonics=None, fit_noise=True, model_for=None):
    model_for = model_for or (lambda q, r: _scaled(model, q, r))
    return C.calibrate(z, np.arange(z.shape[1]) % N, model, model_for, sensors=("s",),
                       sensor_sigma=np.sqrt(np.diagonal(model.r[0])), rotor_params_hash="h0",
                       provenance={"source": "test"}, harmonics=harmonics, fit_noise=fit_noise)


def _scaled(model, q, r):
    return dataclasses.replace(model, qd=model.qd * q ** 2, r=model.r * r ** 2, s=model.s * q * r,
                               p0=model.p0 * q ** 2)


def _true_output(model, correction):
    return dataclasses.replace(model, y0=model.y0 + correction)


def test_noise_free_healthy_data_recover_the_periodic_output_exactly(random_model, rng):
    model = _setup(random_model, rng)
    truth = rng.standard_normal((N, 2))             # the aircraft's own periodic output
    z = np.tile(truth, (3, REVS, 1))
    cal = _calibrate(model, z, harmonics=None, fit_noise=False)
    np.testing.assert_allclose(cal.baseline, truth, rtol=0, atol=1e-12)
    # with the projection: exact when the correction (truth - model) lies in harmonics 0..H
    t = np.arange(N) / N
    smooth = model.y0 + np.stack([0.3 + np.cos(2 * np.pi * t), np.sin(4 * np.pi * t)], axis=1)
    cal2 = _calibrate(model, np.tile(smooth, (2, REVS, 1)), harmonics=2, fit_noise=False)
    np.testing.assert_allclose(cal2.baseline, smooth, rtol=0, atol=1e-12)
    # and the projection drops what is above H
    cal1 = _calibrate(model, np.tile(smooth, (2, REVS, 1)), harmonics=1, fit_noise=False)
    assert np.max(np.abs(cal1.baseline - smooth)) > 0.5


def test_error_shrinks_as_one_over_sqrt_k(random_model, simulate, rng):
    model = _setup(random_model, rng)
    mse = {}
    for k in (2, 8, 32):
        errs = []
        for rep in range(12):
            z = simulate(model, k, REVS * N, np.random.default_rng([k, rep]))
            cal = _calibrate(model, z, fit_noise=False)
            errs.append(np.mean((cal.baseline - model.y0) ** 2))
        mse[k] = np.mean(errs)
    # mean-square error ~ 1/K: K * mse constant (within the scatter of 12 repetitions)
    ratios = [mse[2] / mse[8], mse[8] / mse[32]]
    assert all(2.5 < r < 6.5 for r in ratios), (mse, ratios)
    # the reported standard error is the measured one
    z = simulate(model, 32, REVS * N, np.random.default_rng(99))
    cal = _calibrate(model, z, fit_noise=False)
    assert 0.6 < np.sqrt(mse[32]) / np.sqrt(np.mean(cal.baseline_se ** 2)) < 1.6


def test_damaged_runs_in_the_set_are_flagged(random_model, simulate, rng):
    model = _setup(random_model, rng)
    healthy = simulate(model, 30, REVS * N, np.random.default_rng(1))
    t = np.arange(N) / N
    # a 1/rev signature of ~2 standard deviations of the healthy output (the state response)
    signature = 4.0 * np.stack([np.cos(2 * np.pi * t), 0.5 * np.sin(2 * np.pi * t)], axis=1)
    damaged = simulate(_true_output(model, signature), 3, REVS * N, np.random.default_rng(2))
    z = np.concatenate([healthy[:10], damaged, healthy[10:]])
    cal = _calibrate(model, z, harmonics=4, fit_noise=False)
    assert cal.outliers == [10, 11, 12]
    assert cal.provenance["runs_used"] == 30
    # the baseline is the healthy one (the damaged runs are left out)
    ref = _calibrate(model, healthy, harmonics=4, fit_noise=False)
    np.testing.assert_allclose(cal.baseline, ref.baseline, atol=1e-12)
    # a healthy set flags nothing
    assert ref.outliers == [] and ref.provenance['outlier_population'] == 0


def test_a_population_beyond_the_outlier_threshold_is_kept(random_model, simulate, rng):
    """A third of the runs with an output of their own (a flight condition the healthy aircraft
    flies: every third run, as the realistic truth assigns them) is beyond the robust threshold
    of the other two thirds but no rare run: none is left out, the provenance counts them, and
    the baseline is the mean of all the runs; a few such runs (at most MAX_OUTLIER_FRACTION)
    are still outliers."""
    from hums_mmae.core.calibration import MAX_OUTLIER_FRACTION
    model = _setup(random_model, rng)
    t = np.arange(N) / N
    # the condition's own 1/rev output, well beyond the runs' noise (50 revolutions average it)
    offset = 20.0 * np.stack([np.cos(2 * np.pi * t), 0.5 * np.sin(2 * np.pi * t)], axis=1)
    z = simulate(model, 30, REVS * N, np.random.default_rng(5))
    other = simulate(_true_output(model, offset), 10, REVS * N, np.random.default_rng(6))
    z[2::3] = other                                      # runs 2, 5, ..., 29
    cal = _calibrate(model, z, harmonics=4, fit_noise=False)
    assert cal.outliers == [] and cal.provenance['outlier_population'] == 10
    assert cal.provenance['runs_used'] == 30
    # each of the 10 is beyond the threshold: alone among 27 healthy runs it is an outlier
    few = np.concatenate([z[np.arange(30) % 3 != 2], other[:3]])       # 20 + 3: 13 % of 23
    assert 3 <= MAX_OUTLIER_FRACTION * len(few)
    flagged = _calibrate(model, few, harmonics=4, fit_noise=False)
    assert flagged.outliers == [20, 21, 22] and flagged.provenance['outlier_population'] == 0


def test_noise_scales_whiten_the_innovations(random_model, simulate, rng):
    model = _setup(random_model, rng)
    # nominal: the model's own data pass the whiteness check, the noise stays nominal
    cal = _calibrate(model, simulate(model, 20, REVS * N, np.random.default_rng(3)))
    assert (cal.process_noise_scale, cal.measurement_noise_scale) == (1.0, 1.0)
    # the truth's sensor noise is twice the filters': the fit finds R sigma x ~2, NIS -> 1
    noisy = _scaled(model, 1.0, 2.0)
    cal = _calibrate(model, simulate(noisy, 20, REVS * N, np.random.default_rng(4)))
    before, after = cal.whiteness["nominal_noise"], cal.whiteness["calibrated"]
    assert before["nis_mean"] > 2.0
    assert abs(after["nis_mean"] - 1.0) < 0.05
    assert 1.6 < cal.measurement_noise_scale < 2.4


def test_ideal_data_calibrated_bank_decides_like_the_nominal(random_model, simulate, rng):
    base = _setup(random_model, rng)
    other = dataclasses.replace(base, name="fault", y0=base.y0 + 0.3 * rng.standard_normal((N, 2)))
    cal = _calibrate(base, simulate(base, 30, REVS * N, np.random.default_rng(5)), harmonics=4)
    models = [base, other]
    calibrated = [dataclasses.replace(m, y0=cal.calibrated_y0(m.y0, base.y0)) for m in models]
    test = np.concatenate([simulate(m, 100, REVS * N, np.random.default_rng(6 + j))
                           for j, m in enumerate(models)])
    d0 = single_run_decision(FilterBank(models).run(test).prob, N).identified
    d1 = single_run_decision(FilterBank(calibrated).run(test).prob, N).identified
    assert np.mean(d0 == d1) >= 0.95
    truth = np.repeat([0, 1], 100)
    assert abs(np.mean(d0 == truth) - np.mean(d1 == truth)) <= 0.03


def test_file_round_trip_and_mismatch_rejected(random_model, simulate, rng, tmp_path):
    model = _setup(random_model, rng)
    cal = _calibrate(model, simulate(model, 5, REVS * N, np.random.default_rng(7)), harmonics=3)
    path = cal.save(tmp_path / "cal.json")
    back = C.Calibration.load(path)
    np.testing.assert_array_equal(back.baseline, cal.baseline)
    sigma = cal.sensor_sigma
    back.check_matches(("a", "b"), sigma, N, "h0")          # the bank it was made for
    with pytest.raises(C.CalibrationMismatchError, match="channels"):
        back.check_matches(("a", "c"), sigma, N, "h0")
    with pytest.raises(C.CalibrationMismatchError, match="samples per rev"):
        back.check_matches(("a", "b"), sigma, 2 * N, "h0")
    with pytest.raises(C.CalibrationMismatchError, match="other sensors"):
        back.check_matches(("a", "b"), 2 * sigma, N, "h0")
    with pytest.raises(C.CalibrationMismatchError, match="different rotor"):
        back.check_matches(("a", "b"), sigma, N, "h1")
    doc = cal.to_dict()
    doc["version"] = 99
    with pytest.raises(C.CalibrationMismatchError, match="version"):
        C.Calibration.from_dict(doc)
    (tmp_path / "other.json").write_text('{"p_fa": 0.1}')
    with pytest.raises(C.CalibrationMismatchError, match="not a hums calibration"):
        C.Calibration.load(tmp_path / "other.json")


def test_bad_healthy_data_named_errors(random_model, rng):
    model = _setup(random_model, rng)
    z = np.tile(model.y0, (2, REVS, 1))
    with pytest.raises(C.CalibrationError, match="tacho-aligned"):
        C.calibrate(z, (np.arange(z.shape[1]) + 3) % N, model, None, sensors=("s",),
                    sensor_sigma=np.ones(2), rotor_params_hash="h", provenance={})
    with pytest.raises(C.CalibrationError, match="less than one revolution"):
        _calibrate(model, z[:, :N - 1], fit_noise=False)
    bad = z.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(C.CalibrationError, match="NaN"):
        _calibrate(model, bad, fit_noise=False)
    with pytest.raises(C.DimensionError, match="channels"):
        _calibrate(model, z[:, :, :1], fit_noise=False)
    with pytest.raises(C.ParameterError, match="harmonics"):
        _calibrate(model, z, harmonics=N, fit_noise=False)


def _diverging(model):
    """A candidate whose periodic Riccati solution cannot converge: a random walk the channels
    do not see (its covariance grows by its process noise every sample, without bound)."""
    h = model.h.copy()
    h[:, :, 0] = 0.0
    phi = model.phi.copy()
    phi[:, 0, :] = 0.0
    phi[:, :, 0] = 0.0
    phi[:, 0, 0] = 1.0
    return dataclasses.replace(model, phi=phi, h=h)


def test_noise_search_skips_a_candidate_that_does_not_converge(random_model, simulate, rng):
    model = _setup(random_model, rng)
    from hums_mmae.core.errors import ConvergenceError
    from hums_mmae.core.riccati import periodic_solution
    with pytest.raises(ConvergenceError):
        periodic_solution(_diverging(model))

    def model_for(q, r):               # the Q x1.5 candidates' filters do not converge
        scaled = _scaled(model, q, r)
        return _diverging(scaled) if q == 1.5 else scaled
    noisy = _scaled(model, 1.0, 2.0)    # needs the search: R sigma x ~2
    cal = _calibrate(model, simulate(noisy, 20, REVS * N, np.random.default_rng(4)),
                     model_for=model_for)
    skipped = cal.whiteness["skipped"]
    assert [s["step"] for s in skipped] == [1]          # Q x1.5 leaves the search at step 1
    assert skipped[0]["process_noise_scale"] == 1.5 and "Riccati" in skipped[0]["reason"]
    assert all(t["process_noise_scale"] != 1.5 for t in cal.whiteness["search"])
    assert 1.6 < cal.measurement_noise_scale < 2.4
    assert abs(cal.whiteness["calibrated"]["nis_mean"] - 1.0) < 0.05
    # the nominal candidate itself skipped: no "before" statistics, the search still fits R
    cal = _calibrate(model, simulate(noisy, 20, REVS * N, np.random.default_rng(4)),
                     model_for=lambda q, r: _diverging(_scaled(model, q, r)) if q == 1.0
                     else _scaled(model, q, r))
    assert cal.whiteness["nominal_noise"] is None
    assert cal.process_noise_scale > 1.0 and cal.whiteness["skipped"][0]["process_noise_scale"] == 1.0


def test_noise_search_with_every_candidate_failing_is_a_calibration_error(random_model, simulate,
                                                                          rng):
    model = _setup(random_model, rng)
    z = simulate(model, 5, REVS * N, np.random.default_rng(8))
    with pytest.raises(C.CalibrationError, match="no .* candidate gives a filter that converges"):
        _calibrate(model, z, model_for=lambda q, r: _diverging(_scaled(model, q, r)))
    with pytest.raises(C.CalibrationError, match="nominal-noise filter does not converge"):
        _calibrate(model, z, fit_noise=False, model_for=lambda q, r: _diverging(model))


def test_the_noise_search_takes_at_most_noise_fit_runs_evenly_spread():
    np.testing.assert_array_equal(C.noise_fit_runs(12), np.arange(12))
    np.testing.assert_array_equal(C.noise_fit_runs(C.NOISE_FIT_RUNS),
                                  np.arange(C.NOISE_FIT_RUNS))
    for k in (31, 60, 100, 1000):
        idx = C.noise_fit_runs(k)
        assert idx.size == C.NOISE_FIT_RUNS == np.unique(idx).size
        assert (idx[0], idx[-1]) == (0, k - 1)
        assert np.diff(idx).max() <= np.ceil((k - 1) / (C.NOISE_FIT_RUNS - 1))
    # runs flown in three flight conditions in turn keep their shares (100 runs: 10 / 10 / 10)
    np.testing.assert_array_equal(np.bincount(C.noise_fit_runs(100) % 3), [10, 10, 10])


def test_a_search_on_the_spread_runs_finds_the_scale_of_all_of_them(random_model, simulate, rng,
                                                                    monkeypatch):
    """40 runs recorded in two blocks of 20, the sensor noise 1.6 times the filters' in the first
    and 2.4 times in the second: the search on 30 of them, spread over both blocks, finds the R
    scale that the search on all 40 finds (the first 30 would be three-quarters one block); the
    baseline and the provenance count every run."""
    model = _setup(random_model, rng)
    z = np.concatenate([simulate(_scaled(model, 1.0, 1.6), 20, REVS * N, np.random.default_rng(5)),
                        simulate(_scaled(model, 1.0, 2.4), 20, REVS * N, np.random.default_rng(6))])
    spread = _calibrate(model, z)
    assert spread.provenance["noise_fit_runs"] == C.NOISE_FIT_RUNS
    assert spread.provenance["runs_used"] == 40
    monkeypatch.setattr(C, "noise_fit_runs", lambda n: np.arange(n))
    every = _calibrate(model, z)
    assert every.provenance["noise_fit_runs"] == 40
    np.testing.assert_array_equal(spread.baseline, every.baseline)
    assert spread.measurement_noise_scale == pytest.approx(every.measurement_noise_scale, rel=0.03)
    monkeypatch.setattr(C, "noise_fit_runs", lambda n: np.arange(min(n, C.NOISE_FIT_RUNS)))
    first = _calibrate(model, z)      # the first 30: 20 of the quieter block, 10 of the other
    assert first.measurement_noise_scale < every.measurement_noise_scale - 0.05
