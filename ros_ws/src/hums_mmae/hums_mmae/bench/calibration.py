"""`hums bench --calibration`: the speed goals of the calibrated baseline (issue 14).

- calibrating from 30 healthy runs (hub loads, realistic truth of aircraft 0): the truth's time
  is not counted, the calibration's is (TSA, outliers, the whiteness fit with its Riccati
  solutions, cleared before every repeat so each repeat pays for them);
- a 150-run cell (ideal truth, hub, case-3 bank) uncalibrated and calibrated, side by side in one
  process, alternating, so the ratio is measured under the same load.
"""
from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np


def bench_calibration(runs: int = 30, repeats: int = 3, cell_runs: int = 150) -> dict:
    from hums_mmae.core import riccati
    from hums_mmae.study.calibrated import _setup, fidelity
    from hums_mmae.study.rigid import study_cell
    from hums_mmae.tools.calibrate import calibrate_runs, simulated_runs

    setup = _setup('hub')
    setup.models()                                       # the model cache, not timed
    t = time.perf_counter()
    z, prov = simulated_runs(setup, fidelity('realistic'), 0, runs, seed=4242)
    truth_s = time.perf_counter() - t
    cal_s, cal_cpu_s, cal = [], [], None
    for _ in range(repeats):
        riccati.clear_cache()
        t, c = time.perf_counter(), time.process_time()
        cal = calibrate_runs(setup, z, prov, 8)
        cal_s.append(time.perf_counter() - t)
        cal_cpu_s.append(time.process_time() - c)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'cal.json'
        cal.save(path)
        calibrated = dataclasses.replace(setup, calibration_path=str(path))
        cells = {'uncalibrated': [], 'calibrated': []}
        for _ in range(2):
            for name, s in (('uncalibrated', setup), ('calibrated', calibrated)):
                r = study_cell(s, 'none', runs=cell_runs, seed=77, min_runs=cell_runs)
                cells[name].append(r['timing_s']['cell_total'])
        # today's calibrated bank beside the disturbance-aware one (its file is in tmp)
        aware = _bench_disturbance_aware(setup, calibrated, runs, repeats, cell_runs)
    ratio = [c / u for c, u in zip(cells['calibrated'], cells['uncalibrated'])]
    return {'calibration': {'runs': runs, 'sensors': 'hub', 'truth': 'realistic, aircraft 0',
                            'seconds': cal_s, 'median_s': float(np.median(cal_s)),
                            'cpu_seconds': cal_cpu_s,
                            'spread_s': [float(min(cal_s)), float(max(cal_s))],
                            'goal_s': 5.0, 'truth_s_not_counted': truth_s,
                            'noise_scales': [cal.process_noise_scale,
                                             cal.measurement_noise_scale]},
            'cell_150_runs': {'seconds': cells, 'calibrated_over_uncalibrated': ratio,
                              'note': 'ideal truth, hub, case-3 bank, undamaged; alternating'},
            'disturbance_aware': aware}


def _bench_disturbance_aware(setup, calibrated, runs, repeats, cell_runs) -> dict:
    """The disturbance-aware bank (study/disturbance.py: E16 inputs, E18 gust states learnt by
    the calibration): its calibration from the same kind of healthy runs with their inputs, and
    its calibrated 150-run cell against today's calibrated one, alternating (goal: <= 2x)."""
    from hums_mmae.core import riccati
    from hums_mmae.study.calibrated import fidelity
    from hums_mmae.study.disturbance import disturbance_aware_setup
    from hums_mmae.study.rigid import study_cell
    from hums_mmae.tools.calibrate import calibrate_runs, simulated_runs

    aware = disturbance_aware_setup(setup)
    aware.linearize()                                    # the model cache, not timed
    z, u, prov = simulated_runs(aware, fidelity('realistic'), 0, runs, seed=4242,
                                with_inputs=True)
    cal_s, cal = [], None
    for _ in range(repeats):
        riccati.clear_cache()
        t = time.perf_counter()
        cal = calibrate_runs(aware, z, prov, 8, u=u)
        cal_s.append(time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'cal.json'
        cal.save(path)
        aware_cal = dataclasses.replace(aware, calibration_path=str(path))
        n_states = int(aware_cal.models()[0].n_states)
        cells = {'calibrated': [], 'disturbance_aware_calibrated': []}
        for _ in range(2):
            for name, s in (('calibrated', calibrated), ('disturbance_aware_calibrated', aware_cal)):
                r = study_cell(s, 'none', runs=cell_runs, seed=77, min_runs=cell_runs)
                cells[name].append(r['timing_s']['cell_total'])
    ratio = [a / c for a, c in zip(cells['disturbance_aware_calibrated'], cells['calibrated'])]
    return {'calibration_seconds': cal_s, 'calibration_median_s': float(np.median(cal_s)),
            'gust': {k: v for k, v in cal.gust.items() if k != 'search'},
            'noise_scales': [cal.process_noise_scale, cal.measurement_noise_scale],
            'states': n_states,
            'cell_150_runs': {'seconds': cells, 'aware_over_calibrated': ratio, 'goal': '<= 2',
                              'note': 'ideal truth (its tacho: the design speed), hub, case-3 '
                                      'bank, undamaged; alternating'}}
