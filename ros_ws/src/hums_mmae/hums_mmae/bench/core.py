"""Benchmarks of the bank against filterpy 2.0.0's MMAEFilterBank (no CLI here).

filterpy has no correlated-noise term and no output offset, so both sides run on the models
with s = 0, and filterpy's filters carry an augmented constant state (x, 1): F = [[phi, c],
[0, 1]], H = [h, y0], zero noise and covariance on the constant, which reproduces c and y0
exactly. filterpy is time-varying: F, H, Q, R are set per sample from the periodic arrays,
then ``update(z)`` (its likelihood is that of the predicted residual) and ``predict()``.
Known inputs (E16): filterpy's ``predict(u)`` adds B u, with B = [b; 0] on the augmented state;
its ``update`` has no feed-through, so it takes z - d u (the same residual
z - y0 - H x - d u, E6 with E16's d u). The bank runs the same models with ``run(z, u=u)``.
Timings use time.perf_counter, the min and median of ``repeats``; memory uses tracemalloc.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
import tracemalloc

import numpy as np

from hums_mmae.core import riccati
from hums_mmae.core.bank import FilterBank


def without_cross_covariance(models):
    return [dataclasses.replace(m, s=np.zeros_like(m.s)) for m in models]


def filterpy_bank(models, log_prior=None):
    """filterpy MMAEFilterBank of KalmanFilter objects on augmented, zero-padded states."""
    from filterpy.kalman import KalmanFilter, MMAEFilterBank

    n_aug = max(m.n_states for m in models) + 1
    filters = []
    for model in models:
        kf = KalmanFilter(dim_x=n_aug, dim_z=model.n_channels)
        kf.x = np.zeros((n_aug, 1))
        kf.x[: model.n_states, 0] = model.x0
        kf.x[-1, 0] = 1.0
        kf.P = np.zeros((n_aug, n_aug))
        kf.P[: model.n_states, : model.n_states] = model.p0
        filters.append(kf)
    prior = np.full(len(models), 1.0 / len(models)) if log_prior is None else np.exp(log_prior)
    return MMAEFilterBank(filters, p=np.array(prior, dtype=float), dim_x=n_aug)


def _augmented_arrays(model, n_aug):
    """Per-phase F, Q, H, R of the augmented filterpy filter, and B (N, n_aug, p) of its
    known inputs (E16: [b; 0] on the constant state; p = 0 without)."""
    n_phases, n, m = model.n_phases, model.n_states, model.n_channels
    b = np.zeros((n_phases, n_aug, len(model.inputs)))
    b[:, :n] = model.b
    f = np.zeros((n_phases, n_aug, n_aug))
    f[:, :n, :n], f[:, :n, -1], f[:, -1, -1] = model.phi, model.c, 1.0
    q = np.zeros((n_phases, n_aug, n_aug))
    q[:, :n, :n] = model.qd
    h = np.zeros((n_phases, m, n_aug))
    h[:, :, :n], h[:, :, -1] = model.h, model.y0
    return f, q, h, np.array(model.r), b


def run_filterpy(models, z, phase0=0, log_prior=None, u=None):
    """Probabilities (samples, J) of filterpy's bank on one run z (samples, m); u (samples, p)
    the known inputs of models that take them (E16, module docstring)."""
    bank = filterpy_bank(models, log_prior)
    n_aug = bank.dim_x
    arrays = [_augmented_arrays(model, n_aug) for model in models]
    n_phases = models[0].n_phases
    prob = np.empty((len(z), len(models)))
    if u is None:
        for i, z_k in enumerate(z):
            k = (phase0 + i) % n_phases
            for kf, (f, q, h, r, _) in zip(bank.filters, arrays):
                kf.F, kf.Q, kf.H, kf.R = f[k], q[k], h[k], r[k]
            bank.update(z_k.reshape(-1, 1))  # likelihood of the predicted residual (E6-E9)
            prob[i] = bank.p
            bank.predict()
        return prob
    u = np.asarray(u, dtype=float)
    d = [np.asarray(model.d) for model in models]
    for i, z_k in enumerate(z):
        k = (phase0 + i) % n_phases
        u_k = u[i].reshape(-1, 1)
        for kf, (f, q, h, r, b) in zip(bank.filters, arrays):
            kf.F, kf.Q, kf.H, kf.R, kf.B = f[k], q[k], h[k], r[k], b[k]
        # MMAEFilterBank.update(z) updates every filter on the same z: each hypothesis's own
        # d u is taken out filter by filter instead (its update and likelihood, E6-E9); the
        # bank's mixture state, which the probabilities do not use, is not formed (so this
        # side's time is, if anything, filterpy's lower bound)
        for kf, d_j in zip(bank.filters, d):
            kf.update((z_k - d_j[k] @ u[i]).reshape(-1, 1))
        lik = np.array([kf.likelihood for kf in bank.filters])
        bank.p = bank.p * lik
        bank.p /= bank.p.sum()
        prob[i] = bank.p
        bank.predict(u=u_k)  # every filter: x <- F x + B u (E16)
    return prob


def input_response(model, u, phase0=0):
    """The noise-free output response (samples, m) of one model to known inputs u (samples, p)
    from x = 0 (E16: x_{k+1} = phi_k x_k + b_k u_k, y_k = h_k x_k + d_k u_k): added to data,
    the known inputs of a bank whose models take them."""
    x = np.zeros(model.n_states)
    y = np.empty((len(u), model.n_channels))
    for i, u_k in enumerate(np.asarray(u, dtype=float)):
        k = (phase0 + i) % model.n_phases
        y[i] = model.h[k] @ x + model.d[k] @ u_k
        x = model.phi[k] @ x + model.b[k] @ u_k
    return y


def governor_inputs(n_samples, samples_per_rev, rotor_speed, amplitude=0.005, hz=0.5):
    """E16's u (samples, 2) of the governor's oscillation on the nominal sample grid: the speed
    deviation amplitude * Omega * sin(2 pi hz t) [rad/s] and its rate [rad/s^2] (the realistic
    truth's +-0.5 % at 0.5 Hz, docs/rotor.md)."""
    t = np.arange(n_samples) * 2 * np.pi / (rotor_speed * samples_per_rev)
    w = 2 * np.pi * hz
    return np.stack([amplitude * rotor_speed * np.sin(w * t),
                     amplitude * rotor_speed * w * np.cos(w * t)], axis=-1)


def _timed(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def bench_single_run(models, z, p_min=5e-4, repeats=5, u=None):
    """(a) Per-sample cost of one run (z[0]) with this bank (both paths) and with filterpy;
    u (runs, samples, p): the known inputs of models that take them (E16), run 0's used."""
    models = without_cross_covariance(models)
    one = np.asarray(z[:1], dtype=float)
    u1 = None if u is None else np.asarray(u[:1], dtype=float)
    u0 = None if u1 is None else u1[0]
    n_samples = one.shape[1]
    riccati.clear_cache()
    start = time.perf_counter()
    periodic = FilterBank(models, p_min=p_min)
    solve_s = time.perf_counter() - start
    reference = FilterBank(models, p_min=p_min, gains="riccati")
    out = {"samples": n_samples, "hypotheses": len(models), "riccati_solve_s": solve_s,
           "riccati_periods": [s.periods for s in periodic.solutions]}
    runs = {"mmae_periodic": lambda: periodic.run(one, store_residuals=False, u=u1),
            "mmae_riccati": lambda: reference.run(one, store_residuals=False, u=u1),
            "filterpy": lambda: run_filterpy(models, one[0], u=u0)}
    for name, fn in runs.items():
        best, median = _timed(fn, repeats)
        out[f"{name}_us_per_sample_min"] = 1e6 * best / n_samples
        out[f"{name}_us_per_sample_median"] = 1e6 * median / n_samples
    for name in ("mmae_periodic", "mmae_riccati"):
        out[f"filterpy_over_{name}"] = (out["filterpy_us_per_sample_min"]
                                        / out[f"{name}_us_per_sample_min"])
    exact = FilterBank(models, p_min=0.0, gains="riccati").run(one, store_residuals=False, u=u1)
    theirs = run_filterpy(models, one[0], u=u0)
    out["max_abs_prob_diff_vs_filterpy"] = float(np.abs(exact.prob[0] - theirs).max())
    out["known_inputs"] = list(models[0].inputs)
    return out


def bench_monte_carlo(models, z, p_min=5e-4, repeats=3, filterpy_runs=5, u=None):
    """(b) One Monte-Carlo cell of R = len(z) runs: this bank batched vs filterpy run by run.
    filterpy is timed on ``filterpy_runs`` runs and scaled linearly to R (it is a plain loop);
    u (runs, samples, p): the known inputs of models that take them (E16)."""
    models = without_cross_covariance(models)
    z = np.asarray(z, dtype=float)
    n_runs = z.shape[0]
    bank = FilterBank(models, p_min=p_min)
    best, median = _timed(lambda: bank.run(z, store_residuals=False, u=u), repeats)
    timed_runs = max(1, min(int(filterpy_runs), n_runs))

    def filterpy_loop():
        for i, run in enumerate(z[:timed_runs]):
            run_filterpy(models, run, u=None if u is None else u[i])

    fp_best, fp_median = _timed(filterpy_loop, max(1, repeats // 2))
    scale = n_runs / timed_runs
    return {"runs": n_runs, "samples": z.shape[1], "mmae_batched_s_min": best,
            "mmae_batched_s_median": median, "filterpy_runs_timed": timed_runs,
            "filterpy_s_min_extrapolated": fp_best * scale,
            "filterpy_s_median_extrapolated": fp_median * scale,
            "filterpy_over_mmae": fp_best * scale / best}


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def bench_memory(models, z, p_min=5e-4):
    """(c) tracemalloc peak of a batched run (with/without residual history) and of filterpy."""
    models = without_cross_covariance(models)
    z = np.asarray(z, dtype=float)
    bank = FilterBank(models, p_min=p_min)
    return {"runs": z.shape[0], "samples": z.shape[1],
            "mmae_batched_peak_bytes": _peak_bytes(lambda: bank.run(z, store_residuals=False)),
            "mmae_batched_with_residuals_peak_bytes": _peak_bytes(lambda: bank.run(z)),
            "filterpy_one_run_peak_bytes": _peak_bytes(lambda: run_filterpy(models, z[0]))}


def bench_core(models, z, p_min=5e-4, repeats=5, filterpy_runs=5):
    """All three benchmarks, as one JSON-ready dict of numbers."""
    return {"single_run": bench_single_run(models, z, p_min, repeats),
            "monte_carlo": bench_monte_carlo(models, z, p_min, max(1, repeats // 2), filterpy_runs),
            "memory": bench_memory(models, z, p_min)}


# ------------------------------------------------------------------------------ the truth
def _timed_cpu(fn, repeats):
    """(wall min, wall median, process-CPU min) of `repeats` calls: on a shared machine the CPU
    time of a serial path is the steadier figure (the wall time includes waiting for a core)."""
    walls, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), statistics.median(walls), min(cpus)


def _truth_case(simulate, n_runs, runs, repeats, n_threads):
    """Timings of `simulate()` (a truth of n_runs runs) on n_threads numba threads, scaled
    linearly to `runs` (the runs are independent, their cost per run constant)."""
    import numba
    threads = numba.get_num_threads()

    def run():
        numba.set_num_threads(n_threads)
        try:
            simulate()
        finally:
            numba.set_num_threads(threads)
    best, median, cpu = _timed_cpu(run, repeats)
    scale = runs / n_runs
    return {'runs_timed': n_runs, 's_min': best * scale, 's_median': median * scale,
            'cpu_s_min': cpu * scale}


def bench_truth(runs=150, n_revs=5, repeats=3, loop_runs=(150, 10)):
    """The rigid truth (tip sensors, pitch link level 3, 128 samples/rev), today's Python loop
    over samples against the flight kernel (hums_truth.integrate method='kernel'), side by side
    in one process: the ideal truth, and the realistic truth (every fidelity effect on). The
    kernel is timed on numba's threads and on one; the realistic loop (~50x slower) is timed
    on loop_runs[1] runs and scaled linearly to `runs` (its runs are independent, its cost per
    run constant). loop_runs[0]: the runs of the ideal loop."""
    import numba

    from hums_mmae.core.bank_setup import true_fault
    from hums_sensors import SensorSet
    from hums_truth.fidelity import truth_spec
    from hums_truth.params import RotorParams
    from hums_truth.rigid.truth import simulate_truth

    params = RotorParams.load()
    sensors = SensorSet.from_names(['tip'], noise={'tip': 1e-3})
    fault = true_fault('pitch_link', 3)
    realistic = truth_spec('realistic')
    threads = numba.get_num_threads()
    for fidelity in (None, realistic):        # trims of every flight, kernels compiled or loaded
        for method in ('loop', 'kernel') + (('deviation',) if fidelity is None else ()):
            simulate_truth(params, fault, sensors, n_runs=10, n_revs=1, seed=99, fidelity=fidelity,
                           method=method)

    def case(fidelity, method, n_runs, n_threads=threads):
        return _truth_case(lambda: simulate_truth(params, fault, sensors, n_runs=n_runs,
                                                  n_revs=n_revs, seed=0, fidelity=fidelity,
                                                  method=method),
                           n_runs, runs, repeats, n_threads)

    out = {'runs': runs, 'revolutions': n_revs, 'samples_per_rev': 128, 'numba_threads': threads}
    for name, fidelity, n_loop in (('ideal', None, loop_runs[0]),
                                   ('realistic', realistic, loop_runs[1])):
        loop = case(fidelity, 'loop', min(n_loop, runs))
        kernel = case(fidelity, 'kernel', runs)
        serial = case(fidelity, 'kernel', runs, 1)
        out[name] = {'loop': loop, 'kernel': kernel, 'kernel_one_thread': serial,
                     'loop_over_kernel': loop['s_min'] / kernel['s_min'],
                     'loop_over_kernel_cpu': loop['cpu_s_min'] / serial['cpu_s_min'],
                     'threads_speedup': serial['s_min'] / kernel['s_min']}
        if fidelity is None:
            # the ideal truth's default: the deviation from the trimmed orbit, one evaluation
            # per sample (hums_truth.rigid.deviation), against RK4's kernel above, interleaved
            dev = case(None, 'deviation', runs)
            dev_serial = case(None, 'deviation', runs, 1)
            again = case(None, 'kernel', runs)
            out[name].update({
                'deviation': dev, 'deviation_one_thread': dev_serial, 'kernel_again': again,
                'kernel_over_deviation': min(kernel['s_min'], again['s_min']) / dev['s_min'],
                'kernel_over_deviation_cpu': serial['cpu_s_min'] / dev_serial['cpu_s_min'],
                'default_method': 'deviation',
                'accuracy_sensor_sigmas': deviation_accuracy(params, fault)})
    # the goal's cell: `hums study cell --truth realistic --runs 150` (batches of 50, the bank)
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.study.rigid import sensor_set, study_cell
    setup = BankSetup(sensor_set('tip', 1e-3), level=3)
    setup.bank()
    cells = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cell = study_cell(setup, 'pitch_link', runs=runs, seed=0, min_runs=runs, truth='realistic')
        cells.append((time.perf_counter() - t0, cell['timing_s']))
    wall, timing = min(cells, key=lambda c: c[0])
    out['realistic_cell'] = {'runs': cell['n_runs'], 's_min': wall,
                             's_median': statistics.median(c[0] for c in cells), 'timing_s': timing}
    out['elastic'] = bench_elastic_truth(runs, n_revs, repeats, loop_runs[1])
    out['goals'] = {'ideal_s': '< 0.3 (ideal.deviation.s_min: the default)',
                    'realistic_cell_s_including_truth': '< 3',
                    'elastic_cell_s_including_truth': '< 5'}
    return out


def deviation_accuracy(params, fault, n_runs=20, n_revs=5):
    """Max over the channels of |truth - reference| / sensor sigma on n_runs noisy runs of every
    sensor (tip, hub, accelerometers), the reference being RK4 at 4 steps per sample: for the
    deviation flight (the ideal truth's default) and RK4 at one step per sample."""
    from hums_sensors import SensorSet
    from hums_truth.integrate import held_noise_sigma, integrate
    from hums_truth.record import run_generators
    from hums_truth.rigid import deviation
    from hums_truth.rigid.hypotheses import deviation_maps, trimmed_rotor

    every = SensorSet.from_names(['tip', 'hub', 'accel'])
    n = 128
    rotor, trim = trimmed_rotor(params, fault, n)
    n_samples = n_revs * n
    w = np.stack([g.standard_normal((n_samples, 12)) for g in run_generators(7, n_runs, 0)]) \
        * held_noise_sigma(rotor.noise_sigma, n)
    x0 = np.repeat(trim.orbit[:1], n_runs, axis=0)
    ref = {s: integrate(rotor, x0, trim.controls, n_samples, n, noise=w, keep=every.measure,
                        substeps=s, method='kernel')[1] for s in (1, 4)}
    _, snap = deviation.fly(rotor, deviation_maps(params, fault, n), x0, n_samples,
                            np.broadcast_to(trim.controls, (n_runs, 4)), noise=w, keep_from=0,
                            store_states=False)
    dev = every.measure(snap).reshape(ref[4].shape)

    def err(z):
        return float((np.abs(z - ref[4]).max(axis=(0, 1)) / every.sigma).max())
    return {'runs': n_runs, 'reference': 'RK4, 4 steps per sample', 'deviation': err(dev),
            'rk4_one_step': err(ref[1])}


def elastic_deviation_accuracy(ep, crack, n_runs=20, n_revs=5):
    """deviation_accuracy's figures for the elastic truth (16 modes), hub loads and tip response."""
    from hums_sensors import SensorSet
    from hums_truth.elastic import deviation
    from hums_truth.elastic.hypotheses import role_modes
    from hums_truth.integrate import held_noise_sigma, integrate
    from hums_truth.record import run_generators

    n = 128
    rotor, trim, maps = deviation.deviation_maps(ep, crack, role_modes(ep, 'truth'), n,
                                                 ep.truth_structure)
    n_samples = n_revs * n
    w = np.stack([g.standard_normal((n_samples, 6)) for g in run_generators(7, n_runs, 0)]) \
        * held_noise_sigma(rotor.noise_sigma, n)
    x0 = np.repeat(trim.orbit[:1], n_runs, axis=0)
    out = {'runs': n_runs, 'reference': 'RK4, 4 steps per sample'}
    _, snap = deviation.fly(rotor, maps, x0, n_samples, trim.controls, noise=w, keep_from=0,
                            store_states=False)
    for name in ('hub', 'tip'):
        sensors = SensorSet.from_names([name])
        ref = {s: integrate(rotor, x0, trim.controls, n_samples, n, noise=w, keep=sensors.measure,
                            substeps=s, method='kernel')[1] for s in (1, 4)}
        dev = sensors.measure(snap).reshape(ref[4].shape)

        def err(z):
            return float((np.abs(z - ref[4]).max(axis=(0, 1)) / sensors.sigma).max())
        out[name] = {'deviation': err(dev), 'rk4_one_step': err(ref[1])}
    return out


def bench_elastic_truth(runs=150, n_revs=5, repeats=3, loop_runs=10):
    """The elastic truth (16 modes, exact structure, crack at x/R = 0.5, hub loads): rotor.py's
    numpy loop over samples (on `loop_runs` runs, scaled linearly) against fast_rotor's flight
    kernel on numba's threads and on one, side by side; then the goal's cell, `hums study cell
    --blade elastic --truth 0.5 --runs 150` (batches of 50, the 5-filter crack bank)."""
    import numba

    from hums_mmae.study.elastic import ElasticBankSetup, elastic_study_cell
    from hums_truth.elastic.threads import single_blas_thread
    from hums_truth.elastic.truth import simulate_truth

    setup = ElasticBankSetup()
    ep = setup.params()
    crack = setup.crack(ep, 0.5)
    threads = numba.get_num_threads()
    for method in ('loop', 'kernel', 'deviation'):   # trims, maps, kernels compiled or loaded
        simulate_truth(ep, crack, setup.sensors, n_runs=2, n_revs=1, seed=99, method=method)

    def simulate(method, n_runs):
        with single_blas_thread():
            simulate_truth(ep, crack, setup.sensors, n_runs=n_runs, n_revs=n_revs, seed=0,
                           method=method)

    def case(method, n_runs, n_threads=threads):
        return _truth_case(lambda: simulate(method, n_runs), n_runs, runs, repeats, n_threads)

    loop = case('loop', min(loop_runs, runs))
    kernel = case('kernel', runs)
    serial = case('kernel', runs, 1)
    # the default since: the deviation from the trimmed orbit (hums_truth.elastic.deviation)
    dev = case('deviation', runs)
    dev_serial = case('deviation', runs, 1)
    setup.bank()
    cells = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cell = elastic_study_cell(0.5, runs=runs, min_runs=runs, setup=setup)
        cells.append((time.perf_counter() - t0, cell['timing_s']))
    wall, timing = min(cells, key=lambda c: c[0])
    return {'loop': loop, 'kernel': kernel, 'kernel_one_thread': serial,
            'loop_over_kernel': loop['s_min'] / kernel['s_min'],
            'loop_over_kernel_cpu': loop['cpu_s_min'] / serial['cpu_s_min'],
            'threads_speedup': serial['s_min'] / kernel['s_min'],
            'deviation': dev, 'deviation_one_thread': dev_serial,
            'kernel_over_deviation': kernel['s_min'] / dev['s_min'],
            'kernel_over_deviation_cpu': serial['cpu_s_min'] / dev_serial['cpu_s_min'],
            'default_method': 'deviation',
            'accuracy_sensor_sigmas': elastic_deviation_accuracy(ep, crack),
            'crack_cell': {'runs': cell['n_runs'], 's_min': wall,
                           's_median': statistics.median(c[0] for c in cells), 'timing_s': timing}}
