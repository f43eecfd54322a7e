"""The numba backend of the truth equations (rigid/fast_eom.py) equals the numpy reference.

Random states near the trimmed orbit, with and without process noise, per-blade parameter
overrides, per-run trim loads, locked coordinate groups, B = 1 and B = 7; every snapshot field.
"""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.integrate import rk4_interval, sample_interval
from hums_truth.rigid import fast_eom
from hums_truth.rigid.faults import BLADE_PARAMETERS
from hums_truth.rigid.rotor import ArticulatedRotor
from hums_truth.rigid.truth import simulate_truth

RTOL = 1e-10
SNAPSHOT_FIELDS = ('flap', 'lag', 'elastic_pitch', 'tip_flap_displacement', 'tip_lag_displacement',
                   'tip_pitch', 'hub_wrench', 'fuselage_rotation', 'fuselage_acceleration',
                   'fuselage_angular_velocity', 'fuselage_angular_acceleration', 'mass_matrix')


def assert_same(fast, ref, what):
    """rtol 1e-10; atol 1e-12 of each column's (2-D) or the field's largest magnitude, for the
    entries that are rounding noise of a cancellation (zeros of the mass matrix, say)."""
    fast, ref = np.asarray(fast), np.asarray(ref)
    assert fast.shape == ref.shape, what
    assert np.all(np.isfinite(fast)), what
    scale = np.abs(ref).max(axis=0, keepdims=True) if ref.ndim == 2 else np.abs(ref).max()
    err = np.abs(fast - ref) - (RTOL * np.abs(ref) + 1e-12 * scale)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err[worst] <= 0.0, f'{what}: {fast[worst]!r} != {ref[worst]!r} at {worst}'


def pair(params, fault=None, trim_load=None, **kwargs):
    fast = ArticulatedRotor(params, fault, backend='numba', **kwargs)
    ref = ArticulatedRotor(params, fault, backend='numpy', **kwargs)
    if trim_load is not None:
        fast.trim_load = ref.trim_load = trim_load
    return fast, ref


def states_near_orbit(rotor, trim, rng, nb):
    """(x, t) of nb random phases of the orbit, perturbed; locked coordinates dropped."""
    k = rng.integers(0, trim.samples_per_rev, nb)
    x_full = trim.orbit[k] + 0.01 * rng.standard_normal((nb, trim.orbit.shape[1])) \
        * np.concatenate([np.ones(12), np.full(12, 30.0)])
    cols = np.concatenate([rotor.free, 12 + rotor.free])
    t = k * sample_interval(rotor, trim.samples_per_rev) + rng.uniform(-1e-3, 1e-3, nb)
    return x_full[:, cols], t


def compare(fast, ref, x, t, controls, w=None, blade=None):
    xd_fast = fast.evaluate(x, t, controls, w, blade)
    xd_ref = ref.evaluate(x, t, controls, w, blade)
    assert_same(xd_fast, xd_ref, 'xdot')
    xd_fast, snap_fast = fast.evaluate(x, t, controls, w, blade, snapshot=True)
    xd_ref, snap_ref = ref.evaluate(x, t, controls, w, blade, snapshot=True)
    assert_same(xd_fast, xd_ref, 'xdot (snapshot call)')
    assert set(snap_fast) == set(snap_ref) == set(SNAPSHOT_FIELDS)
    for name in SNAPSHOT_FIELDS:
        assert_same(snap_fast[name], snap_ref[name], name)


def test_default_backend_and_validation(params):
    assert ArticulatedRotor(params).backend == 'numba'
    assert ArticulatedRotor(params, backend='numpy').backend == 'numpy'
    with pytest.raises(ValueError, match='backend'):
        ArticulatedRotor(params, backend='fortran')
    rotor = ArticulatedRotor(params)
    with pytest.raises(ValueError, match='x must be'):
        rotor.evaluate(np.zeros((2, 5)), 0.0, np.zeros(4))


@pytest.mark.parametrize('nb', [1, 7])
@pytest.mark.parametrize('noise', [False, True])
def test_trimmed_rotor_near_orbit(params, baseline, nb, noise):
    rotor, trim = baseline
    fast, ref = pair(params, trim_load=rotor.trim_load.copy())
    rng = np.random.default_rng(nb + 10 * noise)
    x, t = states_near_orbit(fast, trim, rng, nb)
    w = rng.standard_normal((nb, 12)) * ref.noise_sigma * 3.0 if noise else None
    compare(fast, ref, x, t, trim.controls, w)


@pytest.mark.parametrize('nb', [1, 7])
def test_per_run_controls_blades_and_trim_loads(params, baseline, nb):
    """(B, 4) controls, per-blade overrides (B, 2) of every blade parameter, trim_load (B, 6)."""
    rotor, trim = baseline
    rng = np.random.default_rng(100 + nb)
    loads = rotor.trim_load[None] * (1.0 + 0.05 * rng.standard_normal((nb, 6)))
    fast, ref = pair(params, trim_load=loads)
    x, t = states_near_orbit(fast, trim, rng, nb)
    controls = trim.controls[None] + 0.01 * rng.standard_normal((nb, 4))
    blade = {name: ref.blade[name][None] * (1.0 + 0.2 * rng.uniform(-1, 1, (nb, 2)))
             for name in BLADE_PARAMETERS}
    w = rng.standard_normal((nb, 12)) * ref.noise_sigma
    compare(fast, ref, x, t, controls, w, blade)
    compare(fast, ref, x, t, controls, None, blade)


@pytest.mark.parametrize('locked', [('fuselage',), ('fuselage', 'lag', 'pitch'), ('lag',)])
def test_locked_groups(params, baseline, locked):
    rotor, trim = baseline
    fast, ref = pair(params, locked=locked, trim_load=rotor.trim_load.copy())
    rng = np.random.default_rng(len(locked))
    for nb in (1, 7):
        x, t = states_near_orbit(fast, trim, rng, nb)
        compare(fast, ref, x, t, trim.controls, rng.standard_normal((nb, 12)) * ref.noise_sigma)
        compare(fast, ref, x, t, trim.controls)


def test_uniform_inflow_without_pitch_aero_damping_and_a_fault(params, baseline):
    from hums_truth.rigid.faults import Fault
    rotor, trim = baseline
    other = params.replace(inflow='uniform', pitch_aero_damping=False, twist=-0.1)
    fast, ref = pair(other, Fault('moisture', level=5, blade=1), trim_load=rotor.trim_load.copy())
    rng = np.random.default_rng(7)
    x, t = states_near_orbit(fast, trim, rng, 7)
    compare(fast, ref, x, t, trim.controls, rng.standard_normal((7, 12)) * ref.noise_sigma)


def test_serial_and_parallel_kernels_agree_bitwise(params, baseline):
    rotor, trim = baseline
    rng = np.random.default_rng(3)
    x, t = states_near_orbit(rotor, trim, rng, 37)
    w = rng.standard_normal((37, 12)) * rotor.noise_sigma
    a, sa = fast_eom.evaluate(rotor, x, t, trim.controls, w, snapshot=True, parallel=False)
    b, sb = fast_eom.evaluate(rotor, x, t, trim.controls, w, snapshot=True, parallel=True)
    np.testing.assert_array_equal(a, b)
    for name in SNAPSHOT_FIELDS:
        np.testing.assert_array_equal(sa[name], sb[name])
    # a run does not depend on the batch it is computed in
    c = fast_eom.evaluate(rotor, x[5:6], t[5:6], trim.controls, w[5:6])
    np.testing.assert_array_equal(a[5:6], c)


def test_rk4_interval_and_truth_simulation_agree(params, baseline, monkeypatch):
    rotor, trim = baseline
    fast, ref = pair(params, trim_load=rotor.trim_load.copy())
    rng = np.random.default_rng(11)
    x, t = states_near_orbit(fast, trim, rng, 7)
    w = rng.standard_normal((7, 12)) * ref.noise_sigma
    dt = sample_interval(fast, 128)
    xa, sa = rk4_interval(fast, x, t, dt, trim.controls, w, snapshot=True)
    xb, sb = rk4_interval(ref, x, t, dt, trim.controls, w, snapshot=True)
    assert_same(xa, xb, 'rk4 step')
    assert_same(sa['hub_wrench'], sb['hub_wrench'], 'hub_wrench')
    # end to end: one noisy revolution of 3 runs with blade-to-blade scatter
    sensors = SensorSet.from_names(['tip', 'hub'])
    runs = {}
    for backend in ('numba', 'numpy'):
        monkeypatch.setenv('HUMS_EOM_BACKEND', backend)
        runs[backend] = simulate_truth(params, None, sensors, n_runs=3, n_revs=1, seed=4,
                                       scatter=0.05, settle_revs=0)
    monkeypatch.delenv('HUMS_EOM_BACKEND')
    z_fast, z_ref = runs['numba'].z_clean, runs['numpy'].z_clean
    scale = np.abs(z_ref).max(axis=(0, 1))
    assert np.all(np.abs(z_fast - z_ref) <= 1e-9 * np.abs(z_ref) + 1e-11 * scale)


def test_kernel_chooser_prefers_the_faster_and_explores():
    chooser = fast_eom._Chooser()
    nb = 150
    assert not chooser.pick(fast_eom.PARALLEL_MIN_BATCH - 1)
    if fast_eom.get_num_threads() < 2:
        assert not chooser.pick(nb)
        return
    assert chooser.pick(fast_eom.PARALLEL_ALWAYS_BATCH)
    chooser.warm = [True, True]

    def run(n, serial_cost, parallel_cost):
        picks = []
        for _ in range(n):
            par = chooser.pick(nb)
            picks.append(par)
            chooser.record(nb, par, nb * (parallel_cost if par else serial_cost))
        return picks

    picks = run(2, 3e-6, 30e-6)
    assert picks == [False, True]                    # nothing measured yet: each kernel once
    picks = run(3000, 3e-6, 30e-6)                   # a busy machine: the parallel one is slow
    assert 2 <= sum(picks) <= 5                      # tried again now and then, ever more rarely
    picks = run(4000, 3e-6, 1e-6)                    # the other core is free again
    assert picks[-100:] == [True] * 100


@pytest.mark.parametrize('rate', ['total', 'elastic'])
def test_pitch_damper_rate_variant_both_backends(params, baseline, rate):
    """Issue 15: pitch_damper_rate 'total' resists the bearing's whole rotation rate (swashplate
    command + elastic), 'elastic' the elastic rate alone. At a state with no elastic pitch rate
    the damper's moment is c x command rate for 'total' and zero for 'elastic'; both backends
    agree."""
    rotor, trim = baseline
    p = params.replace(pitch_damper_rate=rate)
    fast, ref = pair(p, trim_load=rotor.trim_load.copy())
    x, t = states_near_orbit(fast, trim, np.random.default_rng(3), 5)
    compare(fast, ref, x, t, trim.controls)
    x[:, [20, 23]] = 0.0                     # elastic pitch rates (qd of coordinates 8, 11)
    stiff = ArticulatedRotor(p.replace(pitch_damping=2 * p.pitch_damping), backend='numpy')
    stiff.trim_load = rotor.trim_load.copy()
    _, snap = ref.evaluate(x, t, trim.controls, snapshot=True)
    delta = stiff.evaluate(x, t, trim.controls) - ref.evaluate(x, t, trim.controls)
    # extra generalized force of the doubled damper on the pitch coordinates = M qdd difference
    extra = np.einsum('bij,bj->bi', snap['mass_matrix'], delta[:, 12:])[:, [8, 11]]
    omega = p.rotor_speed
    psi = omega * t[:, None] + np.pi * np.arange(2)
    command_rate = omega * (-trim.controls[1] * np.sin(psi) + trim.controls[2] * np.cos(psi))
    expected = -p.pitch_damping * command_rate if rate == 'total' else 0.0 * command_rate
    assert np.max(np.abs(extra - expected)) < 1e-6 * max(1.0, np.max(np.abs(expected)))
    if rate == 'total':      # ~2.8 rad/s cyclic command rate at 1/rev: a 28 N m moment at c = 10
        assert np.max(np.abs(command_rate)) > 2.0
