"""E4/E5 discretization: exact zero-order hold and the paper's first-order form converge together
as the sample interval shrinks; the ZOH model matches the integrator's exact step Jacobians."""
import dataclasses

import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.linearize import linearize
from hums_truth.rigid.hypotheses import trimmed_rotor

TIP = SensorSet.from_names(['tip'])


@pytest.fixture(scope='module')
def fine(params):
    return trimmed_rotor(params, None, 256)


def subsampled(trim, n):
    step = trim.samples_per_rev // n
    return dataclasses.replace(trim, orbit=trim.orbit[::step], samples_per_rev=n)


def test_zoh_and_first_order_agree_as_dt_shrinks(fine):
    rotor, trim = fine
    gaps, gamma_gaps = [], []
    for n in (64, 128, 256):
        t = subsampled(trim, n)
        zoh, first = linearize(rotor, t, TIP, 'zoh'), linearize(rotor, t, TIP, 'first_order')
        gaps.append(np.abs(zoh.phi - first.phi).max())
        gamma_gaps.append(np.abs(zoh.gamma - first.gamma).max() / np.abs(zoh.gamma).max())
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[1] / gaps[2] > 1.6 and gamma_gaps[1] / gamma_gaps[2] > 1.6   # ~ first order in dt
    assert gamma_gaps[2] < 0.05


def test_zoh_close_to_exact_step_jacobians(baseline):
    rotor, trim = baseline
    zoh, exact = linearize(rotor, trim, TIP, 'zoh'), linearize(rotor, trim, TIP, 'step_map')
    assert np.abs(zoh.phi - exact.phi).max() < 1e-3 * np.abs(exact.phi).max()
    assert np.abs(zoh.floquet_multipliers()).max() == pytest.approx(
        np.abs(exact.floquet_multipliers()).max(), abs=1e-3)
