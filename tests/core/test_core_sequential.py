"""core/sequential.py (docs/method.md 6.1-6.3, E19, E20): per-run evidence, the learnt
Gaussian classes, Wald's thresholds, the multiple SPRT, the count tests and the measured OC/ASN,
on synthetic per-run evidence with seeded RNGs (no rotor, no ROS)."""

import math

import numpy as np
import pytest

from hums_mmae.core import sequential as sq
from hums_mmae.core.errors import ParameterError

NAMES = ["baseline", "f1", "f2"]


def _classes(rng, n=400, d1=2.0, d2=2.0):
    """Evidence l (runs, 3) of three truth classes: unit Gaussians, f1 shifts l_1 by d1, f2
    shifts l_2 by d2 (l_0 = 0, the baseline's own ratio)."""
    def draw(mu):
        x = rng.normal(size=(n, 2)) + mu
        return np.column_stack([np.zeros(n), x])
    ev = {"baseline": draw([0, 0]), "f1": draw([d1, 0]), "f2": draw([0, d2])}
    ident = {k: np.where(v[:, 1:].max(axis=1) > 1.0, 1 + v[:, 1:].argmax(axis=1), 0)
             for k, v in ev.items()}
    return ev, ident


def test_run_evidence_sums_accepted_samples_and_takes_the_baseline_out():
    ll = np.array([[[-1.0, -2.0], [np.nan, np.nan], [-3.0, -1.0]]])
    used = np.array([[True, False, True]])
    L, lr, n = sq.run_evidence(ll, used)
    np.testing.assert_allclose(L, [[-4.0, -3.0]])
    np.testing.assert_allclose(lr, [[0.0, 1.0]])
    assert n.tolist() == [2]
    L2, _, n2 = sq.run_evidence(ll)   # default: the finite samples
    np.testing.assert_allclose(L2, L) and n2.tolist() == [2]


def test_wald_thresholds_and_asn():
    a, b = sq.wald_thresholds(0.01, 0.01)
    assert a == pytest.approx(math.log(99)) and b == pytest.approx(-math.log(99))
    with pytest.raises(ParameterError):
        sq.wald_thresholds(0.6, 0.5)
    h0, h1 = sq.wald_asn(0.05, 0.05, 1.0)
    assert h1 == pytest.approx(0.9 * math.log(19) / 0.5) and h0 == pytest.approx(h1)


def test_gaussian_class_fit_and_logpdf_match_scipy():
    from scipy.stats import multivariate_normal
    rng = np.random.default_rng(1)
    x = rng.multivariate_normal([1.0, -2.0], [[2.0, 0.5], [0.5, 1.0]], size=500)
    g = sq.GaussianClass.fit(x, ridge=0.0)
    np.testing.assert_allclose(g.logpdf(x[:5]),
                               multivariate_normal(g.mean, g.cov).logpdf(x[:5]), rtol=1e-10)
    g2 = sq.GaussianClass.from_dict(g.to_dict())
    np.testing.assert_array_equal(g2.cov, g.cov)
    with pytest.raises(ParameterError):
        sq.GaussianClass.fit(x[:1])


def test_design_round_trips_through_its_file(tmp_path):
    rng = np.random.default_rng(2)
    ev, ident = _classes(rng)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, "synthetic")
    p = d.save(tmp_path / "design.json")
    e = sq.VerdictDesign.load(p)
    assert e.faults == ["f1", "f2"] and e.revs_per_run == 5
    np.testing.assert_allclose(e.log_ratios(ev["f1"][:3]), d.log_ratios(ev["f1"][:3]))
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ParameterError, match="not a verdict design"):
        sq.VerdictDesign.load(tmp_path / "bad.json")


def test_sequential_test_names_the_fault_and_accepts_healthy():
    rng = np.random.default_rng(3)
    ev, ident = _classes(rng)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5)
    t = sq.SequentialTest(d, 0.01, 0.01)
    s = t.state()
    while not s.complete:
        s = t.update(np.array([0.0, 2.5, 0.0]))
    assert s.outcome == "f1" and 1 <= s.runs <= 5
    t = sq.SequentialTest(d, 0.01, 0.01)
    s = t.state()
    while not s.complete:
        s = t.update(np.array([0.0, -0.5, -0.5]))
    assert s.outcome == sq.HEALTHY
    assert s.detail["alpha_per_fault"] == pytest.approx(0.005)   # Bonferroni over 2 faults
    t = sq.SequentialTest(d, 0.01, 0.01, max_runs=2)   # the budget: undecided
    for _ in range(2):
        s = t.update(np.array([0.0, 1.0, 1.0]))
    assert s.outcome == sq.UNDECIDED


def test_measured_oc_within_design_error_rates():
    """Sequences resampled from held-out synthetic runs: false verdicts of healthy sequences
    <= alpha + 2 s.e., every fault named correctly at >= 1 - beta - 2 s.e., Wald's ASN
    approximation about right for d' = 2 (a single fault's test)."""
    rng = np.random.default_rng(4)
    fit_ev, fit_id = _classes(rng)
    test_ev, test_id = _classes(rng)
    d = sq.VerdictDesign.learn(NAMES, fit_ev, fit_id, 5)
    oc = sq.operating_characteristic(d, test_ev, test_id, "sequential", 0.05, 0.05, 1000, seed=5)
    h = oc["baseline"]
    assert h["wrong"] <= 0.05 + 2 * h["wrong_se"]
    for f in ("f1", "f2"):
        assert oc[f]["correct"] >= 0.95 - 2 * math.sqrt(0.95 * 0.05 / 1000)
        assert oc[f]["asn"] < 6
    assert oc["baseline"]["sequences"] == 1000


def test_count_tests_identity_and_n_of_nd():
    rng = np.random.default_rng(6)
    ev, ident = _classes(rng, d1=3.0, d2=3.0)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5)
    t = sq.CountTest(d, "identity", 0.01, 0.01)
    assert set(t.tests) == {"f1", "f2"} and all(v is not None for v in t.tests.values())
    s = t.state()
    while not s.complete:
        s = t.update(identified=2)
    assert s.outcome == "f2" and s.runs == t.tests["f2"][1]
    t = sq.CountTest(d, "n_of_nd", 0.01, 0.01)
    s = t.state()
    while not s.complete:
        s = t.update(identified=0)
    assert s.outcome == sq.HEALTHY
    oc = sq.operating_characteristic(d, ev, ident, "identity", 0.01, 0.01, 200, seed=1)
    assert oc["f1"]["correct"] > 0.9
    with pytest.raises(ParameterError):
        sq.make_test(d, "vote", 0.01, 0.01)


def test_rate_smoothing_never_takes_zero_for_impossible():
    rng = np.random.default_rng(7)
    ev, ident = _classes(rng, n=100)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5)
    d.confusion["baseline"] = [100, 0, 0]
    assert d.rate("baseline", "f1") == pytest.approx(0.5 / 101)


def test_identity_leaves_an_untestable_fault_out():
    """A fault that healthy runs name as often as its own runs do has no N-of-n_D design: the
    identity test counts the others and names it untestable (it used to stay undecided)."""
    rng = np.random.default_rng(8)
    ev, ident = _classes(rng, d1=3.0, d2=3.0)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5)
    d.confusion["baseline"] = [300, 0, 100]
    d.confusion["f2"] = [300, 0, 100]
    t = sq.CountTest(d, "identity", 0.01, 0.01)
    s = t.state()
    while not s.complete:
        s = t.update(identified=1)
    assert s.outcome == "f1" and s.detail["untestable"] == ["f2"]


def _tailed_classes(rng, n, frac=0.025):
    """As _classes with d' = 3, but a fraction of the healthy runs lies in a tail toward f1
    (l_1 ~ N(4.5, 0.3)) that the Gaussian fit of the healthy class does not follow: one such
    run is taken for strong evidence of f1 (lambda_1 about 8, above Wald's A = 5.3)."""
    ev, ident = _classes(rng, n=n, d1=3.0, d2=3.0)
    tail = rng.random(n) < frac
    ev["baseline"][tail, 1] = rng.normal(4.5, 0.3, tail.sum())
    return ev, ident


def test_resampled_thresholds_hold_the_false_verdict_rate_where_walds_do_not():
    """E34: the same Gaussian classes, learnt on one set of runs and measured on another of the
    same truths; Wald's thresholds give healthy sequences false verdicts above alpha + 2 s.e.,
    the thresholds set on the design runs' cross-fitted log ratios do not, and every fault is
    still named."""
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        fit_ev, fit_id = _tailed_classes(rng, 600)
        test_ev, test_id = _tailed_classes(rng, 600)
        for folds, holds in ((0, False), (5, True)):
            d = sq.VerdictDesign.learn(NAMES, fit_ev, fit_id, 5, threshold_folds=folds, seed=1)
            oc = sq.operating_characteristic(d, test_ev, test_id, "sequential", 0.01, 0.01, 1000,
                                             seed=2)
            h = oc["baseline"]
            assert (h["wrong"] <= 0.01 + 2 * h["wrong_se"]) is holds, (seed, folds, h["wrong"])
            for f in ("f1", "f2"):
                assert oc[f]["correct"] >= 0.99 - 2 * math.sqrt(0.99 * 0.01 / 1000)


def test_resampled_thresholds_are_never_laxer_than_walds():
    """E34 only tightens Wald's thresholds (A up, B down); a design without cross-fitted log
    ratios keeps Wald's, and the test says which it runs."""
    rng = np.random.default_rng(9)
    ev, ident = _tailed_classes(rng, 300)
    wald_a, wald_b = sq.wald_thresholds(0.01 / 2, 0.01)
    plain = sq.VerdictDesign.learn(NAMES, ev, ident, 5)
    assert plain.thresholds(0.01, 0.01, 100) == (wald_a, wald_b, "wald")
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, threshold_folds=5, seed=3)
    a, b, how = d.thresholds(0.01, 0.01, 100)
    assert a > wald_a and b <= wald_b and "E34" in how   # this tail raises A
    assert {k: v.shape for k, v in d.cross_fitted.items()} == {k: (300, 2) for k in NAMES}
    s = sq.SequentialTest(d, 0.01, 0.01).state()
    assert s.detail["accept_fault_above"] == a and s.detail["thresholds"] == how
    for folds in (1, 200):   # 1 fold is no cross-fitting; 200 folds leave 1 run a fold
        with pytest.raises(ParameterError, match="threshold_folds"):
            sq.VerdictDesign.learn(NAMES, ev, ident, 5, threshold_folds=folds)


def test_design_files_of_both_versions_load(tmp_path):
    """Version 2 keeps the cross-fitted log ratios (E34's thresholds come back the same);
    a version-1 file (no such ratios) still loads and runs Wald's thresholds; an unknown
    version or malformed ratios are one clear error."""
    import json

    rng = np.random.default_rng(10)
    ev, ident = _tailed_classes(rng, 100)
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, threshold_folds=5, seed=3)
    e = sq.VerdictDesign.load(d.save(tmp_path / "v2.json"))
    assert e.threshold_folds == 5 and e.thresholds(0.01, 0.01, 50) == d.thresholds(0.01, 0.01, 50)
    old = d.to_dict()
    old["version"] = 1
    del old["cross_fitted_log_ratios"], old["threshold_folds"]
    (tmp_path / "v1.json").write_text(json.dumps(old))
    v1 = sq.VerdictDesign.load(tmp_path / "v1.json")
    assert v1.cross_fitted is None and v1.thresholds(0.01, 0.01, 100)[2] == "wald"
    np.testing.assert_allclose(v1.log_ratios(ev["f1"][:3]), d.log_ratios(ev["f1"][:3]))
    (tmp_path / "v9.json").write_text(json.dumps(dict(old, version=9)))
    with pytest.raises(ParameterError, match="version 9; this reads 1, 2"):
        sq.VerdictDesign.load(tmp_path / "v9.json")
    bad = d.to_dict()
    bad["cross_fitted_log_ratios"]["f1"] = [[1.0, 2.0, 3.0]]
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ParameterError, match="cross-fitted log ratios of f1"):
        sq.VerdictDesign.load(tmp_path / "bad.json")


def test_design_keeps_its_samples_per_revolution(tmp_path):
    """The design runs' length in samples (revs_per_run x samples_per_rev) round-trips through
    the file; a file written before it was kept reads as 0 (not kept); a negative one is an
    error."""
    ev, ident = _classes(np.random.default_rng(5))
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, "synthetic", samples_per_rev=128)
    assert d.samples_per_run == 640
    e = sq.VerdictDesign.load(d.save(tmp_path / "d.json"))
    assert e.samples_per_rev == 128 and e.samples_per_run == 640
    old = d.to_dict()
    del old["samples_per_rev"]
    assert sq.VerdictDesign.from_dict(old).samples_per_run is None
    with pytest.raises(ParameterError, match="samples_per_rev -1"):
        sq.VerdictDesign.from_dict({**old, "samples_per_rev": -1})


def test_a_run_counts_only_when_its_evidence_covers_a_design_run():
    """run_coverage (docs/method.md 6.2): all the design run's samples, else not counted; a
    design without its samples per revolution takes the run's own length (used + rejected)."""
    ev, ident = _classes(np.random.default_rng(6))
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, samples_per_rev=128)
    assert sq.run_coverage(d, 640, 0).counted
    partial = sq.run_coverage(d, 512, 128)
    assert not partial.counted and partial.samples_expected == 640
    assert partial.text(0) == "run 0: evidence over 512 of 640 samples: not counted"
    assert not sq.run_coverage(d, 639, 1).counted     # one rejected sample is enough
    assert not sq.run_coverage(d, 512, 0).counted     # samples never stepped: still short
    assert not sq.run_coverage(d, 768, 0).counted     # runs of another length
    blind = sq.VerdictDesign.learn(NAMES, ev, ident, 5)   # samples per revolution not kept
    assert sq.run_coverage(blind, 640, 0).counted and sq.run_coverage(blind, 512, 0).counted
    assert not sq.run_coverage(blind, 512, 128).counted


def test_a_partial_healthy_sum_reads_as_a_fault_under_full_length_classes():
    """Why the rule: l_1 has a negative mean per sample under healthy (f1's likelihood lower
    per sample) and f1 lowers it less; the classes learnt on 640-sample sums; the same healthy
    run summed over its last 512 samples lies on f1's side and the test names f1 on that one
    run, its complete sum is not named."""
    rng = np.random.default_rng(7)
    n, samples = 200, 640
    # mean per-sample l_1, l_2 of each class: f1 lowers l_1's cost by a fifth, f2 raises l_2
    mu = {"baseline": [-1.0, 0.0], "f1": [-0.8, 0.0], "f2": [-1.0, 0.1]}
    ev = {t: np.column_stack([np.zeros(n), m[0] * samples + 10 * rng.normal(size=n),
                              m[1] * samples + 10 * rng.normal(size=n)]) for t, m in mu.items()}
    ident = {t: np.zeros(n, int) for t in ev}
    d = sq.VerdictDesign.learn(NAMES, ev, ident, 5, samples_per_rev=128)
    per_sample = np.array(mu["baseline"]) + 0.3 * rng.normal(size=(samples, 2))
    full = np.concatenate([[0.0], per_sample.sum(axis=0)])
    part = np.concatenate([[0.0], per_sample[128:].sum(axis=0)])
    assert sq.SequentialTest(d).update(part).outcome == "f1"
    assert sq.SequentialTest(d).update(full).outcome in (sq.CONTINUE, sq.HEALTHY)
    assert not sq.run_coverage(d, 512, 128).counted and sq.run_coverage(d, 640, 0).counted
