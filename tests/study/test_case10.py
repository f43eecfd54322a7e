"""Study case 10 (`hums study disturbance`, study/disturbance.py): the grid's cells, their keys,
and a tiny run's table (its structure and that every entry is a finite probability; not its
values). Seeds: the case's own aircraft (case_names.CASE10_AIRCRAFT)."""
import dataclasses
import json
import math

import pytest

from hums_mmae.cli import build_parser
from hums_mmae.study import disturbance
from hums_mmae.study.case_names import CASE10_AIRCRAFT
from hums_mmae.study.cells import CellSpec, setup_key


def test_the_disturbance_aware_bank_is_made_in_one_place():
    spec = disturbance.column_spec('disturbance_aware', 'hub', 'calm', 5, 71, 'none', 2)
    standard = CellSpec(**{**spec.as_dict(), 'bank': 'standard'})
    assert spec.bank_setup() == disturbance.disturbance_aware_setup(standard.bank_setup())
    assert spec.bank_setup().known_inputs == 'rotor_speed'
    assert spec.bank_setup().gust_model == 'dryden'
    assert standard.bank_setup().known_inputs == 'none'
    # the variant with the warm start (E30) and the evidence decision (E31): the same bank and
    # those options; the options at their defaults leave a set-up's key as it was (cached cells)
    e31 = disturbance.column_spec('disturbance_aware_e31', 'hub', 'calm', 5, 71, 'none', 2)
    setup = e31.bank_setup()
    assert (setup.warm_start_revs, setup.decision, setup.design_p_fa) == (20, 'evidence', 0.05)
    assert dataclasses.replace(setup, warm_start_revs=0, decision='argmax') == spec.bank_setup()
    assert 'warm_start_revs' not in setup_key(spec.bank_setup())
    assert setup_key(setup)['warm_start_revs'] == 20 and e31.key != spec.key


def test_the_e37_column_is_the_e31_bank_deciding_on_its_innovations():
    e31 = disturbance.column_spec('disturbance_aware_e31', 'accel', 'calm', 50, 71, 'none', 2)
    e37 = disturbance.column_spec('disturbance_aware_e37', 'accel', 'calm', 50, 71, 'none', 2)
    assert e37.bank_setup() == dataclasses.replace(e31.bank_setup(), decision='innovation_tsa')
    assert e37.truth_seed == e31.truth_seed and e37.key != e31.key
    assert 'disturbance_aware_e37' in disturbance.Grid().columns        # a default column
    assert 'disturbance_aware_e31' not in disturbance.Grid().columns    # asked for by name
    assert set(disturbance.DEFAULT_COLUMNS) < set(disturbance.COLUMNS)
    with pytest.raises(ValueError, match='calibration_runs >= 19'):
        disturbance.Grid(columns=('disturbance_aware_e37',), calibration_runs=5)


def test_the_tacho_aware_e37_column_is_the_e37_bank_without_gust_states():
    e37 = disturbance.column_spec('disturbance_aware_e37', 'accel', 'light_100ft', 50, 71, 'none', 2)
    tacho = disturbance.column_spec('tacho_aware_e37', 'accel', 'light_100ft', 50, 71, 'none', 2)
    assert tacho.bank_setup() == dataclasses.replace(e37.bank_setup(), gust_model='none')
    assert tacho.bank_setup().known_inputs == 'rotor_speed'   # the tacho's speed stays an input
    assert tacho.truth_seed == e37.truth_seed and tacho.key != e37.key
    assert 'tacho_aware_e37' in disturbance.Grid().columns         # a default column
    with pytest.raises(ValueError, match='tacho_aware_e37: its threshold needs calibration_runs'):
        disturbance.Grid(columns=('tacho_aware_e37',), calibration_runs=5)
    with pytest.raises(ValueError, match='its threshold needs calibration_runs >= 19'):
        disturbance.Grid(calibration_runs=5)         # the default columns: E37's among them


def test_columns_fly_the_same_truth_runs_and_have_their_own_cells():
    args = ('hub', 'light_100ft', 50, 72, 'moisture', 60)
    specs = {c: disturbance.column_spec(c, *args) for c in disturbance.COLUMNS}
    realistic = [specs[c] for c in disturbance.COLUMNS if c != 'ideal']
    assert len({s.truth_seed for s in realistic}) == 1          # common random numbers
    assert len({s.key for s in specs.values()}) == len(specs)
    assert specs['ideal'].truth_model == 'ideal' and specs['ideal'].calibration_runs == 0
    assert all(s.revs == 50 and s.min_runs == s.runs == 60 for s in specs.values())


def test_the_grid_lists_every_cell_once():
    grid = disturbance.Grid(sensors=('hub',), environments=('calm', 'light_1000ft'), revs=(5,),
                            aircraft=(71, 72), runs=3)
    specs = disturbance.grid_specs(grid)
    # per aircraft and truth: one ideal cell, the realistic columns per environment
    realistic = len(grid.columns) - 1
    assert len(specs) == 2 * len(disturbance.TRUTHS) * (1 + realistic * 2)
    assert len({s.key for s in specs.values()}) == len(specs)
    with pytest.raises(ValueError, match='environments'):
        disturbance.Grid(environments=('windy',))
    with pytest.raises(ValueError, match='revs'):
        disturbance.Grid(revs=(0,))


def test_the_cli_parses_the_subset_options():
    args = build_parser().parse_args(['study', 'disturbance', '--sensors', 'hub', '--revs', '5,50',
                                      '--aircraft', '71', '--runs', '2', '--scheduler', 'local'])
    assert (args.sensors, args.revs, args.aircraft, args.runs) == ('hub', '5,50', '71', 2)
    default = build_parser().parse_args(['study', 'disturbance'])
    assert default.aircraft == ','.join(map(str, CASE10_AIRCRAFT))
    assert default.columns == ','.join(disturbance.DEFAULT_COLUMNS)
    # one K for the parser and the study (case_names), E37's threshold at K = 100 (E48)
    assert default.calibration_runs == disturbance.Grid().calibration_runs == 100


def test_a_tiny_case_10_gives_a_table_of_finite_probabilities(tmp_path, monkeypatch):
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'cells'))
    # the columns whose calibration K = 5 allows (E37's need 19: their cell is the next test's)
    columns = ('ideal', 'calibrated', 'disturbance_aware', 'disturbance_aware_e31', 'classical')
    grid = disturbance.Grid(sensors=('hub',), environments=('calm',), revs=(5,),
                            aircraft=(CASE10_AIRCRAFT[0],), runs=2, calibration_runs=5,
                            columns=columns)
    summary = disturbance.disturbance_study(tmp_path / 'out', grid, scheduler='local',
                                            log=lambda *a: None)
    table = dict(summary['table']['hub']['calm']['5'])
    bound = table.pop(disturbance.BOUND_COLUMN[0])
    assert set(table) == set(columns)
    # the separability bound: from the classical cell's d' of every fault, p_FA >= max Phi(-d'/2)
    from scipy.stats import norm
    d_prime = {f: bound[f"d' {f}"]['mean'] for f in disturbance.FAULTS}
    assert all(d > 0 for d in d_prime.values())
    assert bound['p_fa']['mean'] == pytest.approx(max(norm.cdf(-d / 2) for d in d_prime.values()))
    assert bound['p_i pitch_link']['mean'] == pytest.approx(norm.cdf(d_prime['pitch_link'] / 2))
    assert 'smallest p_d' not in bound   # not a rate of the bound: '-' in case10.md
    for column, metrics in table.items():
        # the classical cells keep their runs' statistics: read at an equal p_FA as well
        extra = disturbance.EQUAL_P_FA_METRICS if column == 'classical' else ()
        assert list(metrics) == list(disturbance.METRICS) + list(extra), column
        for metric, stats in metrics.items():
            for key in ('mean', 'se_runs'):
                assert math.isfinite(stats[key]) and 0.0 <= stats[key] <= 1.0, (column, metric)
            assert stats['se_aircraft'] is None and stats['aircraft'] == 1
            assert stats['runs'] == (8 if metric == 'equal mean p_i' else 2), (column, metric)
    saved = json.loads((tmp_path / 'out' / 'case10.json').read_text())
    assert disturbance.Grid(**{k: tuple(v) if isinstance(v, list) else v
                               for k, v in saved['grid'].items()}) == grid
    report = (tmp_path / 'out' / 'case10.md').read_text()
    tables, goals = report.split('### Against the goals (issue 27)')
    assert '### hub' in tables and tables.count('| calm | 5 |') == (
        len(disturbance.METRICS) + len(disturbance.EQUAL_P_FA_METRICS)
        + len(disturbance.SEPARABILITY_METRICS))
    assert all(disturbance.COLUMNS[c] in report for c in grid.columns)
    # the hub's calm 5-revolution goals checked on every bank column, each bank beside the
    # classical detector on the one row
    assert goals.count('| calm | 5 | hub p_fa') == 1 and goals.count('| calm | 5 | hub or accel') == 3
    assert [g['goal']['metric'] for g in saved['goals']] == [
        'p_fa', 'p_i pitch_link', 'p_i moisture', 'p_i lag_damper']
    assert {r['column'] for r in saved['classical_comparison']} == {
        'calibrated', 'disturbance_aware', 'disturbance_aware_e31'}
    # a repeated run reads every cell back from the cache
    again = disturbance.disturbance_study(tmp_path / 'out', grid, scheduler='local',
                                          log=lambda *a: None)
    assert again['cells']['cached'] == again['cells']['total'] and again['table'] == summary['table']


def test_an_e37_cell_decides_on_its_innovations_and_counts_e31_on_the_same_runs(tmp_path,
                                                                                monkeypatch):
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'cells'))
    from hums_mmae.study.cells import run_cell
    spec = disturbance.column_spec('disturbance_aware_e37', 'hub', 'calm', 5, CASE10_AIRCRAFT[0],
                                   'none', 3, calibration_runs=disturbance.E37_MIN_CALIBRATION_RUNS)
    result = run_cell(spec.as_dict())
    assert sum(result['identified_counts']) == sum(result['e31_identified_counts']) == 3
    d_prime = result['innovation_decision']['separability']
    assert len(d_prime) == len(disturbance.FAULTS) and all(d > 0 for d in d_prime)
    assert result['innovation_decision']['threshold'] > 0
    # E48: the calibration's K and the spread of one aircraft's p_FA it leaves
    from hums_mmae.core.innovation_decision import realized_pfa_interval
    assert result['innovation_decision']['calibration_runs'] == disturbance.E37_MIN_CALIBRATION_RUNS
    assert result['innovation_decision']['realized_p_fa_90'] == pytest.approx(
        list(realized_pfa_interval(disturbance.E37_MIN_CALIBRATION_RUNS, 0.05)))
    # its runs' statistics, kept for the equal-p_FA reading: a run is detected when above
    stats = result['run_statistics']
    assert len(stats['statistic']) == len(stats['nearest']) == 3
    above = sum(t is not None and t > result['innovation_decision']['threshold']
                for t in stats['statistic'])
    assert above == sum(result['identified_counts'][1:])
    assert all(1 <= j <= len(disturbance.FAULTS) for j in stats['nearest'])


def test_the_report_states_e37s_per_aircraft_p_fa_spread(tmp_path, monkeypatch):
    """A grid with the E37 column carries E48's interval for its K into case10.json and says
    it in case10.md; one without does not."""
    from hums_mmae.core.innovation_decision import realized_pfa_interval
    from hums_mmae.study.report import case10_md
    monkeypatch.setattr(disturbance, 'summarize', lambda results, grid: {})
    monkeypatch.setattr('hums_mmae.study.runner.run_cells', lambda specs, scheduler: [{}] * len(specs))
    for columns, k_runs in ((('disturbance_aware_e37',), 30), (('classical',), 30)):
        grid = disturbance.Grid(sensors=('hub',), environments=('calm',), revs=(5,),
                                aircraft=(CASE10_AIRCRAFT[0],), runs=2, columns=columns,
                                calibration_runs=k_runs)
        summary = disturbance.disturbance_study(tmp_path / 'out', grid, scheduler='local',
                                                log=lambda *a: None)
        report = '\n'.join(case10_md(summary))
        if columns == ('classical',):
            assert 'e37_realized_p_fa_90' not in summary and 'E48' not in report
            continue
        low, high = realized_pfa_interval(30, 0.05)
        assert summary['e37_realized_p_fa_90'] == {'design_p_fa': 0.05, 'interval': [low, high]}
        assert f"one aircraft's own p_FA lies in {low:.3f}-{high:.3f} (90 %, E48)" in report


def _cell(statistics, nearest, names=('baseline',) + disturbance.FAULTS):
    return {'run_statistics': {'statistic': list(statistics), 'nearest': list(nearest)},
            'names': list(names)}


def test_equal_p_fa_sets_the_threshold_on_the_healthy_runs_and_names_by_the_nearest():
    """At p_FA 0.05 of 40 healthy runs at most 2 lie above the threshold, ties and missing
    statistics (never detected) included; a fault's p_I counts its runs above the threshold
    whose nearest signature is its own."""
    healthy = list(range(40))                 # 38 and 39 above the threshold 37
    cells = {'none': _cell(healthy, [1] * 40)}
    for j, f in enumerate(disturbance.FAULTS, start=1):
        # 10 runs: 6 above with the right name, 2 above named wrongly, 1 below, 1 missing
        stats = [50.0] * 8 + [10.0, None]
        nearest = [j] * 6 + [j % 4 + 1] * 2 + [j, j]
        cells[f] = _cell(stats, nearest)
    point = disturbance.equal_p_fa_point(cells)
    assert point['equal p_fa'] == (0.05, 40)
    for f in disturbance.FAULTS:
        assert point[f'equal p_i {f}'] == (0.6, 10)
    assert point['equal mean p_i'] == (pytest.approx(0.6), 40)
    # ties at the threshold are not above it: never more than p_FA n healthy runs detected
    tied = dict(cells, none=_cell([5.0] * 40, [1] * 40))
    assert disturbance.equal_p_fa_point(tied)['equal p_fa'] == (0.0, 40)
    # a column without its runs' statistics (the bank's argmax cells) has no such point
    assert disturbance.equal_p_fa_point({**cells, 'moisture': {'names': []}}) is None


def _entry(mean):
    return {'mean': mean, 'se_runs': 0.01, 'se_aircraft': 0.02, 'aircraft': 3, 'runs': 180}


def _row(p_fa, p_i, equal=None):
    """A table row's column: p_FA, p_I per fault (one value or one per fault)."""
    p_i = p_i if isinstance(p_i, (tuple, list)) else (p_i,) * len(disturbance.FAULTS)
    out = {'p_fa': _entry(p_fa), **{f'p_i {f}': _entry(v) for f, v in zip(disturbance.FAULTS, p_i)}}
    if equal is not None:
        out['equal mean p_i'] = _entry(equal)
    return out


def test_the_goals_are_checked_per_column_and_hub_or_accel_is_met_by_either():
    """calm 5 rev: the hub's p_FA goal (<= 0.25) met at the limit, the accelerometers' (<= 0.05)
    missed; the lag damper (>= 0.90 on hub or accel) met by the accelerometers alone; a goal
    whose row was not run is left out; the classical detector and the bound beside."""
    lag = disturbance.FAULTS.index('lag_damper')
    hub_p_i = [0.97] * 4
    hub_p_i[lag] = 0.60
    table = {'hub': {'calm': {'5': {'disturbance_aware_e37': _row(0.25, hub_p_i),
                                    'classical': _row(0.30, 0.50), 'bound': _row(0.20, 0.99)}}},
             'accel': {'calm': {'5': {'disturbance_aware_e37': _row(0.06, 0.96),
                                      'classical': _row(0.04, 0.70)}}}}
    columns = ('ideal', 'disturbance_aware_e37', 'classical')
    checks = {(g['goal']['metric'], g['goal']['sensors']): g['columns']
              for g in disturbance.goal_checks(table, columns)}
    assert set(checks) == {(g.metric, g.sensors) for g in disturbance.GOALS
                           if g.environment == 'calm' and g.revs == 5}
    assert checks[('p_fa', ('hub',))]['disturbance_aware_e37'] == {'values': {'hub': 0.25},
                                                                  'met': True}
    assert checks[('p_fa', ('hub',))]['classical']['met'] is False
    assert checks[('p_fa', ('hub',))]['bound']['met'] is True
    assert checks[('p_fa', ('accel',))]['disturbance_aware_e37']['met'] is False
    assert checks[('p_fa', ('accel',))]['classical']['met'] is True
    assert 'bound' not in checks[('p_fa', ('accel',))]       # no bound entry on that row
    lag_goal = checks[('p_i lag_damper', ('hub', 'accel'))]['disturbance_aware_e37']
    assert lag_goal == {'values': {'hub': 0.60, 'accel': 0.96}, 'met': True}
    assert checks[('p_i pitch_link', ('hub', 'accel'))]['classical']['met'] is False


def test_each_bank_is_compared_with_the_classical_detector_within_the_margin():
    """Behind by more than 0.05 in p_FA or in mean p_I at the learnt thresholds is 'worse'; a
    lower p_FA or a higher p_I never is; the equal-p_FA reading is carried beside it."""
    table = {'hub': {'calm': {'5': {'disturbance_aware_e37': _row(0.10, 0.80, equal=0.85),
                                    'classical': _row(0.04, 0.80, equal=0.82)},
                              '50': {'disturbance_aware_e37': _row(0.02, 0.74),
                                     'classical': _row(0.20, 0.80)}},
                     'light_100ft': {'50': {'disturbance_aware_e37': _row(0.02, 0.95),
                                            'classical': _row(0.20, 0.80)}}},
             'tip': {'calm': {'5': {'disturbance_aware_e37': _row(0.02, 0.9)}}}}   # no classical
    rows = disturbance.classical_comparison(table, ('disturbance_aware_e37', 'classical'))
    by_cell = {(r['environment'], r['revs']): r for r in rows}
    assert set(by_cell) == {('calm', 5), ('calm', 50), ('light_100ft', 50)}
    assert by_cell[('calm', 5)]['worse'] is True          # p_FA 0.06 above the classical one
    assert by_cell[('calm', 5)]['worse_at_equal_p_fa'] is False   # ahead at an equal p_FA
    assert by_cell[('calm', 5)]['equal_mean_p_i'] == 0.85
    assert by_cell[('calm', 5)]['classical_equal_mean_p_i'] == 0.82
    assert by_cell[('calm', 5)]['cause'] == 'operating point'
    assert by_cell[('calm', 50)]['worse'] is True         # mean p_I 0.06 below
    assert by_cell[('calm', 50)]['cause'] is None         # no equal-p_FA reading there
    assert by_cell[('light_100ft', 50)]['worse'] is False
    assert by_cell[('light_100ft', 50)]['equal_mean_p_i'] is None
    assert by_cell[('light_100ft', 50)]['worse_at_equal_p_fa'] is None   # not read there
    # the report says both, plainly
    from hums_mmae.study.report import case10_md
    summary = {'grid': {'aircraft': [1, 2, 3], 'runs': 60}, 'calibration_runs': 30,
               'columns': {c: disturbance.COLUMNS[c] for c in ('disturbance_aware_e37', 'classical')},
               'table': table, 'goals': disturbance.goal_checks(table, ('disturbance_aware_e37',
                                                                        'classical')),
               'classical_comparison': rows, 'classical_margin': disturbance.CLASSICAL_MARGIN}
    report = '\n'.join(case10_md(summary))
    assert '### Against the goals (issue 27)' in report
    assert '| calm | 5 | hub p_fa <= 0.25 | hub 0.100: met | hub 0.040: met |' in report
    assert 'within 0.05 on 1 of 3 rows at the learnt thresholds: behind on hub calm 5 rev' in report
    assert 'against 0.800), not behind at an equal p_FA: the thresholds sit at other p_FA' in report
    assert 'at an equal p_FA within 0.05 on 1 of 1.' in report
    assert '| hub | calm | 5 | ' in report and '0.850 / 0.820 | no; yes |' in report


def test_the_recommended_bank_is_each_sensor_sets_chosen_column_checked_like_a_bank():
    """RECOMMENDED: E37 with the gust states on the hub, without them on the accelerometers.
    The derived column is the chosen column's row on each sensor set (not a cell of its own),
    the goals read it across sensor sets, the comparison counts it, and the report names what it
    is made of and states the margin it compares at."""
    assert disturbance.RECOMMENDED == {'tip': 'disturbance_aware_e37',
                                       'hub': 'disturbance_aware_e37', 'accel': 'tacho_aware_e37'}
    assert set(disturbance.RECOMMENDED.values()) <= set(disturbance.E37_COLUMNS)
    table = {'hub': {'calm': {'5': {'disturbance_aware_e37': _row(0.04, (0.97, 0.40, 0.30, 1.0)),
                                    'tacho_aware_e37': _row(0.30, 0.99),
                                    'classical': _row(0.10, 0.60)}}},
             'accel': {'calm': {'5': {'disturbance_aware_e37': _row(0.02, (0.93, 0.85, 0.2, 1.0)),
                                      'tacho_aware_e37': _row(0.04, (1.0, 0.92, 0.9, 1.0)),
                                      'classical': _row(0.10, 0.70)}}}}
    chosen = disturbance.add_recommended(table)
    assert chosen == {'hub': 'disturbance_aware_e37', 'accel': 'tacho_aware_e37'}
    assert table['hub']['calm']['5']['recommended'] is table['hub']['calm']['5']['disturbance_aware_e37']
    assert table['accel']['calm']['5']['recommended'] is table['accel']['calm']['5']['tacho_aware_e37']
    columns = ('disturbance_aware_e37', 'tacho_aware_e37', 'classical', 'recommended')
    checks = {(g['goal']['metric'], g['goal']['sensors']): g['columns']
              for g in disturbance.goal_checks(table, columns)}
    # the lag damper (>= 0.90 on hub or accel): met by the recommended accelerometer column alone
    lag = checks[('p_i lag_damper', ('hub', 'accel'))]
    assert lag['recommended'] == {'values': {'hub': 0.40, 'accel': 0.92}, 'met': True}
    assert lag['disturbance_aware_e37']['met'] is False
    assert checks[('p_fa', ('hub',))]['recommended']['met'] is True         # 0.04 <= 0.25
    assert checks[('p_fa', ('hub',))]['tacho_aware_e37']['met'] is False    # 0.30
    rows = [r for r in disturbance.classical_comparison(table, columns)
            if r['column'] == 'recommended']
    assert {r['sensors']: r['p_fa'] for r in rows} == {'hub': 0.04, 'accel': 0.04}
    assert disturbance.add_recommended({'tip': {'calm': {'5': {'classical': _row(0.0, 0.5)}}}}) == {}
    from hums_mmae.study.report import case10_md
    summary = {'grid': {'aircraft': [1, 2, 3], 'runs': 60}, 'calibration_runs': 100,
               'columns': {c: disturbance.COLUMNS[c] for c in columns[:3]},
               'recommended': {'label': disturbance.RECOMMENDED_COLUMN[1], 'columns': chosen},
               'table': table, 'goals': disturbance.goal_checks(table, columns),
               'classical_comparison': disturbance.classical_comparison(table, columns, 0.04),
               'classical_margin': 0.04}
    report = '\n'.join(case10_md(summary))
    assert (f"hub {disturbance.COLUMNS['disturbance_aware_e37']}, accel "
            f"{disturbance.COLUMNS['tacho_aware_e37']}.") in report
    assert f"| {disturbance.RECOMMENDED_COLUMN[1]} |" in report          # first in the goals
    assert 'accel 0.920: met' in report
    assert 'behind by more than 0.04 in p_FA' in report and 'within 0.04 on' in report
    assert 'within 0.05' not in report
    # the main tables show the chosen columns once, not the derived one
    assert report.count(disturbance.RECOMMENDED_COLUMN[1]) == 2


def test_a_row_behind_at_an_equal_p_fa_too_is_put_down_to_the_statistic():
    table = {'hub': {'calm': {'5': {'disturbance_aware_e37': _row(0.10, 0.70, equal=0.70),
                                    'classical': _row(0.04, 0.80, equal=0.82)}}}}
    (row,) = disturbance.classical_comparison(table, ('disturbance_aware_e37', 'classical'))
    assert (row['worse'], row['worse_at_equal_p_fa'], row['cause']) == (True, True, 'statistic')
    table['hub']['calm']['5']['disturbance_aware_e37'] = _row(0.06, 0.90, equal=0.90)
    (row,) = disturbance.classical_comparison(table, ('disturbance_aware_e37', 'classical'))
    assert (row['worse'], row['cause']) == (False, None)
