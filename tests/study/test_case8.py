"""Study case 8 (issue 13): its cells, its tables from a partial set of results, its report."""
import pytest

from hums_mmae.study import cases as C
from hums_mmae.study.report import _case8_md
from hums_truth.fidelity import EFFECTS


def _result(truth, p):
    return {'n_runs': 30, 'p_fa': p if truth == 'none' else None,
            'p_d': None if truth == 'none' else p, 'p_i': None if truth == 'none' else p / 2,
            'identified_model': 'baseline', 'timing_s': {'truth': 1.0}}


def test_case8_cells_cover_the_plan():
    specs = C.case8_specs(C.StudySettings(case8_runs=30))
    keys = list(specs)
    assert len(keys) == len(set(keys))
    first = C.case8_specs(C.StudySettings(), [1])
    assert keys[:len(first)] == list(first)  # tier 1 first: a partial run fills it first
    models = {k[2] for k in keys}
    assert models == {'ideal', 'realistic', *EFFECTS}
    assert {k[3] for k in keys if k[2] == 'realistic'} == set(C.CASE8_AIRCRAFT)
    assert {k[3] for k in keys if k[2] != 'realistic'} == {0}
    assert {(k[5], k[6]) for k in keys} == set(C.CASE8_COMPENSATION)
    assert {k[1] for k in keys} == {'tip', 'hub', 'accel'}
    for key, spec in specs.items():
        assert spec.runs == 30 and spec.min_runs == 30 and spec.severities == 'case3'
        assert (spec.sensors, spec.truth_model, spec.aircraft, spec.truth,
                spec.process_noise_scale, spec.measurement_noise_scale) == key[1:]
    assert all(spec.noise is None for spec in specs.values())     # tip at its nominal 1e-3
    for sensors in C.CASE8_SENSORS:
        # every effect alone gets the undamaged truth and every fault
        for effect in EFFECTS:
            assert {k[4] for k in keys if k[2] == effect and k[1] == sensors} == set(C.TRUTHS)
        # every aircraft of the realistic truth, with the faults
        for aircraft in C.CASE8_AIRCRAFT:
            assert {k[4] for k in keys if k[1] == sensors and k[2] == 'realistic'
                    and k[3] == aircraft} == set(C.TRUTHS)
        # the compensation sweep on the realistic and the ideal truth, every true case
        for model in ('ideal', 'realistic'):
            for q, r in C.CASE8_COMPENSATION:
                assert {k[4] for k in keys if k[1:4] == (sensors, model, 0) and k[5:] == (q, r)} \
                    == set(C.TRUTHS)
    assert {q for q, r in C.CASE8_COMPENSATION if r == 1.0} == {1.0, 2.0, 3.0, 5.0}
    assert {r for q, r in C.CASE8_COMPENSATION if q == 1.0} == {1.0, 2.0, 3.0, 5.0}


def test_case8_tiers_select_a_part():
    s = C.StudySettings(case8_runs=30)
    part = C.case8_specs(s, (2, 4))
    assert set(part) == set(C.case8_specs(s, [2])) | set(C.case8_specs(s, [4]))
    assert {k[4] for k in part} == {'none'}
    with pytest.raises(ValueError, match='tier'):
        C.case8_specs(s, [9])


def test_case8_runs_per_cell_is_a_parameter():
    assert {s.runs for s in C.case8_specs(C.StudySettings()).values()} == {150}
    assert {s.runs for s in C.case8_specs(C.StudySettings(runs=150, case8_runs=12)).values()} == {12}
    head = C.headline_realistic_specs(C.StudySettings(case8_runs=30), 'hub')
    assert set(head) <= set(C.case8_specs(C.StudySettings(case8_runs=30)))   # no extra cells
    assert {s.truth_model for s in head.values()} == {'realistic'}
    crack = C.case5_specs(C.StudySettings(case8_runs=30), realistic=True)
    assert {(s.truth_model, s.runs, s.blade) for s in crack.values()} == {('sensors', 30, 'elastic')}
    assert [k[1] for k in crack] == [k[1] for k in C.case5_specs(C.StudySettings())]


def test_case8_summary_lists_what_is_missing():
    s = C.StudySettings(case8_runs=30)
    keys = list(C.case8_specs(s))
    have = {k: _result(k[4], 0.5) for k in keys[:10]}      # tier 1: the ideal truth, tip and hub
    c8 = C.case8_summary(have, s)
    assert len(c8['missing']) == len(keys) - 10
    assert [tuple(k) for k in c8['missing']] == keys[10:]
    assert list(c8['sensors']) == ['tip', 'hub']
    hub = c8['sensors']['hub']
    assert list(hub) == ['ideal | aircraft 0 | Q x1 | R x1']
    assert set(hub['ideal | aircraft 0 | Q x1 | R x1']['cells']) == set(C.TRUTHS)
    text = '\n'.join(_case8_md(c8))
    assert '| ideal | 0 | x1 | x1 | - | 30 | 0.50 | 0.50 / 0.25 |' in text
    assert f'Cells not run ({len(keys) - 10})' in text


def _cell(names, counts, p_fa=None, p_d=None, p_i=None):
    return {'names': names, 'identified_counts': counts, 'n_runs': sum(counts), 'p_fa': p_fa,
            'p_d': p_d, 'p_i': p_i, 'mean_q': [0.2] * len(names)}


def test_headline_tables_carry_an_ideal_and_a_realistic_column():
    from hums_mmae.study.report import _headline_md
    names = ['baseline', 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture']
    results = {}
    for i, truth in enumerate(C.TRUTHS):
        counts = [0] * 5
        counts[i] = 150
        results[('case3', 'hub', truth, 0.0, 1.0)] = _cell(names, counts, *(
            (0.0, None, None) if truth == 'none' else (None, 1.0, 1.0)))
    # the realistic truth: only the undamaged cell run so far, 27 of 30 false alarms
    results[C.case8_key('hub', 'realistic', C.HEADLINE_AIRCRAFT, 'none')] = \
        _cell(names, [3, 20, 7, 0, 0], p_fa=0.9)
    head = C.headline_table(results, 'case3', 'hub')
    assert head['realistic']['pitch_link'] is None
    text = '\n'.join(_headline_md(head['ideal'], {'aircraft': head['aircraft'],
                                                  'rows': head['realistic']}))
    assert 'ideal truth (matched model): p_FA' in text
    assert f'realistic truth (aircraft {C.HEADLINE_AIRCRAFT}): p_FA' in text
    assert '| none | 150 | 0.00 ± 0.00 | - | - | 150/0/0/0/0 | 30 | 0.90 ± 0.05 | - | - | 3/20/7/0/0 |' \
        in text
    assert '| pitch_link | 150 | - | 1.00 ± 0.00 | 1.00 ± 0.00 | 0/150/0/0/0 | not run |' in text


def test_crack_table_realistic_column_says_what_it_is():
    from hums_mmae.study.report import _crack_md
    row = {'runs': 30, 'identified': 'baseline', 'identified_probability': 0.8, 'p_fa': 0.2,
           'p_d': None, 'p_i': None}
    text = '\n'.join(_crack_md({'none': row, '0.3': dict(row, p_fa=None, p_d=0.5, p_i=0.3)},
                               {'truth_model': 'sensors', 'aircraft': 0, 'rows': {'none': row}}))
    assert '`sensors`' in text and 'not modelled on the elastic blade' in text
    assert '| none | 30 | baseline | 0.80 | 0.20 ± 0.07 | - | - | 30 | baseline |' in text
    assert '| 0.3 | 30 | baseline | 0.80 | - | 0.50 ± 0.09 | 0.30 ± 0.08 | not run |' in text


def test_verdicts_name_the_effects_that_break_a_sensor_set():
    from hums_mmae.study.report import _case8_verdicts
    s = C.StudySettings(case8_runs=30)
    have = {C.case8_key('hub', m, 0, 'none'): _result('none', p)
            for m, p in (('ideal', 0.2), ('turbulence', 0.9), ('sensors', 0.3))}
    c8 = C.case8_summary(have, s)
    text = '\n'.join(_case8_verdicts(c8))
    assert '**hub** (ideal p_FA 0.20): broken by turbulence (p_FA 0.90)' in text
    assert 'Within two standard errors of the ideal: sensors (p_FA 0.30)' in text
    assert 'Faults masked (p_D below the ideal\'s by more than two standard errors): none.' in text


def test_verdicts_name_the_faults_an_effect_masks():
    """An effect can leave p_FA alone and hide a fault (the faulty rotor looks healthy): the
    tolerances of the pitch links, the size of the case-3 pitch-link fault."""
    from hums_mmae.study.report import _case8_verdicts
    s = C.StudySettings(case8_runs=30)
    have = {C.case8_key('hub', m, 0, t): _result(t, p) for m, t, p in (
        ('ideal', 'none', 0.2), ('ideal', 'pitch_link', 1.0), ('ideal', 'lag_damper', 0.9),
        ('tolerances', 'none', 0.1), ('tolerances', 'pitch_link', 0.1),
        ('tolerances', 'lag_damper', 0.85))}
    text = '\n'.join(_case8_verdicts(C.case8_summary(have, s)))
    assert 'Within two standard errors of the ideal: tolerances (p_FA 0.10)' in text
    assert "than two standard errors): tolerances: pitch_link 1.00 -> 0.10." in text


def test_bad_truth_input_is_one_line_naming_it(capsys):
    from hums_mmae.cli import main
    cases = [(['study', 'cell', '--sensors', 'hub', '--hypotheses', 'case3', '--truth', 'gusts',
               '--runs', '2'], 'gusts'),
             (['study', 'cell', '--blade', 'elastic', '--sensors', 'hub', '--truth', 'tolerances',
               '--runs', '2'], 'tolerances'),
             (['study', 'realistic', '--case8-runs', '0', '--scheduler', 'local'], '--case8-runs'),
             (['study', 'realistic', '--case8-tiers', '1,9', '--scheduler', 'local'], '--case8-tiers'),
             (['study', 'realistic', '--case8-tiers', 'one', '--scheduler', 'local'], '--case8-tiers')]
    for argv, name in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert name in err and len(err.strip().splitlines()) == 1, err
