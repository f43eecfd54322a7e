"""The elastic truth flown as its deviation from the trimmed orbit (elastic/deviation.py): its
accuracy against the reference integration (RK4 at 4 steps per sample), serial / parallel and
phases, the maps' checks, and simulate_truth's default."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.elastic import deviation
from hums_truth.elastic.hypotheses import role_modes, trimmed_rotor
from hums_truth.elastic.truth import simulate_truth
from hums_truth.integrate import held_noise_sigma, integrate
from hums_truth.record import run_generators

HUB = SensorSet.from_names(['hub'])
TIP = SensorSet.from_names(['tip'])
N = 128
# Measured (this draw, 4 runs x 2 revolutions, and 20 runs x 5, crack at x/R = 0.35): from RK4
# at 4 steps per sample the deviation step is 1.9-2.0e-4 hub-load sigma off, 2.8e-4 tip sigma
# (1 mm, 1 mrad): RK4 at one step per sample's error, to 1e-6 sigma (its Phi and Gamma are that
# RK4's one-sample map, REFERENCE_SUBSTEPS = 1). The bound is the rigid truth's (5e-4 sigma).
TRUTH_STEP_ERROR_SIGMAS = 5e-4


@pytest.fixture(scope='module')
def cracked(ep):
    crack = ep.default_crack(0.35)
    return (crack,) + deviation.deviation_maps(ep, crack, role_modes(ep, 'truth'), N,
                                               ep.truth_structure)


def _noise(rotor, n_runs, n_samples, seed=2):
    gens = run_generators(seed, n_runs, 0)
    return np.stack([g.standard_normal((n_samples, 6)) for g in gens]) \
        * held_noise_sigma(rotor.noise_sigma, N)


def test_elastic_deviation_accuracy_against_the_reference_integration(cracked):
    _, rotor, trim, maps = cracked
    n_runs, n_samples = 4, 2 * N
    w = _noise(rotor, n_runs, n_samples)
    x0 = np.repeat(trim.orbit[:1], n_runs, axis=0)
    for sensors in (HUB, TIP):
        ref = {s: integrate(rotor, x0, trim.controls, n_samples, N, noise=w,
                            keep=sensors.measure, substeps=s, method='kernel')[1] for s in (1, 4)}
        _, snap = deviation.fly(rotor, maps, x0, n_samples, trim.controls, noise=w, keep_from=0,
                                store_states=False)
        dev = sensors.measure(snap).reshape(ref[4].shape)
        err_dev = (np.abs(dev - ref[4]).max(axis=(0, 1)) / sensors.sigma).max()
        err_rk4 = (np.abs(ref[1] - ref[4]).max(axis=(0, 1)) / sensors.sigma).max()
        assert err_dev < TRUTH_STEP_ERROR_SIGMAS
        assert err_dev <= 2.0 * err_rk4 + 1e-6
        # the flights are not trivially close: the noise moves them by many sigma
        assert (np.abs(ref[4] - ref[4].mean(axis=(0, 1))).max(axis=(0, 1)) / sensors.sigma).max() > 1.0


def test_elastic_deviation_serial_parallel_phases(cracked):
    _, rotor, trim, maps = cracked
    w = _noise(rotor, 3, 30, seed=5)
    x0 = np.repeat(trim.orbit[:1], 3, axis=0)
    kw = {'noise': w, 'keep_from': 0}
    serial, s_snap = deviation.fly(rotor, maps, x0, 30, trim.controls, parallel=False, **kw)
    par, p_snap = deviation.fly(rotor, maps, x0, 30, trim.controls, parallel=True, **kw)
    assert np.array_equal(serial, par)
    assert all(np.array_equal(s_snap[k], p_snap[k]) for k in s_snap)
    first, _ = deviation.fly(rotor, maps, x0, 12, trim.controls, noise=w[:, :12])
    second, _ = deviation.fly(rotor, maps, first[:, -1], 18, trim.controls, noise=w[:, 12:],
                              first_phase=12)
    assert np.array_equal(second, serial[:, 12:])
    # without noise, on the orbit it stays there
    still, _ = deviation.fly(rotor, maps, trim.orbit[:1], N, trim.controls)
    assert np.abs(still[0] - trim.orbit).max() <= 1e-9 * np.abs(trim.orbit).max()


def test_elastic_deviation_refusals(ep, cracked):
    crack, rotor, trim, maps = cracked
    other_rotor, other_trim = trimmed_rotor(ep, None, role_modes(ep, 'truth'), N,
                                            ep.truth_structure)
    with pytest.raises(ValueError, match='not of this rotor'):
        deviation.fly(other_rotor, maps, other_trim.orbit[:1], 4, other_trim.controls)
    with pytest.raises(ValueError, match='x0 must be'):
        deviation.fly(rotor, maps, trim.orbit[:1, :7], 4, trim.controls)
    with pytest.raises(ValueError, match='noise must be'):
        deviation.fly(rotor, maps, trim.orbit[:1], 4, trim.controls, noise=np.zeros((1, 3, 6)))
    with pytest.raises(ValueError, match='no substeps'):
        simulate_truth(ep, crack, HUB, n_runs=1, n_revs=1, substeps=2, method='deviation')


def test_elastic_simulate_truth_defaults_to_the_deviation(ep, cracked):
    crack = cracked[0]
    kw = {'n_runs': 2, 'n_revs': 1, 'seed': 4}
    default = simulate_truth(ep, crack, HUB, **kw)
    assert np.array_equal(default.z, simulate_truth(ep, crack, HUB, method='deviation', **kw).z)
    rk4 = simulate_truth(ep, crack, HUB, method='kernel', **kw)
    assert not np.array_equal(default.z_clean, rk4.z_clean)
    assert (np.abs(default.z_clean - rk4.z_clean).max(axis=(0, 1)) / HUB.sigma).max() < 1e-4
