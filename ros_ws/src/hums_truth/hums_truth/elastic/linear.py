"""Periodic linear (filter) model of one elastic-rotor hypothesis about its own trim (E1-E5).

x = deviation of the modal state from the hypothesis's own trimmed orbit, w = the held
distributed loads (6), y = the sensors (hub loads):

    x' = F(t) x + G(t) w,      y_k = y*_k + H_k x_k + D_k w_k

F, G, H, D are central differences of the nonlinear rotor (rotor.py) and the sensor snapshot
along the orbit (hums_truth.linearize._jacobians, the rigid rotor's routine). The discrete forms
are the rigid rotor's (linearize.py): "zoh" (default; Phi = exp(F dt) with F at the middle of the
sample interval, Gamma = int exp(F s) ds G exactly by Van Loan's augmented exponential),
"first_order" (the paper's E4/E5) and "step_map" (Jacobians of the truth integrator's one-sample
map). The result is a hums_truth.linearize.LinearRotorModel, so hums_mmae.core.bank_setup.discrete_model
turns it into the bank's DiscreteModel unchanged.
"""
from __future__ import annotations

import numpy as np

from ..linearize import LinearRotorModel
from ..linearize import linearize as _linearize


def state_steps(rotor) -> np.ndarray:
    """Central-difference steps: modal displacements and rates (x Omega)."""
    return np.concatenate([np.full(2 * rotor.n, 1e-6), np.full(2 * rotor.n, 1e-6 * rotor.omega)])


def linearize(rotor, trim, sensors, discretization: str = 'zoh') -> LinearRotorModel:
    """Linear periodic model of `rotor` (ElasticRotor) about `trim` (ElasticTrim) for `sensors`:
    the rigid rotor's routine with the modal state's difference steps."""
    return _linearize(rotor, trim, sensors, discretization, x_step=state_steps(rotor))
