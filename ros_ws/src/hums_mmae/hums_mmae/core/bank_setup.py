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

Calibration (`calibration_path`, core/calibration.py, docs/calibration.md): every hypothesis's
periodic output becomes the aircraft's calibrated healthy output plus that hypothesis's
model-predicted change from the nominal baseline, y*_j,cal = y_cal + (y*_j - y*_0), and the
calibration's noise scales multiply the two above. The periodic Riccati solutions do not depend
on y0, so a calibrated bank shares them with an uncalibrated one of the same noise.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import numpy as np

from hums_mmae.core import tacho
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.calibration import Calibration, CalibrationMismatchError
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.model import DiscreteModel
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import FAULT_NAMES, Fault
from hums_truth.rigid.hypotheses import (
    bank_hypotheses,
    hypothesis_name,
    linear_model,
    rotor_speed_input_matrices,
)

KNOWN_INPUTS = ('none', 'rotor_speed')


def discrete_model(lin, process_noise_scale: float = 1.0,
                   measurement_noise_scale: float = 1.0, speed_inputs=None) -> DiscreteModel:
    """hums_mmae.DiscreteModel of one linearized hypothesis (see module docstring);
    speed_inputs: its rotor-speed input matrices (b, d) (E16), or None."""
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
    inputs = {} if speed_inputs is None else {
        'inputs': tacho.INPUT_NAMES, 'b': speed_inputs[0], 'd': speed_inputs[1]}
    return DiscreteModel(name=lin.name, channels=tuple(lin.channels), phi=lin.phi,
                         c=np.zeros((n_ph, n)), qd=qd, h=lin.h, y0=lin.y_trim, r=r, s=s,
                         x0=np.zeros(n), p0=qd.sum(axis=0) + 1e-12 * np.eye(n), **inputs)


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
    calibration_path: str | None = None
    # E16: 'rotor_speed' = the filters take the tacho-measured rotor-speed deviation from the
    # flight's regime speed (exponential average, time constant regime_time_constant_s) and
    # its rate as known inputs; 'none' = they assume the design speed (the paper's filters)
    known_inputs: str = 'none'
    regime_time_constant_s: float | None = tacho.DEFAULT_REGIME_TIME_CONSTANT_S
    # where the speed and its rate come from (core/tacho.py): the 1/rev pulses, or the
    # phase-locked sample clock (N per revolution: far less lag at the governor's frequency)
    speed_source: str = 'sample_clock'

    def __post_init__(self):
        if self.known_inputs not in KNOWN_INPUTS:
            raise ParameterError(f'known_inputs {self.known_inputs!r}: use one of {KNOWN_INPUTS}')
        if self.speed_source not in tacho.SPEED_SOURCES:
            raise ParameterError(f'speed_source {self.speed_source!r}: use one of '
                                 f'{tacho.SPEED_SOURCES}')

    def hypotheses(self):
        return bank_hypotheses(self.level, self.severities)

    @property
    def names(self) -> tuple:
        return tuple(hypothesis_name(f) for f in self.hypotheses())

    def params(self) -> RotorParams:
        return RotorParams.load(self.params_path)

    def linear_models(self, params=None):
        params = self.params() if params is None else params
        return [linear_model(params, f, self.sensors, self.samples_per_rev, self.discretization)
                for f in self.hypotheses()]

    def speed_inputs(self, params=None):
        """Per hypothesis its rotor-speed input matrices (b, d) (E16), or Nones without."""
        if self.known_inputs == 'none':
            return [None] * len(self.hypotheses())
        params = self.params() if params is None else params
        return [rotor_speed_input_matrices(params, f, self.sensors, self.samples_per_rev,
                                           self.discretization) for f in self.hypotheses()]

    def inputs_from_record(self, rec, params=None):
        """u (runs, samples, 2) of a truth record from its tacho pulses alone (E16,
        core/tacho.py), never from the truth's rotor speed; None without known inputs."""
        if self.known_inputs == 'none':
            return None
        design = (self.params() if params is None else params).rotor_speed
        pulses_ns = np.round(rec.tacho_pulses() * 1e9).astype(np.int64)
        samples_ns = np.round(rec.sample_times() * 1e9).astype(np.int64)
        return np.stack([tacho.tacho_inputs(p, t, design, self.regime_time_constant_s,
                                            self.speed_source, self.samples_per_rev)
                         for p, t in zip(pulses_ns, samples_ns)])

    def calibration(self, params=None) -> Calibration | None:
        """The calibration of `calibration_path`, checked against this bank (None without one);
        CalibrationMismatchError names what differs."""
        if not self.calibration_path:
            return None
        cal = Calibration.load(self.calibration_path)
        cal.check_matches(self.sensors.channels, self.sensors.sigma, self.samples_per_rev,
                          rotor_params_hash(self.params() if params is None else params),
                          source=f'calibration {self.calibration_path}')
        made_for = cal.provenance.get('known_inputs', 'none')
        if made_for != self.known_inputs:
            raise CalibrationMismatchError(
                f'calibration {self.calibration_path} was made for a bank with known inputs '
                f'{made_for!r}, this bank has {self.known_inputs!r}: its noise scales whiten '
                f'that bank\'s innovations, not this one\'s (--known-inputs)')
        return cal

    def noise_scales(self, cal: Calibration | None = None) -> tuple:
        """(Q_w sigma scale, R sigma scale) of the filters: the set-up's times the calibration's."""
        if cal is None:
            return self.process_noise_scale, self.measurement_noise_scale
        return (self.process_noise_scale * cal.process_noise_scale,
                self.measurement_noise_scale * cal.measurement_noise_scale)

    def models(self):
        params = self.params()
        cal = self.calibration(params)
        q_scale, r_scale = self.noise_scales(cal)
        lins = self.linear_models(params)
        models = [discrete_model(lin, q_scale, r_scale, speed)
                  for lin, speed in zip(lins, self.speed_inputs(params))]
        if cal is None:
            return models
        y_nominal = models[0].y0          # hypothesis 0 is the baseline (bank_hypotheses)
        return [dataclasses.replace(m, y0=cal.calibrated_y0(m.y0, y_nominal)) for m in models]

    def baseline_model_factory(self, params=None):
        """(nominal baseline model, model_for(q, r)): what core.calibration.calibrate needs."""
        lin, speed = self.linear_models(params)[0], self.speed_inputs(params)[0]
        return (discrete_model(lin, self.process_noise_scale, self.measurement_noise_scale, speed),
                lambda q, r: discrete_model(lin, self.process_noise_scale * q,
                                            self.measurement_noise_scale * r, speed))

    def bank(self, gains: str = 'periodic') -> FilterBank:
        return FilterBank(self.models(), p_min=self.p_min, gains=gains)


def rotor_params_hash(params: RotorParams) -> str:
    """Content hash of the rotor parameters (a calibration is valid for one rotor only)."""
    text = json.dumps(dataclasses.asdict(params), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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
