"""Build the filter bank of the articulated rotor: hypotheses -> discrete models -> FilterBank.

The filter of hypothesis j uses its own linearization about its own trim (hums_truth), so the
bank sees, per phase k (E3, E2):

    x_{k+1} = Phi_k x_k + Gamma_k w_k,   z_k = y*_k + H_k x_k + D_k w_k + v_k

with w_k the held unmodelled loads (covariance Q_w = diag(sigma_w^2)) and v_k the sensor noise.
Hence qd = Gamma Q_w Gamma^T, r = R + D Q_w D^T and the cross-covariance s = Gamma Q_w D^T
(non-zero for hub loads and accelerometers, whose readings see the held loads directly).

Process-noise compensation: the filters' Q_w is the truth's times `process_noise_scale`^2
(default 1: the filters know the truth's turbulence level; raise it to cover unmodelled
blade-to-blade scatter, study case 7, or the realistic truth's model error, case 8), and their
sensor R the truth's times `measurement_noise_scale`^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.model import DiscreteModel
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import FAULT_NAMES, Fault
from hums_truth.rigid.hypotheses import bank_hypotheses, hypothesis_name, linear_model


def discrete_model(lin, process_noise_scale: float = 1.0,
                   measurement_noise_scale: float = 1.0) -> DiscreteModel:
    """hums_mmae.DiscreteModel of one linearized hypothesis (see module docstring)."""
    for name, value in (('process_noise_scale', process_noise_scale),
                        ('measurement_noise_scale', measurement_noise_scale)):
        if not (np.isfinite(value) and value > 0):
            raise ParameterError(f'{name} must be > 0, got {value!r}')
    q_w = np.diag((lin.noise_sigma * process_noise_scale) ** 2)
    gamma, d = lin.gamma, lin.d
    qd = gamma @ q_w @ np.swapaxes(gamma, 1, 2)
    r = (np.diag((lin.sensor_sigma * measurement_noise_scale) ** 2)[None]
         + d @ q_w @ np.swapaxes(d, 1, 2))
    s = gamma @ q_w @ np.swapaxes(d, 1, 2)
    n_ph, n = lin.phi.shape[:2]
    return DiscreteModel(name=lin.name, channels=tuple(lin.channels), phi=lin.phi,
                         c=np.zeros((n_ph, n)), qd=qd, h=lin.h, y0=lin.y_trim, r=r, s=s,
                         x0=np.zeros(n), p0=qd.sum(axis=0) + 1e-12 * np.eye(n))


@dataclass(frozen=True)
class BankSetup:
    """Everything that defines a bank; a Monte-Carlo cell, the MMAE node and `hums run` share it."""

    sensors: SensorSet
    level: int | None = 3
    severities: dict | None = None
    samples_per_rev: int = 128
    p_min: float = 5e-4
    process_noise_scale: float = 1.0
    discretization: str = 'zoh'
    measurement_noise_scale: float = 1.0
    params_path: str | None = None

    def hypotheses(self):
        return bank_hypotheses(self.level, self.severities)

    @property
    def names(self) -> tuple:
        return tuple(hypothesis_name(f) for f in self.hypotheses())

    def params(self) -> RotorParams:
        return RotorParams.load(self.params_path)

    def models(self):
        params = self.params()
        return [discrete_model(linear_model(params, f, self.sensors, self.samples_per_rev,
                                            self.discretization), self.process_noise_scale,
                               self.measurement_noise_scale)
                for f in self.hypotheses()]

    def bank(self, gains: str = 'periodic') -> FilterBank:
        return FilterBank(self.models(), p_min=self.p_min, gains=gains)


def true_fault(name: str, level: int | None = 3, severity: float | None = None,
               blade: int = 0) -> Fault | None:
    """The truth's fault from CLI-style arguments ('none' = undamaged)."""
    if name in (None, 'none', 'baseline'):
        return None
    if name not in FAULT_NAMES:
        raise ParameterError(f'unknown fault {name!r}; known: none, {", ".join(FAULT_NAMES)}')
    if severity is not None:
        return Fault(name, severity=severity, blade=blade)
    return Fault(name, level=level, blade=blade)
