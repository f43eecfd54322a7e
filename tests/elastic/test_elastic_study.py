"""Study case 5 functions: Monte-Carlo cells, the crack table, signatures, model check, errors."""
import json

import pytest

from hums_mmae.study.elastic import (
    ElasticBankSetup,
    elastic_crack_table,
    elastic_model_check,
    elastic_study_cell,
    format_crack_table,
    nearest_hypothesis,
    parse_crack,
    write_elastic_signatures,
)
from hums_truth.elastic.params import CrackLocationError, StiffnessReductionError


@pytest.fixture(scope='module')
def setup():
    return ElasticBankSetup()


def check_cell(cell, runs):
    assert cell['n_runs'] == runs
    assert sum(cell['counts'].values()) == runs
    assert sum(cell['identified_counts']) == runs
    assert sum(cell['mean_fitness'].values()) == pytest.approx(1.0, abs=1e-9)   # q sums to one
    assert cell['names'] == ['undamaged', 'crack_0.15', 'crack_0.35', 'crack_0.55', 'crack_0.75']
    assert cell['identified_probability'] == max(cell['counts'].values()) / runs


def test_root_crack_is_localised(setup):
    """A crack at the modelled location 0.15 (near the root, where the signature is largest)
    is identified as crack_0.15 in most runs."""
    cell = elastic_study_cell(0.15, runs=20, seed=0, setup=setup)
    check_cell(cell, 20)
    assert cell['correct_hypothesis'] == 'crack_0.15'
    assert cell['identified_model'] == 'crack_0.15'
    assert cell["p_i"] > 0.5 and cell["p_d"] >= 0.8          # 150 runs: p_I 0.65, p_D 0.96
    assert cell['mean_fitness']['crack_0.15'] == max(cell['mean_fitness'].values())
    assert cell['p_fa'] is None


def test_undamaged_truth_beats_chance(setup):
    cell = elastic_study_cell('none', runs=20, seed=1, setup=setup)
    check_cell(cell, 20)
    assert cell['true_location'] is None and cell['correct_hypothesis'] == 'undamaged'
    assert cell['counts']['undamaged'] > 1.5 * 20 / 5      # chance: 1/J; 150 runs: 0.51
    assert cell['p_fa'] == pytest.approx(1 - cell['counts']['undamaged'] / 20)


def test_cells_are_reproducible_and_seeded(setup):
    a = elastic_study_cell(0.3, runs=6, seed=5, setup=setup, batch=3, min_runs=6)
    b = elastic_study_cell(0.3, runs=6, seed=5, setup=setup, batch=3, min_runs=6)
    assert a['identified_counts'] == b['identified_counts'] and a['mean_q'] == b['mean_q']
    assert a['seeds'] == b['seeds'] and len(a['seeds']) == 2
    assert a['correct_hypothesis'] == 'crack_0.35'


def test_crack_table_structure(setup):
    table = elastic_crack_table(runs=4, seed=0, locations=[0.9], setup=setup, min_runs=4)
    assert [row['true'] for row in table['rows']] == ['none', '0.9']
    assert table['rows'][1]['correct'] == 'crack_0.75'
    assert set(table['cells']) == {'none', '0.9'}
    text = format_crack_table(table)
    assert '0.75' in text.splitlines()[0] and len(text.splitlines()) == 3
    json.dumps(table, default=float)


def test_nearest_hypothesis_and_parsing():
    filters = (0.15, 0.35, 0.55, 0.75)
    expected = {0.1: 1, 0.2: 1, 0.3: 2, 0.4: 2, 0.5: 3, 0.6: 3, 0.7: 4, 0.8: 4, 0.9: 4}
    assert {x: nearest_hypothesis(x, filters) for x in expected} == expected
    assert nearest_hypothesis(None, filters) == 0
    assert parse_crack('none') is None and parse_crack(None) is None and parse_crack('0.3') == 0.3
    for bad in ('abc', 1.5, 0.0, -0.2, '1'):
        with pytest.raises(CrackLocationError, match='crack'):
            parse_crack(bad)


def test_bad_input_names_the_parameter(setup):
    with pytest.raises(CrackLocationError, match='crack'):
        elastic_study_cell(1.3, runs=2, setup=setup)
    with pytest.raises(StiffnessReductionError, match='reduction'):
        elastic_study_cell(0.3, runs=2, reduction=1.2, setup=setup)
    with pytest.raises(StiffnessReductionError, match='reduction'):
        elastic_study_cell(None, runs=2, reduction=0.0, setup=setup)


def test_signatures(tmp_path):
    report = write_elastic_signatures(tmp_path)
    for key in ('figure', 'figure_harmonics'):
        assert (tmp_path / report[key].split('/')[-1]).stat().st_size > 20000
    data = json.loads((tmp_path / 'signatures_elastic_hub.json').read_text())
    rms = [data['rms_difference'][f'{x:g}'] for x in data['locations']]
    assert data['locations'] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    assert all(a > b for a, b in zip(rms, rms[1:]))          # weaker from root to tip
    assert rms[0] > 8 * rms[-1]
    for x in data['locations']:                               # the 1/rev vertical force leads
        fz = data['harmonics'][f'{x:g}']['hub_fz']
        assert fz[1] == max(fz)


def test_model_check_quick():
    res = elastic_model_check(quick=True)
    assert res['passed'], res['failures']
    assert res['floquet']['filter_max_multiplier'] < 1.0
    assert res['modal_truncation']['signature_error_relative'] < 0.1
    json.dumps(res, default=float)


def test_cli_elastic_cell_reads_params(tmp_path, capsys):
    """Issue 15: `hums study cell --blade elastic --params FILE` uses FILE (an edited copy of
    data/elastic.yaml): a file that is not one is refused with exit 2 and a one-line error naming
    it, never silently replaced by the packaged parameters."""
    from hums_mmae.cli import main
    bad = tmp_path / 'not_elastic.yaml'
    bad.write_text('rotor: {}\n')
    code = main(['study', 'cell', '--blade', 'elastic', '--sensors', 'hub', '--crack', '0.3',
                 '--runs', '2', '--params', str(bad)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith('hums: error:') and 'not_elastic.yaml' in err and err.count('\n') == 1
