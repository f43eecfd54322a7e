"""hums study sequential (study/sequential.py, docs/method.md 6.3) on a tiny ideal case: every
truth class's runs with their evidence (E19), the design learnt on one half and the OC / ASN of
the three modes measured on sequences from the other, held-out half; the design learnt on all
runs is written as a verdict design the ground station reads."""

import numpy as np
import pytest

from hums_mmae.core.sequential import MODES, VerdictDesign
from hums_mmae.study import sequential as study


def test_split_halves_are_disjoint_and_seeded():
    a, b = study.split(10, 3)
    assert len(a) == len(b) == 5 and not set(a) & set(b)
    np.testing.assert_array_equal(study.split(10, 3)[0], a)


def test_threshold_folds_fit_the_runs():
    """E34's folds: at most the asked number, each of >= 2 runs, else Wald's (0); 1 fold is
    no cross-fitting and refused."""
    assert study.usable_folds(100, 5) == 5 and study.usable_folds(6, 5) == 3
    assert study.usable_folds(3, 5) == 0 and study.usable_folds(100, 0) == 0
    with pytest.raises(ValueError, match="threshold folds 1"):
        study.usable_folds(100, 1)


def test_tiny_ideal_study(tmp_path):
    res = study.run_study(('ideal',), runs=8, sequences=20, seed=5, splits=2,
                          design_out={'ideal': tmp_path / 'design.json'}, log=lambda *a: None)
    r = res['ideal']
    assert set(r['modes']) == set(MODES)
    names = r['design']['names']
    for mode in MODES:
        assert set(r['modes'][mode]) == set(names)
        for x in r['modes'][mode].values():
            assert x['sequences'] == 20 and x['pool_runs'] == 4 and x['asn'] >= 1
            assert 0 <= x['correct'] <= 1 and x['correct'] + x['wrong'] + x['undecided'] <= 1 + 1e-12
    # the fit used the first half only; the written design all runs
    assert all(c['n_runs'] == 4 for c in r['design']['classes'].values())
    d = VerdictDesign.load(tmp_path / 'design.json')
    assert all(c.n_runs == 8 for c in d.classes.values()) and d.revs_per_run == 5
    assert r['single_run']['moisture']['p_identify_true'] == 1.0
    assert "\n".join(study.summary_lines(res)).count("| moisture |") == 4
    # the spread over 2 splits (seeds 5, 6): the first is the split above
    spread = r['split_spread']['classes']
    assert set(spread) == set(names) and all(x['splits'] == 2 for x in spread.values())
    for truth, x in r['modes']['sequential'].items():
        assert x['wrong'] <= spread[truth]['wrong_max']
        assert spread[truth]['asn_min'] <= x['asn'] <= spread[truth]['asn_max']
    assert "over 2 splits" in "\n".join(study.summary_lines(res))
