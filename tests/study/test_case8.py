"""Study case 8 (issue 13): its cells, its tables from a partial set of results, its report."""
from hums_mmae.study import cases as C
from hums_mmae.study.report import _case8_md
from hums_truth.fidelity import EFFECTS


def _result(truth, p):
    return {'n_runs': 30, 'p_fa': p if truth == 'none' else None,
            'p_d': None if truth == 'none' else p, 'p_i': None if truth == 'none' else p / 2,
            'identified_model': 'baseline', 'timing_s': {'truth': 1.0}}


def test_case8_cells_cover_the_plan():
    specs = C.case8_specs(C.StudySettings())
    keys = list(specs)
    assert len(keys) == len(set(keys))
    first = C.case8_specs(C.StudySettings(), [1])
    assert keys[:len(first)] == list(first)  # tier 1 first: a partial run fills it first
    models = {k[2] for k in keys}
    assert models == {'ideal', 'realistic', *EFFECTS}
    assert {k[3] for k in keys if k[2] == 'realistic'} == set(C.CASE8_AIRCRAFT)
    assert {k[3] for k in keys if k[2] != 'realistic'} == {0}
    assert {(k[5], k[6]) for k in keys} == set(C.CASE8_COMPENSATION)
    for key, spec in specs.items():
        assert spec.runs == C.CASE8_RUNS and spec.severities == 'case3'
        assert (spec.sensors, spec.truth_model, spec.aircraft, spec.truth,
                spec.process_noise_scale, spec.measurement_noise_scale) == key[1:]
    # every effect alone gets the undamaged truth and every fault
    for effect in EFFECTS:
        assert {k[4] for k in keys if k[2] == effect} == set(C.TRUTHS)


def test_case8_summary_lists_what_is_missing():
    s = C.StudySettings()
    keys = list(C.case8_specs(s))
    have = {k: _result(k[4], 0.5) for k in keys[:7]}
    c8 = C.case8_summary(have, s)
    assert len(c8['missing']) == len(keys) - 7
    assert [tuple(k) for k in c8['missing']] == keys[7:]
    hub = c8['sensors']['hub']
    assert list(hub) == ['ideal | aircraft 0 | Q x1 | R x1']
    assert set(hub['ideal | aircraft 0 | Q x1 | R x1']['cells']) == set(C.TRUTHS)
    text = '\n'.join(_case8_md(c8))
    assert '| ideal | 0 | x1 | x1 | - | 30 | 0.50 | 0.50 / 0.25 |' in text
    assert f'Cells not run ({len(keys) - 7})' in text
