"""Shared fixtures of the rotor-model tests: parameters and the trimmed hypotheses (cached)."""
import pytest

from hums_truth.params import RotorParams
from hums_truth.rigid.hypotheses import trimmed_rotor


@pytest.fixture(scope='session')
def params():
    return RotorParams.load()


@pytest.fixture(scope='session')
def baseline(params):
    """(rotor, trim) of the undamaged rotor at 128 samples/rev."""
    return trimmed_rotor(params, None, 128)
