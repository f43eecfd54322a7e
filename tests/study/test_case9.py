"""Study case 9 (issue 14): its conditions and the runs-to-ideal summary from given cells."""
from hums_mmae.study import calibrated as C9


def _rows(p_fa_by_cond, p_i_by_cond):
    rows = []
    for cond, p_fa in p_fa_by_cond.items():
        rows.append({'sensors': 'hub', 'condition': cond, 'aircraft': 0, 'truth': 'none',
                     'n_runs': 10, 'p_fa': p_fa, 'p_d': None, 'p_i': None})
        for t in C9.TRUTHS[1:]:
            rows.append({'sensors': 'hub', 'condition': cond, 'aircraft': 0, 'truth': t,
                         'n_runs': 10, 'p_fa': None, 'p_d': 1.0, 'p_i': p_i_by_cond[cond]})
    return rows


def test_conditions_cover_the_issue():
    conds = C9.conditions((0, 1), (1, 3, 10, 30))
    labels = [c[0] for c in conds]
    assert labels.count('ideal') == 2 and labels.count('uncalibrated') == 2
    for k in (1, 3, 10, 30):
        assert labels.count(f'K={k}') == 2
    fleet = [c for c in conds if c[0].startswith('fleet')]
    assert {(c[1], c[4][0]) for c in fleet} == {(0, 1), (1, 0)}      # flown on one, made on other
    drift = [c for c in conds if c[0].startswith('drift')]
    assert [c[3] for c in drift] == [C9.DRIFT_CAL_C, C9.DRIFT_FLY_C]
    assert all(c[4][2] == C9.DRIFT_CAL_C for c in drift)            # both calibrated cold
    assert all(c[4] is None for c in conds if c[0] in ('ideal', 'uncalibrated'))


def test_runs_to_ideal_is_the_smallest_k_within_005():
    rows = _rows({'ideal': 0.2, 'uncalibrated': 0.9, 'K=1': 0.6, 'K=3': 0.3, 'K=10': 0.24,
                  'K=30': 0.22},
                 {'ideal': 0.9, 'uncalibrated': 0.3, 'K=1': 0.5, 'K=3': 0.8, 'K=10': 0.88,
                  'K=30': 0.9})
    r = C9.runs_to_ideal(rows, (1, 3, 10, 30))['hub']['0']
    assert r['K'] == 10
    assert abs(r['per_K'][3]['p_fa_excess'] - 0.1) < 1e-12
    # not reachable: K stays None
    rows = _rows({'ideal': 0.2, 'K=30': 0.5}, {'ideal': 0.9, 'K=30': 0.9})
    assert C9.runs_to_ideal(rows, (30,))['hub']['0']['K'] is None


def test_drift_truth_sets_the_damper_temperature():
    fid = C9.fidelity('realistic', C9.DRIFT_FLY_C)
    assert fid['damper_temperature']['offset_c'] == C9.DRIFT_FLY_C
    assert fid['damper_temperature']['temperature_range_c'] == C9.DRIFT_SPREAD_C
    assert 'offset_c' not in C9.fidelity('realistic')['damper_temperature']
