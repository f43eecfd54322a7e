"""Whole flights in one numba call (fast_eom.fly, integrate/realistic method='kernel') against
the Python loop over samples (method='loop', the reference), and the truth integrator's accuracy
against a halved and a quartered step (issue 17)."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth import fidelity as fid
from hums_truth.integrate import held_noise_sigma, integrate
from hums_truth.record import run_generators
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.hypotheses import trimmed_rotor
from hums_truth.rigid.rotor import ArticulatedRotor
from hums_truth.rigid.truth import simulate_truth

ALL = SensorSet.from_names(['tip', 'hub', 'accel'])


def _both(params, fault=None, sensors=ALL, **kw):
    loop = simulate_truth(params, fault, sensors, method='loop', **kw)
    kernel = simulate_truth(params, fault, sensors, method='kernel', **kw)
    return loop, kernel


@pytest.mark.parametrize('kw', [
    {'n_runs': 3, 'n_revs': 1, 'seed': 5},
    {'n_runs': 2, 'n_revs': 1, 'seed': 6, 'scatter': 0.05, 'settle_revs': 1},
    {'n_runs': 1, 'n_revs': 1, 'seed': 7, 'process_noise': False},
], ids=['noise', 'scatter-settle', 'one-run-no-noise'])
def test_ideal_truth_kernel_is_the_loop_bit_for_bit(params, kw):
    loop, kernel = _both(params, Fault('pitch_link', level=3), **kw)
    assert np.array_equal(loop.z, kernel.z) and np.array_equal(loop.z_clean, kernel.z_clean)
    assert np.array_equal(loop.t_s, kernel.t_s)


def test_kernel_states_serial_parallel_and_locked_groups(params, baseline):
    rotor, trim = baseline
    rng = np.random.default_rng(2)
    w = rng.standard_normal((5, 40, 12)) * rotor.noise_sigma
    x0 = np.repeat(trim.orbit[:1], 5, axis=0)
    a = integrate(rotor, x0, trim.controls, 40, 128, noise=w, method='loop')[0]
    b = integrate(rotor, x0, trim.controls, 40, 128, noise=w, method='kernel')[0]
    assert np.array_equal(a, b) and b.shape == (5, 41, rotor.n_x)
    dt = np.full(40, 2 * np.pi / (params.rotor_speed * 128))
    t = np.arange(40) * dt[0]
    serial, _ = rotor.fly(x0, t, dt, np.broadcast_to(trim.controls, (5, 4)), substeps=1, noise=w,
                          parallel=False)
    parallel, _ = rotor.fly(x0, t, dt, np.broadcast_to(trim.controls, (5, 4)), substeps=1,
                            noise=w, parallel=True)
    assert np.array_equal(serial, a) and np.array_equal(parallel, a)
    # a fixed shaft (fuselage locked): a state of 12, not 24
    locked = ArticulatedRotor(params, locked=('fuselage',))
    x = np.zeros((2, locked.n_x))
    x[:, 0] = 0.05
    ref = integrate(locked, x, trim.controls, 8, 128, method='loop')[0]
    new = integrate(locked, x, trim.controls, 8, 128, method='kernel')[0]
    assert np.array_equal(ref, new) and not np.allclose(new[:, -1], x)


def test_method_is_validated(params, baseline):
    rotor, trim = baseline
    with pytest.raises(ValueError, match="method = 'rk45'"):
        integrate(rotor, trim.orbit[:1], trim.controls, 2, 128, method='rk45')
    numpy_rotor = ArticulatedRotor(params, backend='numpy')
    with pytest.raises(ValueError, match="method 'kernel' needs"):
        integrate(numpy_rotor, trim.orbit[:1], trim.controls, 2, 128, method='kernel')
    # the numpy reference rotor flies the loop by default
    assert integrate(numpy_rotor, trim.orbit[:1], trim.controls, 1, 128)[0].shape == (1, 2, 24)


@pytest.mark.parametrize('spec, exact', [
    ('tolerances,damper_temperature,severity_spread,sensors', True),
    ('rotor_speed,flight_condition', True),
    ('turbulence', True),
    ('realistic', False),          # the dynamic inflow's 3x3 products are summed in another order
])
def test_realistic_kernel_is_the_loop(params, spec, exact):
    f = fid.truth_spec(spec)
    loop, kernel = _both(params, Fault('lag_damper', level=3), n_runs=3, n_revs=1, seed=8,
                         fidelity=f, aircraft=2, settle_revs=1)
    assert np.array_equal(loop.t_run_s, kernel.t_run_s)
    if exact:
        assert np.array_equal(loop.z, kernel.z)
    else:
        scale = np.abs(loop.z_clean).max(axis=(0, 1))
        assert np.all(np.abs(kernel.z_clean - loop.z_clean) <= 1e-10 * scale)
        assert not np.array_equal(loop.z, simulate_truth(
            params, Fault('lag_damper', level=3), ALL, n_runs=3, n_revs=1, seed=8,
            fidelity=fid.truth_spec('ideal')).z)


# The truth's step is one RK4 step per sample at 128 samples/rev (omega h = 0.22 for the 4.4/rev
# pitch mode). Measured against 4 steps per sample on 20 noisy runs of 5 revolutions, all sensors:
# at most 7.1e-5 sensor sigma (the halved step: 1.0e-5 sigma, RK4's h^4 within the spread of a
# held, piecewise-constant forcing). The bound below leaves a factor ~7 for other hypotheses.
TRUTH_STEP_ERROR_SIGMAS = 5e-4


@pytest.mark.parametrize('fault', [None, Fault('pitch_link', level=3), Fault('lag_damper', level=4)],
                         ids=['baseline', 'pitch_link-3', 'lag_damper-4'])
def test_truth_step_accuracy_against_halved_and_quartered_steps(params, fault):
    rotor, trim = trimmed_rotor(params, fault, 128)
    nb, n_samples = 6, 3 * 128
    gens = run_generators(1, nb, 0)
    w = np.stack([g.standard_normal((n_samples, 12)) for g in gens]) \
        * held_noise_sigma(rotor.noise_sigma, 128)
    x0 = np.repeat(trim.orbit[:1], nb, axis=0)
    z = {s: integrate(rotor, x0, trim.controls, n_samples, 128, noise=w, keep=ALL.measure,
                      substeps=s)[1] for s in (1, 2, 4)}
    err_step = np.abs(z[1] - z[4]).max(axis=(0, 1)) / ALL.sigma
    err_half = np.abs(z[2] - z[4]).max(axis=(0, 1)) / ALL.sigma
    assert err_step.max() < TRUTH_STEP_ERROR_SIGMAS
    # and it is RK4's convergence: halving the step cuts the error several times
    assert err_half.max() < 0.5 * err_step.max()
