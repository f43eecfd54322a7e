"""Hub loads in the fixed frame: only even harmonics with identical blades; faults add 1/rev."""
import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.harmonics import harmonic_amplitudes
from hums_truth.rigid.faults import FAULT_NAMES, Fault
from hums_truth.rigid.signatures import trimmed_output

HUB = SensorSet.from_names(['hub'])


def odd_to_even(signal):
    amp = harmonic_amplitudes(signal, 6)
    return amp[[1, 3, 5]].max(axis=0), amp[[2, 4, 6]].max(axis=0)


def test_identical_blades_give_only_even_harmonics(params):
    odd, even = odd_to_even(trimmed_output(params, None, HUB))
    scale = np.array([1e3, 1e3, 1e3, 1e3, 1e3, 1e3])
    assert np.all(odd < 1e-6 * np.maximum(even, scale)), (odd, even)


@pytest.mark.parametrize('name', FAULT_NAMES)
def test_one_blade_fault_makes_one_per_rev_appear(params, name):
    amp = harmonic_amplitudes(trimmed_output(params, Fault(name, level=1), HUB), 2)
    assert amp[1].max() > 10.0        # N or N m: far above the ~1e-9 of the symmetric rotor
