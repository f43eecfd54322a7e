"""The elastic truth's numba flight kernel (hums_truth.elastic.fast_rotor) against rotor.py's
numpy equations: derivative and snapshot per state, a whole flight against the Python loop over
samples, the small-angle sin / cos it uses, and its refusals (issue 17)."""
import numpy as np
import pytest

from hums_truth.elastic import fast_rotor
from hums_truth.elastic.hypotheses import role_modes, trimmed_rotor
from hums_truth.elastic.rotor import ElasticRotor
from hums_truth.elastic.truth import simulate_truth
from hums_truth.integrate import held_noise_sigma, integrate


@pytest.fixture(scope='module')
def cracked(ep):
    """The truth's rotor (16 modes, exact structure) with a crack on blade 1, and its trim."""
    return trimmed_rotor(ep, ep.default_crack(0.35), role_modes(ep, 'truth'), 128, ep.truth_structure)


def _states(rotor, trim, n, rng, spread=0.05):
    x = trim.orbit[rng.integers(0, len(trim.orbit), n)]
    return x * (1.0 + spread * rng.standard_normal(x.shape)) + 1e-4 * rng.standard_normal(x.shape)


@pytest.mark.parametrize('twist_scale', [1.0, 40.0], ids=['flight', 'large-twist-libm'])
def test_kernel_derivative_and_snapshot_are_the_numpy_equations(cracked, twist_scale):
    rotor, trim = cracked
    assert rotor.can_fly
    rng = np.random.default_rng(11)
    x = _states(rotor, trim, 9, rng) * twist_scale
    t = rng.uniform(0.0, 0.3, 9)
    controls = np.broadcast_to(trim.controls, (9, 4))
    w = rng.standard_normal((9, 6)) * held_noise_sigma(rotor.noise_sigma, 128)
    if twist_scale > 1.0:   # the kernel's libm branch: some |2 phi| beyond SMALL_ANGLE
        phi = rotor.op_phi.blocks[0] @ x[0, :rotor.n]
        assert np.abs(2.0 * phi).max() > fast_rotor.SMALL_ANGLE
    xdot, snap = fast_rotor.evaluate(rotor, x, t, controls, w, snapshot=True)
    ref, ref_snap = rotor.evaluate(x, t, controls, w, snapshot=True)
    np.testing.assert_allclose(xdot, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert set(snap) == set(ref_snap)
    for key, value in ref_snap.items():
        np.testing.assert_allclose(snap[key], value, rtol=0, atol=1e-12 * np.abs(value).max(),
                                   err_msg=key)
    assert np.array_equal(fast_rotor.evaluate(rotor, x, t, controls, None), fast_rotor.evaluate(
        rotor, x, t, controls, np.zeros((9, 6))))


def test_small_angle_sin_cos_is_libm_to_rounding():
    y = np.linspace(-fast_rotor.SMALL_ANGLE, fast_rotor.SMALL_ANGLE, 20001)
    c, s = np.array([fast_rotor._sincos_small(v) for v in y[::50]]).T
    np.testing.assert_allclose(c, np.cos(y[::50]), rtol=0, atol=2.3e-16)
    np.testing.assert_allclose(s, np.sin(y[::50]), rtol=0, atol=2.3e-16)


def test_kernel_flight_is_the_python_loop(ep, hub, cracked):
    rotor, trim = cracked
    rng = np.random.default_rng(3)
    n_runs, n_samples = 3, 96
    w = rng.standard_normal((n_runs, n_samples, 6)) * held_noise_sigma(rotor.noise_sigma, 128)
    x0 = _states(rotor, trim, n_runs, rng, spread=0.01)
    kernel = integrate(rotor, x0, trim.controls, n_samples, 128, noise=w, keep=hub.measure,
                       method='kernel')
    loop = integrate(rotor, x0, trim.controls, n_samples, 128, noise=w, keep=hub.measure,
                     method='loop')
    for a, b in zip(kernel, loop):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * np.abs(b).max())
    serial = fast_rotor.fly(rotor, x0, np.arange(n_samples) * 0.001, 0.001, trim.controls,
                            substeps=1, noise=w, keep_from=10, parallel=False)
    parallel = fast_rotor.fly(rotor, x0, np.arange(n_samples) * 0.001, 0.001, trim.controls,
                              substeps=1, noise=w, keep_from=10, parallel=True)
    assert np.array_equal(serial[0], parallel[0])
    assert all(np.array_equal(serial[1][k], parallel[1][k]) for k in serial[1])
    assert serial[1]['hub_wrench'].shape == (n_runs * (n_samples - 10), 6)


def test_truth_records_do_not_depend_on_the_batch(ep, hub):
    crack = ep.default_crack(0.55)
    one = simulate_truth(ep, crack, hub, n_runs=1, n_revs=1, seed=8, first_run=2)
    three = simulate_truth(ep, crack, hub, n_runs=3, n_revs=1, seed=8)
    assert np.array_equal(one.z[0], three.z[2])


def test_kernel_refusals(ep, cracked):
    rotor, trim = cracked
    second = ElasticRotor(ep, None, 6)
    assert not second.can_fly
    with pytest.raises(ValueError, match='exact'):
        second.fly(trim.orbit[:1], np.zeros(2), 0.001, trim.controls, substeps=1)
    with pytest.raises(ValueError, match='per-blade'):
        rotor.fly(trim.orbit[:1], np.zeros(2), 0.001, trim.controls, substeps=1,
                  blade={'lag_damping': np.ones((1, 2))})
    with pytest.raises(ValueError, match=r'noise must be \(B, T, 6\)'):
        rotor.fly(trim.orbit[:1], np.zeros(2), 0.001, trim.controls, substeps=1,
                  noise=np.zeros((1, 3, 6)))
    with pytest.raises(ValueError, match='x0 must be'):
        rotor.fly(trim.orbit[:1, :5], np.zeros(2), 0.001, trim.controls, substeps=1)
    with pytest.raises(FloatingPointError, match='diverged'):
        rotor.fly(np.full((1, rotor.n_x), np.nan), np.zeros(2), 0.001, trim.controls, substeps=1)
