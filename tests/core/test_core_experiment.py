"""E12/E13 binomial tails, DOC curve, design of the N-run experiment, the CLI report."""

import json
from fractions import Fraction
from math import comb

import numpy as np
import pytest

from hums_mmae.core.errors import ParameterError
from hums_mmae.core.experiment import design, doc_curve, experiment_report, p_tail


def _brute_tail(n_total, n_threshold, p):
    p = Fraction(p)
    return float(sum(comb(n_total, i) * p**i * (1 - p) ** (n_total - i)
                     for i in range(max(n_threshold, 0), n_total + 1)))


@pytest.mark.parametrize("n_total", [1, 2, 7, 20])
@pytest.mark.parametrize("p", [0.0, 0.05, 0.3, 0.5, 0.97, 1.0])
def test_tails_match_brute_force_sums(n_total, p):
    for n_threshold in range(-1, n_total + 3):
        assert p_tail(n_total, n_threshold, p) == pytest.approx(_brute_tail(n_total, n_threshold, p),
                                                                rel=1e-12, abs=1e-300)


def test_tails_are_accurate_for_tiny_probabilities():
    exact = _brute_tail(200, 60, 1e-3)  # about 1e-100: 1 - cdf would give 0
    assert 0 < exact < 1e-90
    assert p_tail(200, 60, 1e-3) == pytest.approx(exact, rel=1e-10)


def test_tails_are_scipy_binomial_survival_bit_for_bit():
    from scipy import stats

    n_total = np.arange(0, 501)[:, None]
    n_threshold = np.arange(-1, 503)[None, :]
    for p in (0.0, 1e-9, 1e-3, 0.05, 0.5, 0.9, 0.999, 1.0):
        assert np.array_equal(p_tail(n_total, n_threshold, p),
                              stats.binom.sf(n_threshold - 1, n_total, p)), p
    assert isinstance(p_tail(5, 2, 0.1), float) and p_tail([3, 4], 2, [0.1, 0.2]).shape == (2,)


def test_doc_curve_is_monotone_with_trivial_endpoints():
    curve = doc_curve(10, 0.1, 0.7)
    assert curve.n_threshold.tolist() == list(range(12))
    assert curve.p_fa[0] == curve.p_d[0] == 1.0 and curve.p_fa[-1] == curve.p_d[-1] == 0.0
    assert np.all(np.diff(curve.p_fa) <= 0) and np.all(np.diff(curve.p_d) <= 0)
    assert np.all(curve.p_d >= curve.p_fa)


def _feasible(n_total, p_fa, p_d, target_pfa, target_pd):
    return any(_brute_tail(n_total, k, p_fa) <= target_pfa and _brute_tail(n_total, k, p_d) >= target_pd
               for k in range(n_total + 2))


@pytest.mark.parametrize("p_fa, p_d", [(0.1, 0.8), (0.2, 0.6), (0.05, 0.5), (0.01, 0.3)])
def test_design_finds_the_smallest_n(p_fa, p_d):
    result = design(p_fa, p_d, 0.05, 0.95)
    assert result.achievable
    assert result.P_FA <= 0.05 and result.P_D >= 0.95
    assert result.P_FA == pytest.approx(_brute_tail(result.n_total, result.n_threshold, p_fa), rel=1e-10)
    assert result.P_D == pytest.approx(_brute_tail(result.n_total, result.n_threshold, p_d), rel=1e-10)
    assert _feasible(result.n_total, p_fa, p_d, 0.05, 0.95)
    assert not _feasible(result.n_total - 1, p_fa, p_d, 0.05, 0.95)  # N - 1 fails


def test_design_known_case_and_not_achievable():
    result = design(0.1, 0.8)
    assert (result.n_total, result.n_threshold) == (6, 3)
    hopeless = design(0.3, 0.35, n_max=50)
    assert not hopeless.achievable and hopeless.n_total is None
    assert "not achievable within N <= 50" in hopeless.message


@pytest.mark.parametrize("kwargs", [
    {"p_fa": -0.1, "p_d": 0.5}, {"p_fa": 0.1, "p_d": 1.5}, {"p_fa": np.nan, "p_d": 0.5},
    {"p_fa": 0.5, "p_d": 0.5}, {"p_fa": 0.6, "p_d": 0.4}, {"p_fa": 0.1, "p_d": 0.8, "n_max": 0},
    {"p_fa": 0.1, "p_d": 0.8, "target_pfa": 1.0}, {"p_fa": 0.1, "p_d": 0.8, "target_pd": 0.0},
])
def test_design_input_errors(kwargs):
    with pytest.raises(ParameterError):
        design(**kwargs)


def test_experiment_report_is_json_ready():
    report = experiment_report(0.1, 0.8, 0.05, 0.95, 500)
    decoded = json.loads(json.dumps(report))
    assert (decoded["N"], decoded["n_D"]) == (6, 3) and decoded["achievable"]
    assert decoded["P_FA"] == pytest.approx(0.01585) and decoded["P_D"] == pytest.approx(0.98304)
    assert len(decoded["doc"]["n_D"]) == 8
    none = json.loads(json.dumps(experiment_report(0.3, 0.35, n_max=20)))
    assert none["N"] is None and none["achievable"] is False
