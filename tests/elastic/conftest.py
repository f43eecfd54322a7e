"""Shared fixtures of the elastic-rotor tests: parameters and the hub sensor set.

Trims and linear models are cached on disk (HUMS_CACHE_DIR, as the rigid-rotor tests), so only
the first run pays for them (about a minute on two cores)."""
import pytest

from hums_sensors import SensorSet
from hums_truth.elastic.params import ElasticParams


@pytest.fixture(scope='session')
def ep():
    return ElasticParams.load()


@pytest.fixture(scope='session')
def hub():
    return SensorSet.from_names(['hub'])
