"""`hums bench`: speed and memory of the truth, the bank and a Monte-Carlo cell, side by side
with filterpy's MMAEFilterBank on the same models and data (J = 5, tip sensors, 128 samples/rev).
"""
from __future__ import annotations

import dataclasses
import os
import platform
import time
import tracemalloc

import numpy as np

from hums_mmae.bench.core import bench_memory, bench_monte_carlo, bench_single_run
from hums_mmae.core.bank_setup import BankSetup, true_fault
from hums_mmae.study.rigid import sensor_set, study_cell
from hums_truth.acquisition import DEFAULT_RUN_REVS
from hums_truth.rigid.truth import simulate_truth


def bench(runs: int = 150, noise: float = 1e-3) -> dict:
    setup = BankSetup(sensor_set('tip', noise), level=3)
    params = setup.params()
    fault = true_fault('pitch_link', 3)
    t0 = time.perf_counter()
    models = setup.models()
    t_models = time.perf_counter() - t0
    simulate_truth(params, fault, setup.sensors, n_runs=2, n_revs=1, seed=99)   # warm-up/JIT
    t0 = time.perf_counter()
    rec = simulate_truth(params, fault, setup.sensors, n_runs=runs, n_revs=DEFAULT_RUN_REVS, seed=0)
    t_truth = time.perf_counter() - t0
    single = bench_single_run(models, rec.z[:1])
    # the same bank with known inputs (E16), filterpy on the same input models: the truth's
    # run plus the baseline model's response to the governor's oscillation (bench.core)
    from hums_mmae.bench.core import governor_inputs, input_response
    models_u = dataclasses.replace(setup, known_inputs='rotor_speed').models()
    u = governor_inputs(rec.z.shape[1], setup.samples_per_rev, params.rotor_speed)
    single_u = bench_single_run(models_u, rec.z[:1] + input_response(models_u[0], u)[None],
                                u=u[None])
    # the disturbance-aware bank (E16 inputs + E18 gust states, study/disturbance.py) on
    # filterpy too: its gust given (light turbulence at 100 ft, MIL-F-8785C: sigma_w 0.77 m/s,
    # L_w 30.5 m), not learnt: a benchmark times the filters, it calibrates nothing
    from hums_mmae.study.disturbance import disturbance_aware_setup
    models_d = disturbance_aware_setup(setup, gust_sigma_w=0.77, gust_length_m=30.48).models()
    z_d = rec.z + input_response(models_d[0], u)[None]
    u_d = np.broadcast_to(u, (rec.z.shape[0],) + u.shape)
    disturbance_aware = {'states': int(models_d[0].n_states),
                         'augmented_states': list(models_d[0].augmented_states),
                         'single_run': bench_single_run(models_d, z_d[:1], u=u_d[:1]),
                         'monte_carlo_bank_only': bench_monte_carlo(models_d, z_d, u=u_d)}
    cell = bench_monte_carlo(models, rec.z)
    memory = bench_memory(models, rec.z)
    t0 = time.perf_counter()
    full = study_cell(setup, 'pitch_link', runs=runs, seed=0, batch=runs, min_runs=runs)
    t_cell = time.perf_counter() - t0
    tracemalloc.start()
    simulate_truth(params, fault, setup.sensors, n_runs=runs, n_revs=DEFAULT_RUN_REVS, seed=1)
    truth_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {
        'machine': {'cpus': os.cpu_count(), 'python': platform.python_version(),
                    'numpy': np.__version__},
        'setup': {'hypotheses': len(models), 'sensors': 'tip', 'samples_per_rev': 128,
                  'revolutions': DEFAULT_RUN_REVS, 'runs': runs, 'states': int(models[0].n_states)},
        'models_build_s_cached': t_models,
        'truth_s': t_truth,
        'truth_peak_memory_MB': truth_peak / 2 ** 20,
        'single_run': single,
        'single_run_known_inputs': single_u,
        'disturbance_aware': disturbance_aware,
        'monte_carlo_bank_only': cell,
        'memory': memory,
        'cell_total_s_including_truth': t_cell,
        'cell_timing_s': full['timing_s'],
        'goals': {'per_sample_ratio_vs_filterpy': '>= 30',
                  'cell_ratio_vs_filterpy': '>= 300', 'cell_total_s': '< 2'},
    }


def bench_study(scheduler=None, keep_dir=None, names=None) -> dict:
    """Wall time of `hums study all` at the default settings with an empty cell cache (building
    the filter banks it needs is inside the timing, except the tip level-3 bank that the one-cell
    timing warms first), and of one 150-run cell. keep_dir: the study's report and cells stay
    there (a new or empty directory), else they go with a temporary one. names: the cases to
    time (case_names.CASES; default all): cases 1-7 have the goal < 2 min, all eight < 5 min."""
    import contextlib
    import tempfile
    from pathlib import Path

    from hums_mmae.study.cases import StudySettings
    from hums_mmae.study.cells import CellSpec
    from hums_mmae.study.full import CASES, run_study
    from hums_mmae.study.runner import run_cells

    settings = StudySettings()
    names = tuple(CASES) if names is None else tuple(names)
    cases_1_7 = {n for n, k in CASES.items() if k <= 7}
    goal = {frozenset(CASES): '< 300', frozenset(cases_1_7): '< 120'}.get(frozenset(names))
    if keep_dir is not None:
        keep = Path(keep_dir)
        if keep.exists() and any(keep.iterdir()):
            raise ValueError(f'--study-out {keep}: not empty (the study must start from an empty '
                             'cell cache)')
        keep.mkdir(parents=True, exist_ok=True)
    place = contextlib.nullcontext(str(keep)) if keep_dir is not None else \
        tempfile.TemporaryDirectory()
    with place as tmp:
        os.environ['HUMS_CELL_CACHE_DIR'] = str(Path(tmp) / 'warm')
        run_cells([CellSpec(sensors='tip', noise=1e-3, level=3, truth='pitch_link', runs=2,
                            min_runs=2)], 'local')
        os.environ['HUMS_CELL_CACHE_DIR'] = str(Path(tmp) / 'cells')
        t0 = time.perf_counter()
        cell = run_cells([CellSpec(sensors='tip', noise=1e-3, level=3, truth='pitch_link',
                                   min_runs=150)], 'local')[0]
        t_cell = time.perf_counter() - t0
        t0 = time.perf_counter()
        summary = run_study(Path(tmp) / 'report', names, scheduler, settings)
        t_study = time.perf_counter() - t0
        os.environ.pop('HUMS_CELL_CACHE_DIR')
    return {'study_s': t_study, 'cells': summary['cells'], 'one_cell_150_runs_s': t_cell,
            'report': str(Path(keep_dir) / 'report') if keep_dir is not None else None,
            'one_cell_runs': cell['n_runs'], 'cases': {n: CASES[n] for n in names},
            'goal_study_s': goal, 'scheduler': scheduler or 'local Dask cluster',
            'cpus': os.cpu_count()}


SCALING_TRUTHS = ('none', 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture', 'none')


def bench_study_scaling(runs: int = 150, workers=(1, 2)) -> dict:
    """The study's parallelism on a few cells: the five tip cells of study case 1 (one per true
    case, 150 runs each) plus one more seed, run from an empty cell cache (the filter models
    warmed first) in-process, then through run_cells on a local Dask cluster of 1 and of 2
    worker processes (one thread each, as the study's own cluster): wall time, the speed-up
    over 1 worker, and the load average around each (a loaded machine lowers the speed-up)."""
    import tempfile
    from pathlib import Path

    from distributed import LocalCluster

    from hums_mmae.study.cells import CellSpec
    from hums_mmae.study.runner import WORKER_ENV, run_cells

    specs = [CellSpec(sensors='tip', noise=1e-3, level=3, truth=t, runs=runs, min_runs=runs,
                      seed=i // 5) for i, t in enumerate(SCALING_TRUTHS)]
    out = {'cells': len(specs), 'runs_per_cell': runs, 'cpus': os.cpu_count(), 'modes': {}}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ['HUMS_CELL_CACHE_DIR'] = str(Path(tmp) / 'warm')
        run_cells([CellSpec(sensors='tip', noise=1e-3, level=3, truth='none', runs=2,
                            min_runs=2)], 'local')  # the models on disk before any timing
        modes = [('in_process', None)] + [(f'dask_{n}_workers', n) for n in workers]
        for name, n in modes:
            os.environ['HUMS_CELL_CACHE_DIR'] = str(Path(tmp) / name)  # empty: every cell runs
            load = [round(x, 2) for x in os.getloadavg()]
            cluster = None
            if n is not None:
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', dashboard_address=None,
                                       scheduler_kwargs={'dashboard': False}, env=WORKER_ENV)
            try:
                t0 = time.perf_counter()
                res = run_cells(specs, 'local' if n is None else cluster.scheduler_address)
                wall = time.perf_counter() - t0
            finally:
                if cluster is not None:
                    cluster.close()
            out['modes'][name] = {'wall_s': wall, 'load_average_before': load,
                                  'cells_done': sum(r is not None for r in res)}
        os.environ.pop('HUMS_CELL_CACHE_DIR')
    one = out['modes'].get(f'dask_{workers[0]}_workers', {}).get('wall_s')
    for v in out['modes'].values():
        v['speed_up_over_1_worker'] = one / v['wall_s'] if one else None
    return out
