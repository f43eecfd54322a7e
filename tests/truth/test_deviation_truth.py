"""The ideal truth flown as its deviation from the trimmed orbit (rigid/deviation.py): its
accuracy against the reference integration (RK4 at 4 steps per sample), that it keeps the
nonlinear terms, and its contract (phases, serial / parallel, bad arguments, the default of
simulate_truth)."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.integrate import held_noise_sigma, integrate
from hums_truth.record import run_generators
from hums_truth.rigid import deviation
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.hypotheses import deviation_maps, linear_model, trimmed_rotor
from hums_truth.rigid.truth import simulate_truth

ALL = SensorSet.from_names(['tip', 'hub', 'accel'])
N = 128
# Measured on 6 noisy runs of 3 revolutions, every sensor (this test's draw): the deviation step
# is at most 5.3e-5 sensor sigma from RK4 at 4 steps per sample, RK4 at one step per sample
# 7.4e-5 sigma. The bound is test_flight_kernel's for the RK4 truth (5e-4 sigma).
TRUTH_STEP_ERROR_SIGMAS = 5e-4


def _noise(rotor, n_runs, n_samples, seed=1):
    gens = run_generators(seed, n_runs, 0)
    return np.stack([g.standard_normal((n_samples, 12)) for g in gens]) \
        * held_noise_sigma(rotor.noise_sigma, N)


def _deviation_channels(params, fault, rotor, trim, x0, w, first_phase=0, **kw):
    maps = deviation_maps(params, fault, N)
    controls = np.broadcast_to(trim.controls, (x0.shape[0], 4))
    states, snap = deviation.fly(rotor, maps, x0, w.shape[1], controls, noise=w, keep_from=0,
                                 first_phase=first_phase, **kw)
    return states, ALL.measure(snap).reshape(x0.shape[0], w.shape[1], -1)


@pytest.mark.parametrize('fault', [None, Fault('pitch_link', level=3), Fault('lag_damper', level=4)],
                         ids=['baseline', 'pitch_link-3', 'lag_damper-4'])
def test_deviation_step_accuracy_against_the_reference_integration(params, fault):
    rotor, trim = trimmed_rotor(params, fault, N)
    w = _noise(rotor, 6, 3 * N)
    x0 = np.repeat(trim.orbit[:1], 6, axis=0)
    ref = {s: integrate(rotor, x0, trim.controls, 3 * N, N, noise=w, keep=ALL.measure,
                        substeps=s, method='kernel')[1] for s in (1, 4)}
    _, dev = _deviation_channels(params, fault, rotor, trim, x0, w)
    err_dev = np.abs(dev - ref[4]).max(axis=(0, 1)) / ALL.sigma
    err_rk4 = np.abs(ref[1] - ref[4]).max(axis=(0, 1)) / ALL.sigma
    assert err_dev.max() < TRUTH_STEP_ERROR_SIGMAS
    # no worse than the one-step RK4 the truth had, on every channel group's worst
    assert err_dev.max() <= 1.2 * err_rk4.max()
    # and the runs are not trivially close: the noise response is ~100 sigma
    assert np.abs(ref[4] - ref[4].mean(axis=(0, 1))).max() / ALL.sigma.min() > 10.0


def test_deviation_keeps_the_nonlinear_terms(params, baseline):
    """A large initial flap and lag deviation, 0.02 rad (the noise drives 3-5e-4 rad): the
    deviation flight follows the nonlinear reference over a revolution (measured: 0.30 % of the
    deviation, worst coordinate), the linear model's propagation of the same start does not
    (4.8 %). Holding the nonlinear term n over a sample costs accuracy in proportion to the
    deviation: 0.7 % at 0.05 rad (RK4 at one step per sample: 0.014 %)."""
    rotor, trim = baseline
    maps = deviation_maps(params, None, N)
    x0 = trim.orbit[:1].copy()
    x0[0, 6] += 0.02           # flap b1
    x0[0, 7] += 0.02           # lag b1
    ref, _ = integrate(rotor, x0, trim.controls, N, N, substeps=4, method='kernel')
    dev, _ = deviation.fly(rotor, maps, x0, N, trim.controls[None], store_states=True)
    # the same start propagated by the linear periodic model (the one-sample map's Jacobians)
    phi = linear_model(params, None, ALL, N, 'step_map').phi
    lin = np.empty_like(ref[0])
    lin[0] = x0[0]
    for k in range(N):
        lin[k + 1] = maps.x_orbit[k + 1] + phi[k] @ (lin[k] - maps.x_orbit[k])
    scale = np.abs(ref[0] - maps.x_orbit).max(axis=0)      # per coordinate

    def error(states):
        return (np.abs(states - ref[0]).max(axis=0) / scale).max()
    assert error(dev[0]) < 6e-3
    assert error(lin) > 8 * error(dev[0])


def test_deviation_stays_on_the_orbit_without_noise(params, baseline):
    rotor, trim = baseline
    maps = deviation_maps(params, None, N)
    states, _ = deviation.fly(rotor, maps, trim.orbit[:1], 2 * N, trim.controls[None])
    orbit = np.concatenate([trim.orbit[:N], trim.orbit[:N + 1]])
    assert np.abs(states[0] - orbit).max() <= 1e-9 * np.abs(orbit).max()


def test_deviation_phases_serial_parallel(params, baseline):
    """Two halves from the right phase are the whole flight, bit for bit; threads change nothing."""
    rotor, trim = baseline
    w = _noise(rotor, 3, 40, seed=4)
    x0 = np.repeat(trim.orbit[:1], 3, axis=0)
    whole, z_whole = _deviation_channels(params, None, rotor, trim, x0, w, parallel=False)
    first, z1 = _deviation_channels(params, None, rotor, trim, x0, w[:, :25], parallel=False)
    second, z2 = _deviation_channels(params, None, rotor, trim, first[:, -1], w[:, 25:],
                                     first_phase=25, parallel=False)
    assert np.array_equal(whole[:, 25:], second)
    assert np.array_equal(z_whole, np.concatenate([z1, z2], axis=1))
    par, z_par = _deviation_channels(params, None, rotor, trim, x0, w, parallel=True)
    assert np.array_equal(par, whole) and np.array_equal(z_par, z_whole)


def test_deviation_bad_arguments(params, baseline):
    rotor, trim = baseline
    maps = deviation_maps(params, None, N)
    with pytest.raises(ValueError, match='x0 must be'):
        deviation.fly(rotor, maps, trim.orbit[:1, :5], 4, trim.controls[None])
    other = deviation_maps(params, Fault('pitch_link', level=3), N)
    with pytest.raises(ValueError, match='not of this rotor'):
        deviation.fly(rotor, other, trim.orbit[:1], 4, trim.controls[None])
    with pytest.raises(ValueError, match='not of this rotor'):
        deviation.fly(rotor, maps, trim.orbit[:1], 4, trim.controls[None] + [[1e-3, 0, 0, 0]])
    with pytest.raises(ValueError, match='the same for every run'):
        deviation.fly(rotor, maps, trim.orbit[[0, 0]], 4,
                      trim.controls[None] + [[0, 0, 0, 0], [1e-3, 0, 0, 0]])
    with pytest.raises(ValueError, match='scatter'):
        simulate_truth(params, None, ALL, n_runs=1, n_revs=1, scatter=0.05, method='deviation')
    with pytest.raises(ValueError, match='use one of'):
        simulate_truth(params, None, ALL, n_runs=1, n_revs=1, method='euler')


def test_simulate_truth_default_integrators(params):
    """Without scatter the default is the deviation flight, with scatter RK4's kernel."""
    fault = Fault('pitch_link', level=3)
    kw = {'n_runs': 2, 'n_revs': 1, 'seed': 5}
    default = simulate_truth(params, fault, ALL, **kw)
    assert np.array_equal(default.z, simulate_truth(params, fault, ALL, method='deviation', **kw).z)
    rk4 = simulate_truth(params, fault, ALL, method='kernel', **kw)
    assert not np.array_equal(default.z_clean, rk4.z_clean)
    assert (np.abs(default.z_clean - rk4.z_clean).max(axis=(0, 1)) / ALL.sigma).max() < 1e-3
    kw.update(scatter=0.05, settle_revs=1)
    assert np.array_equal(simulate_truth(params, fault, ALL, **kw).z,
                          simulate_truth(params, fault, ALL, method='kernel', **kw).z)
