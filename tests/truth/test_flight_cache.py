"""Flights shared between sensor sets (hums_truth.flights.FlightCache): a record read back from
the cache is bit for bit the uncached one, for the ideal and the realistic truth; the cache is
bounded and keys on everything the flight depends on."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth import fidelity as fid
from hums_truth.flights import ALL_GROUPS, FlightCache, channel_index
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

SETS = [SensorSet.from_names(['tip'], {'tip': 1e-3}), SensorSet.from_names(['hub']),
        SensorSet.from_names(['accel']), SensorSet.from_names(['hub', 'tip'], {'tip': 1e-2})]


def _same(a, b):
    assert np.array_equal(a.z, b.z) and np.array_equal(a.z_clean, b.z_clean)
    assert np.array_equal(a.t_s, b.t_s) and a.channels == b.channels and a.seeds == b.seeds
    assert (a.t_run_s is None) == (b.t_run_s is None)
    if a.t_run_s is not None:
        assert np.array_equal(a.t_run_s, b.t_run_s)


@pytest.mark.parametrize('truth', ['ideal', 'realistic', 'sensors,rotor_speed'])
def test_cached_records_are_the_uncached_ones(params, truth):
    fidelity = fid.truth_spec(truth)
    fault = Fault('lag_damper', level=2)
    kw = dict(n_runs=3, n_revs=1, seed=21, fidelity=fidelity, aircraft=1)
    cache = FlightCache()
    for sensors in SETS:
        _same(simulate_truth(params, fault, sensors, flights=cache, **kw),
              simulate_truth(params, fault, sensors, **kw))
    assert len(cache) == 1 and cache.misses == 1 and cache.hits == len(SETS) - 1
    # another seed, fault or aircraft is another flight
    simulate_truth(params, fault, SETS[0], flights=cache, **{**kw, 'seed': 22})
    simulate_truth(params, None, SETS[0], flights=cache, **kw)
    assert len(cache) == 3 and cache.hits == len(SETS) - 1


def test_scatter_flights_and_channel_index(params):
    cache = FlightCache()
    kw = dict(n_runs=2, n_revs=1, seed=4, scatter=0.05, settle_revs=1)
    for sensors in SETS[:2]:
        _same(simulate_truth(params, None, sensors, flights=cache, **kw),
              simulate_truth(params, None, sensors, **kw))
    assert cache.hits == 1
    idx = channel_index(SETS[3])
    assert [ALL_GROUPS.channels[i] for i in idx] == list(SETS[3].channels)


def test_cache_is_bounded_and_read_only():
    cache = FlightCache(max_bytes=3 * 800)
    for i in range(4):
        cache.put(str(i), np.zeros((10, 10)), np.zeros(0))
    assert len(cache) == 3 and cache.get('0') is None and cache.bytes == 2400
    clean, _ = cache.get('3')
    with pytest.raises(ValueError):
        clean[0, 0] = 1.0
    cache.put('big', np.zeros((100, 100)), np.zeros(0))     # larger than the bound: not kept
    assert cache.get('big') is None and len(cache) == 3
    with pytest.raises(ValueError, match='max_bytes'):
        FlightCache(max_bytes=-1)
    with pytest.raises(TypeError, match='cannot key'):
        FlightCache.key(object())
