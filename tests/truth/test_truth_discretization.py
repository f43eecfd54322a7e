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


def _steady_tip_std(lin, revs=12):
    """Per-channel std of the tip response to the held process noise at phase 0 (periodic
    steady state of P = Phi P Phi^T + Gamma Q Gamma^T, sensor noise excluded)."""
    q = np.diag(lin.noise_sigma ** 2)
    p = np.zeros(lin.phi.shape[1:])
    for _ in range(revs):
        for k in range(lin.samples_per_rev):
            p = lin.phi[k] @ p @ lin.phi[k].T + lin.gamma[k] @ q @ lin.gamma[k].T
    return np.sqrt(np.diag(lin.h[0] @ p @ lin.h[0].T))


def test_process_noise_is_a_spectral_density(params):
    """Issue 15: the held loads' sigma scales with sqrt(N), so their spectral density, and the
    rotor's response to them, does not change with the samples per revolution; at N = 128 the
    sigma is the parameter file's."""
    from hums_truth.integrate import held_noise_sigma
    from hums_truth.rigid.hypotheses import linear_model
    tip = SensorSet.from_names(['tip'])
    lin128 = linear_model(params, None, tip, 128)
    lin64 = linear_model(params, None, tip, 64)
    rotor, _ = trimmed_rotor(params, None, 128)
    np.testing.assert_allclose(lin128.noise_sigma, rotor.noise_sigma)
    np.testing.assert_allclose(lin64.noise_sigma, held_noise_sigma(rotor.noise_sigma, 64))
    # sigma^2 dt is the same at both samplings
    np.testing.assert_allclose(lin64.noise_sigma ** 2 * lin64.dt, lin128.noise_sigma ** 2 * lin128.dt)
    std64, std128 = _steady_tip_std(lin64), _steady_tip_std(lin128)
    # flap, lag and pitch of both blades respond alike (per-sample sigma would give sqrt(2) = 1.41)
    np.testing.assert_allclose(std64, std128, rtol=0.1)
