"""The elastic truth's fidelity (issue 13): only the installed-sensor effect applies to it."""
import numpy as np
import pytest

from hums_truth import fidelity as fid
from hums_truth.elastic.truth import ELASTIC_EFFECTS, simulate_truth


def test_sensor_effect_on_the_elastic_truth_is_scale_bias_and_outliers(ep, hub, tmp_path):
    import yaml
    doc = yaml.safe_load((fid.Path(fid.__file__).parent / 'data/articulated.yaml').read_text())
    doc['truth_fidelity']['sensors']['jitter_s'] = 0.0
    no_jitter = tmp_path / 'p.yaml'
    no_jitter.write_text(yaml.safe_dump(doc))
    f = fid.truth_spec('sensors', no_jitter)
    ideal = simulate_truth(ep, None, hub, n_runs=2, n_revs=1, seed=5)
    rec = simulate_truth(ep, None, hub, n_runs=2, n_revs=1, seed=5, fidelity=f, aircraft=3)
    scale, bias = fid.sensor_errors(hub, f, 3)
    # the same aircraft's calibration as on the rigid truth, applied to the elastic output
    np.testing.assert_allclose(rec.z_clean, ideal.z_clean * scale + bias, rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(scale - 1) <= f['sensors']['scale_hub']) and np.ptp(scale) > 0
    v_new, v_old = rec.z - rec.z_clean, ideal.z - ideal.z_clean
    same = np.isclose(v_new, v_old, rtol=1e-9, atol=1e-6)
    assert same.mean() > 0.99
    assert np.allclose(v_new[~same], f['sensors']['outlier_sigmas'] * v_old[~same])
    # the ideal spec is the ideal truth, bit for bit
    again = simulate_truth(ep, None, hub, n_runs=2, n_revs=1, seed=5, fidelity=fid.truth_spec('ideal'))
    assert np.array_equal(again.z, ideal.z)


@pytest.mark.parametrize('spec', ['realistic', 'tolerances', 'sensors,turbulence'])
def test_rotor_side_effects_are_refused_by_name(ep, hub, spec):
    assert ELASTIC_EFFECTS == ('sensors',)
    missing = [e for e in fid.truth_spec(spec).enabled if e != 'sensors']
    with pytest.raises(fid.FidelityError, match='not available on the elastic truth') as info:
        simulate_truth(ep, None, hub, n_runs=1, n_revs=1, fidelity=fid.truth_spec(spec))
    assert all(e in str(info.value) for e in missing)
    assert 'sensors' not in str(info.value).split(':')[0]


def test_a_flight_cache_gives_the_elastic_truth_back_bit_for_bit(ep, hub):
    """The ideal and the sensors-effect truth of one crack and seed share one flight (study case
    5's paired columns): from the cache, each record is bit for bit its uncached self."""
    from hums_truth.elastic.params import Crack
    from hums_truth.flights import FlightCache
    crack = Crack(0.3)
    f = fid.truth_spec('sensors')
    alone = [simulate_truth(ep, crack, hub, n_runs=2, n_revs=1, seed=9),
             simulate_truth(ep, crack, hub, n_runs=2, n_revs=1, seed=9, fidelity=f, aircraft=2)]
    cache = FlightCache()
    shared = [simulate_truth(ep, crack, hub, n_runs=2, n_revs=1, seed=9, flights=cache),
              simulate_truth(ep, crack, hub, n_runs=2, n_revs=1, seed=9, fidelity=f, aircraft=2,
                             flights=cache)]
    assert (cache.misses, cache.hits, len(cache)) == (1, 1, 1)   # flown once
    for a, b in zip(alone, shared):
        np.testing.assert_array_equal(a.z, b.z)
        np.testing.assert_array_equal(a.z_clean, b.z_clean)
    assert not np.array_equal(shared[0].z, shared[1].z)            # the sensors' errors differ
    other = simulate_truth(ep, crack, hub, n_runs=2, n_revs=1, seed=10, flights=cache)
    assert cache.misses == 2 and not np.array_equal(other.z_clean, shared[0].z_clean)
