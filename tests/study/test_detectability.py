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
                                         (['--noise', '-1'], '--noise'),
                                         (['--runs', '-1'], '--runs'),
                                         (['--budget-s=-5'], '--budget-s'),
                                         (['--map-sensors', 'accel'], '--map-sensors'),
                                         (['--map-depths', '0.9'], '--map-depths'),
                                         (['--map-locations', '1.2'], '--map-locations')])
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


# ------------------------------------------------------------------ the bank's Monte-Carlo map
from hums_mmae.study.detectability import monte_carlo_map, smallest_passing  # noqa: E402


def test_smallest_passing_bisects_the_ladder():
    """The first passing value of a monotone criterion, in about log2(n) + 1 evaluations."""
    ladder = [0.1, 0.2, 0.3, 0.4, 0.5]
    for threshold in (0.05, 0.1, 0.25, 0.4, 0.5, 0.9):
        asked = []

        def passes(a, threshold=threshold):
            asked.append(a)
            return a >= threshold
        expected = next((a for a in ladder if a >= threshold), None)
        assert smallest_passing(ladder, passes) == expected
        assert len(asked) <= 3 and len(set(asked)) == len(asked)


MAP_SETTINGS = {'locations': (0.3,), 'depth_ratios': (0.3,), 'runs': 20, 'draws': 4000}


@pytest.fixture(scope='module')
def maps():
    """The map at one location and one level (a/h 0.3, whose trims the full map shares), hub loads
    at the nominal 1 kN and at 250 N (the two share their trims and linear models)."""
    nominal = monte_carlo_map(('hub',), **MAP_SETTINGS)
    quiet = monte_carlo_map(('hub',), noise={'hub': 250.0}, **MAP_SETTINGS)
    return nominal, quiet


def _size(value, ladder):
    return ladder[-1] + 1.0 if value is None else value   # none of the ladder: beyond it


def test_lower_noise_needs_a_smaller_crack(maps):
    """4x less sensor noise: the smallest crack localised and detected is no larger, for the bank
    and for the bound, and the bound's is strictly smaller in localisation (its deflection is 4x)."""
    nominal, quiet = maps
    ladder = nominal['depth_ratios']
    a = nominal['sensors']['hub']['smallest_depth_ratio']['0.3']
    b = quiet['sensors']['hub']['smallest_depth_ratio']['0.3']
    for source in ('bank', 'bound'):
        for criterion in ('localised', 'detected'):
            assert _size(b[source][criterion], ladder) <= _size(a[source][criterion], ladder), \
                (source, criterion, a, b)
    assert _size(b['bound']['localised'], ladder) < _size(a['bound']['localised'], ladder)
    for depth, cell in b['cells'].items():     # the same crack, 4x less noise: a larger deflection
        if depth in a['cells']:
            assert cell['bound']['deflection'] == pytest.approx(4 * a['cells'][depth]['bound']['deflection'],
                                                                rel=1e-6)
            assert cell['p_i'] >= a['cells'][depth]['p_i'] - 0.25


def test_bound_is_never_worse_than_the_bank_in_detection(maps):
    """Neyman-Pearson: no test detects more often than the matched filter at the same false-alarm
    rate; the bank's p_D <= Phi(d - z(1 - its own p_FA)) (+ 3 binomial standard errors)."""
    from scipy.stats import norm
    for result in maps:
        for row in result['sensors']['hub']['smallest_depth_ratio'].values():
            for cell in row['cells'].values():
                n = cell['n_runs']
                p_fa = min(max(cell['p_fa_undamaged'], 0.5 / n), 1 - 0.5 / n)
                bound = norm.cdf(cell['bound']['deflection'] - norm.ppf(1 - p_fa))
                se = np.sqrt(max(bound * (1 - bound), 0.25 / n) / n)
                assert cell['p_d'] <= bound + 3 * se, (cell, bound)
    json.dumps(maps[0])
