"""The crack detectability map's information bound (issue 15 item 5): the ideal matched-filter
classifier and `hums study detectability`."""
import json

import numpy as np
import pytest

from hums_mmae.cli import main
from hums_mmae.study.detectability import detectability_bound, ideal_classifier


def test_ideal_classifier_matches_the_gaussian_error_probability():
    """Two hypotheses at whitened distance d: the ML choice errs with probability Phi(-d/2)."""
    from scipy.stats import norm
    rng = np.random.default_rng(1)
    for d in (0.5, 2.0, 4.0):
        bank = np.zeros((2, 50))
        bank[1, 0] = d
        shares = ideal_classifier(bank, bank[1], 40000, rng)
        assert shares[1] == pytest.approx(norm.cdf(d / 2), abs=0.01)
    # three equidistant hypotheses, the true one in the middle of two others: it wins less
    bank = np.zeros((3, 20))
    bank[1, 0], bank[2, 0] = 2.0, 4.0
    middle = ideal_classifier(bank, bank[1], 40000, rng)[1]
    assert middle == pytest.approx(norm.cdf(1.0) - norm.cdf(-1.0), abs=0.01)


@pytest.mark.parametrize('argv, flag', [(['--depths', '0.2,x'], '--depths'),
                                         (['--depths', '0.8'], 'depth ratio'),
                                         (['--locations', '1.3'], 'crack location'),
                                         (['--noise', '-1'], '--noise')])
def test_bad_input_is_one_line_exit_2(capsys, argv, flag):
    assert main(['study', 'detectability', *argv]) == 2
    err = capsys.readouterr().err
    assert flag in err and err.count('\n') == 1


def test_detection_bound_grows_with_the_crack_and_falls_with_the_noise():
    """A deeper crack is detected more often; with 10x less noise the deflection is 10x larger."""
    out = detectability_bound(depth_ratios=(0.2, 0.4), locations=(0.1,), draws=2000)
    cells = {c['depth_ratio']: c for c in out['cells']}
    assert cells[0.4]['deflection'] > 2 * cells[0.2]['deflection']
    assert cells[0.4]['p_detect'] >= cells[0.2]['p_detect']
    assert 0 < cells[0.2]['expected_llr']['undamaged'] == pytest.approx(
        0.5 * cells[0.2]['deflection'] ** 2, rel=1e-9)
    quiet = detectability_bound(depth_ratios=(0.2,), locations=(0.1,), draws=2000, hub_noise=100.0)
    assert quiet['cells'][0]['deflection'] == pytest.approx(10 * cells[0.2]['deflection'], rel=1e-6)
    assert quiet['cells'][0]['p_identify'] >= cells[0.2]['p_identify']
    json.dumps(out)   # the CLI's --json
