"""The full study, reduced: end to end through the report, cache, and Dask vs local equality."""
import json
import math
import os

import numpy as np
import pytest

from hums_mmae.study.cases import StudySettings
from hums_mmae.study.cells import CellSpec
from hums_mmae.study.full import run_study
from hums_mmae.study.runner import SideTask, run_cells, run_cells_and

SMALL = StudySettings(runs=6, min_runs=6, noise_levels=(1e-4, 1e-2), levels=(1,))


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp('study')
    cells = tmp_path_factory.mktemp('cells')
    mp = pytest.MonkeyPatch()
    mp.setenv('HUMS_CELL_CACHE_DIR', str(cells))
    first = run_study(out, ('tip', 'experiment', 'hub', 'signatures'), 'local', SMALL)
    second = run_study(out, ('tip', 'experiment', 'hub', 'signatures'), 'local', SMALL)
    mp.undo()
    return out, first, second


def test_report_json_and_figures_written(study):
    out, first, _ = study
    data = json.loads((out / 'study.json').read_text())
    assert set(data) >= {'settings', 'cases', 'figures', 'timing_s', 'cells'}
    assert set(data['cases']) >= {'1_tip_contours', '2_statistical_experiment', '3_hub_table',
                                  '3_hub_time_histories', '6_signatures_peak'}
    c1 = data['cases']['1_tip_contours']
    assert np.array(c1['p_FA']).shape == (1, 2)
    for fault in ('pitch_link', 'lag_damper', 'pitch_bearing', 'moisture'):
        p_d = np.array(c1['faults'][fault]['p_D'])
        assert p_d.shape == (1, 2) and np.all((0 <= p_d) & (p_d <= 1))
    table = data['cases']['3_hub_table']
    assert sum(table['pitch_link']['identified_counts'].values()) == table['pitch_link']['runs']
    for fig in data['figures']:
        path = out / fig['path']
        assert path.stat().st_size > 10_000, path
        assert fig['caption']
    report = (out / 'report.md').read_text()
    assert all(fig['path'] in report for fig in data['figures'])
    assert 'Settings' in report and 'seed' in report
    # the headline table carries the realistic column next to the ideal one (issue 13)
    real = data['cases']['3_hub_table_realistic']
    assert real['aircraft'] == 0 and set(real['rows']) == set(table)
    assert all(r['runs'] == SMALL.runs for r in real['rows'].values())
    assert 'ideal truth (matched model): p_FA' in report and 'realistic truth (aircraft 0): p_FA' in report


def test_cached_rerun_skips_every_cell(study):
    _, first, second = study
    assert first['cells']['cached'] == 0
    assert second['cells']['cached'] == second['cells']['total'] == first['cells']['total']
    assert second['cases']['1_tip_contours'] == first['cases']['1_tip_contours']


def test_clear_fault_identified_at_low_noise(study):
    _, first, _ = study
    c1 = first['cases']['1_tip_contours']['faults']
    assert c1['pitch_link']['p_I'][0][0] == 1.0      # -10 % pitch link at 1e-4 m: unmistakable


def test_dask_and_local_give_identical_numbers(tmp_path, monkeypatch):
    specs = [CellSpec(sensors='tip', noise=1e-2, level=1, truth=t, runs=4, min_runs=4)
             for t in ('none', 'lag_damper')]
    # side tasks (the report's work that needs no cell) run with the cells, long ones first
    side = {'first': SideTask(math.factorial, (6,), first=True), 'last': SideTask(math.comb, (6, 2))}
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'local'))
    local, local_side = run_cells_and(specs, 'local', side)
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'dask'))
    monkeypatch.delenv('NUMBA_NUM_THREADS', raising=False)
    dask, dask_side = run_cells_and(specs, None, side)
    assert local_side == dask_side == {'first': 720, 'last': 15}
    # the workers' one numba thread is theirs: numba refuses to compile in this process once
    # the variable differs from the thread count it started with
    assert 'NUMBA_NUM_THREADS' not in os.environ
    for a, b in zip(local, dask):
        assert a['cached'] is False and b['cached'] is False
        for key in ('identified_counts', 'n_runs', 'p_fa', 'p_d', 'p_i', 'seeds'):
            assert a[key] == b[key], key
        # the same seeds and code; worker processes run one BLAS/numba thread, the local path may
        # run more, so sums may differ in the last bits only
        np.testing.assert_allclose(a['mean_q'], b['mean_q'], rtol=1e-12, atol=1e-15)


def test_dask_workers_keep_freed_memory_for_the_next_temporaries(tmp_path, monkeypatch):
    """The nanny starts its workers with MALLOC_TRIM_THRESHOLD_=65536 (glibc then maps and
    unmaps every array above 128 KiB); the runner's worker callback
    (hums_runtime.allocator.keep_freed_memory) has them reuse freed memory: counted in page
    faults of 1 MiB temporaries on a worker."""
    def worker_temporaries():          # a local function: cloudpickle sends it by value
        import resource
        a = np.ones(2 ** 17)
        faults = []
        for _ in range(2):              # the first pass may grow the heap, the second must not
            before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
            for _ in range(100):
                b = a * 2.0 + 1.0       # noqa: F841 - two 1 MiB temporaries a pass
            faults.append(resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before)
        return os.environ.get('MALLOC_TRIM_THRESHOLD_'), faults[1]

    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path))
    monkeypatch.delenv('NUMBA_NUM_THREADS', raising=False)
    monkeypatch.delenv('MALLOC_TRIM_THRESHOLD_', raising=False)
    _, side = run_cells_and([], None, {'temporaries': SideTask(worker_temporaries)})
    trim, faults = side['temporaries']
    assert trim == '65536'             # what the nanny gives (Dask's pre-spawn-environ)
    assert faults < 256                # without the callback: >= 100 passes x 256 pages


def test_a_truth_group_shares_its_flights_and_equals_its_cells_run_alone(tmp_path, monkeypatch):
    """Cells on one truth (tip and hub sensors, Q compensation) run as one task with a shared
    FlightCache give exactly what each cell gives alone; the group integrated each batch once."""
    from hums_mmae.study import cells
    from hums_truth import flights as flights_mod
    specs = [CellSpec(sensors=s, truth='pitch_link', level=2, runs=6, min_runs=6,
                      process_noise_scale=q, truth_model='turbulence', aircraft=1)
             for s, q in (('tip', 1.0), ('hub', 1.0), ('hub', 2.0))]
    assert len({s.truth_group for s in specs}) == 1
    made = []
    real = flights_mod.FlightCache

    def spy(*a, **k):
        made.append(real(*a, **k))
        return made[-1]
    monkeypatch.setattr(flights_mod, 'FlightCache', spy)
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'group'))
    grouped = run_cells(specs, 'local')
    assert len(made) == 1 and made[0].misses == 1 and made[0].hits == 2   # one batch of 6 runs
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'alone'))
    for spec, g in zip(specs, grouped):
        alone = cells.run_cell(spec.as_dict())
        for key in ('identified_counts', 'n_runs', 'seeds', 'mean_q', 'p_fa', 'p_d', 'p_i'):
            assert alone[key] == g[key], key
    assert grouped[0]['seeds'] == grouped[1]['seeds']


def test_bench_study_cases_by_number():
    """`hums bench --study --study-cases 1-7` (the goal < 2 min) names the cases; bad input is
    one argparse error naming the study's range."""
    import argparse

    from hums_mmae.cli import _case_numbers
    assert _case_numbers('1-7') == ('tip', 'experiment', 'hub', 'accel', 'crack', 'signatures',
                                    'robustness')
    assert _case_numbers('8,3, 4') == ('hub', 'accel', 'realistic')
    for bad in ('9', '0-2', 'x', '', '3-'):
        with pytest.raises(argparse.ArgumentTypeError):
            _case_numbers(bad)
