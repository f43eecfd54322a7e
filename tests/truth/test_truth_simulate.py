"""Truth simulation: reproducible seeds, batch independence, noise-free runs stay on the orbit."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.rigid.signatures import trimmed_output
from hums_truth.rigid.truth import simulate_truth

TIP = SensorSet.from_names(['tip'], noise={'tip': 1e-3})


def test_same_seed_same_data_and_runs_independent_of_batch(params):
    a = simulate_truth(params, None, TIP, n_runs=3, n_revs=1, seed=5)
    b = simulate_truth(params, None, TIP, n_runs=3, n_revs=1, seed=5)
    c = simulate_truth(params, None, TIP, n_runs=1, n_revs=1, seed=5, first_run=2)
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_allclose(a.z[2], c.z[0], rtol=0, atol=1e-12)
    assert not np.allclose(a.z[0], a.z[1])


def test_noise_free_truth_repeats_its_trimmed_orbit(params):
    rec = simulate_truth(params, None, TIP, n_runs=1, n_revs=2, seed=0, process_noise=False)
    expected = trimmed_output(params, None, TIP)
    np.testing.assert_allclose(rec.z_clean[0, :128], expected, atol=1e-9)
    np.testing.assert_allclose(rec.z_clean[0, 128:], expected, atol=1e-8)
    assert np.std(rec.z[0] - rec.z_clean[0]) == pytest.approx(1e-3, rel=0.1)


def test_process_noise_moves_the_blades(params):
    rec = simulate_truth(params, None, TIP, n_runs=2, n_revs=1, seed=0)
    deviation = rec.z_clean - trimmed_output(params, None, TIP)[None]
    assert 1e-5 < np.abs(deviation).max() < 5e-2
    assert rec.phase[0] == 0 and rec.phase[127] == 127


def test_scatter_validation(params):
    with pytest.raises(ValueError, match='scatter'):
        simulate_truth(params, None, TIP, n_runs=1, n_revs=1, scatter=0.5)
