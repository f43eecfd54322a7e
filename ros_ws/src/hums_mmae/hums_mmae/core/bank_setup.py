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

from hums_mmae.core import gust as gusts
from hums_mmae.core import tacho
from hums_mmae.core.bank import FilterBank
from hums_mmae.core.calibration import Calibration, CalibrationMismatchError, CalibrationSet
from hums_mmae.core.errors import ParameterError
from hums_mmae.core.model import DiscreteModel
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import FAULT_NAMES, Fault
from hums_truth.rigid.hypotheses import (
    bank_hypotheses,
    hypothesis_name,
    inflow_input_matrices,
    linear_model,
    rotor_speed_input_matrices,
)

KNOWN_INPUTS = ('none', 'rotor_speed')


def discrete_model(lin, process_noise_scale: float = 1.0,
                   measurement_noise_scale: float = 1.0, speed_inputs=None,
                   gust_inputs=None, gust_shaping=None) -> DiscreteModel:
    """hums_mmae.DiscreteModel of one linearized hypothesis (see module docstring);
    speed_inputs: its rotor-speed input matrices (b, d) (E16), or None; gust_inputs: its
    inflow input matrices (b, d) (E17) and gust_shaping the gust's shaping filter (E18, core/
    gust.py) that augments it, or None."""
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
    model = DiscreteModel(name=lin.name, channels=tuple(lin.channels), phi=lin.phi,
                          c=np.zeros((n_ph, n)), qd=qd, h=lin.h, y0=lin.y_trim, r=r, s=s,
                          x0=np.zeros(n), p0=qd.sum(axis=0) + 1e-12 * np.eye(n), **inputs)
    if gust_shaping is None:
        return model
    return gusts.augment(model, gust_inputs[0], gust_inputs[1], gust_shaping)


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
    # the flight regime whose baseline the bank uses, of a calibration file of several regimes
    # (core/regimes.py); None: the file's only one. A file of several regimes without a regime
    # is refused: which baseline is right depends on the run's flight state (select_regime)
    regime: str | None = None
    # E18: 'dryden' = every filter is augmented with the gust's shaping states, of intensity
    # gust_sigma_w [m/s] and scale gust_length_m [m] (both given, or both learnt by the
    # calibration: None takes the calibration's); 'none' = gusts are white held loads
    gust_model: str = 'none'
    gust_sigma_w: float | None = None
    gust_length_m: float | None = None
    # E30 (core/warm_start.py): each run's filters start from their forced response to the
    # known inputs of the warm_start_revs revolutions before it (0: from x0 = 0, the paper's);
    # needs known_inputs. A calibration records it: its noise scales whiten that start's bank
    warm_start_revs: int = 0
    # the single run's verdict (core/decisions.py): 'argmax' (E10, E11 on the last revolution,
    # the paper's) or 'evidence' (E31: the run's log-likelihood ratios standardised by their
    # healthy statistics, learnt by the calibration, thresholded at design_p_fa) or
    # 'innovation_tsa' (E36, E37: detection on the TSA of the baseline's innovations, the
    # nearest signature named; core/innovation_decision.py; the study's cells and the MMAE node,
    # its run average kept as a running sum: core/innovation_average.py)
    decision: str = 'argmax'
    design_p_fa: float = 0.05

    # fields added later: left out of study/cells.setup_key at these defaults, so the cells and
    # calibrations cached before keep their keys
    LATER_FIELDS = {'warm_start_revs': 0, 'decision': 'argmax', 'design_p_fa': 0.05}

    def __post_init__(self):
        from hums_mmae.core.decisions import DECISIONS
        if not (isinstance(self.warm_start_revs, int) and self.warm_start_revs >= 0):
            raise ParameterError(f'warm_start_revs {self.warm_start_revs!r}: an integer >= 0')
        if self.warm_start_revs and self.known_inputs == 'none':
            raise ParameterError('warm_start_revs needs known inputs (the start is the forced '
                                 'response to them, E30): known_inputs rotor_speed')
        if self.decision not in DECISIONS:
            raise ParameterError(f'decision {self.decision!r}: use one of {DECISIONS}')
        if not 0.0 < self.design_p_fa < 1.0:
            raise ParameterError(f'design_p_fa {self.design_p_fa!r}: in (0, 1)')
        if self.known_inputs not in KNOWN_INPUTS:
            raise ParameterError(f'known_inputs {self.known_inputs!r}: use one of {KNOWN_INPUTS}')
        if self.gust_model not in gusts.GUST_MODELS:
            raise ParameterError(f'gust_model {self.gust_model!r}: use one of {gusts.GUST_MODELS}')
        if (self.gust_sigma_w is None) != (self.gust_length_m is None):
            raise ParameterError('gust_sigma_w and gust_length_m are given together (or both '
                                 'learnt by the calibration)')
        if self.gust_sigma_w is not None:
            gusts.GustModel(self.gust_sigma_w, self.gust_length_m)    # range check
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

    def history_from_record(self, rec, params=None):
        """u_history (runs, H N, 2) of a truth record: the known inputs of the warm_start_revs
        revolutions before each run, from its tacho pulses alone (E30); None without."""
        if not self.warm_start_revs:
            return None
        from hums_mmae.core import warm_start
        design = (self.params() if params is None else params).rotor_speed
        return np.stack([warm_start.history_inputs(p, self.warm_start_revs, self.samples_per_rev,
                                                   design, self.regime_time_constant_s,
                                                   self.speed_source)
                         for p in rec.tacho_pulses()])

    def history_from_stamps(self, pulses_ns, run_starts_ns, params=None):
        """(u_history (runs, H N, 2), h (runs,)) of runs of a live flight, as the MMAE node
        computes them (E30, core/warm_start.flight_history_inputs): from every tacho pulse the
        flight published (P,) and each run's first sample stamp (= its first pulse), integer
        ns; h the revolutions of history each run had (the flight's first run: 0, it starts
        from x0). None without the warm start."""
        if not self.warm_start_revs:
            return None
        from hums_mmae.core import warm_start
        design = (self.params() if params is None else params).rotor_speed
        got = [warm_start.flight_history_inputs(pulses_ns, t, self.warm_start_revs,
                                                self.samples_per_rev, design,
                                                self.regime_time_constant_s, self.speed_source)
               for t in np.asarray(run_starts_ns, dtype=np.int64).ravel()]
        n = self.warm_start_revs * self.samples_per_rev
        if not got:
            return np.empty((0, n, 2)), np.empty(0, dtype=int)
        return np.stack([u for u, _ in got]), np.array([h for _, h in got])

    def evidence_decision(self, cal: Calibration | None = None):
        """E31's learnt decision of this bank (core/decisions.EvidenceDecision), None for the
        argmax one; ParameterError when the calibration did not learn it. With decision
        'innovation_tsa', E37's (core/innovation_decision.InnovationTSADecision)."""
        if self.decision == 'argmax':
            return None
        from hums_mmae.core.decisions import EvidenceDecision
        learnt = None if cal is None else cal.evidence_decision
        if learnt is None:
            raise ParameterError(f"decision {self.decision!r} needs a calibration that learnt its "
                                 "healthy statistics (E31: hums calibrate with --decision "
                                 "evidence; E37: hums calibrate --decision innovation_tsa)")
        if self.decision == 'innovation_tsa':
            from hums_mmae.core.innovation_decision import InnovationTSADecision
            return InnovationTSADecision.from_dict(learnt)
        return dataclasses.replace(EvidenceDecision.from_dict(learnt),
                                   design_p_fa=self.design_p_fa)

    def calibration_set(self, params=None) -> CalibrationSet | None:
        """Every regime's calibration of `calibration_path`, checked against this bank (None
        without one); CalibrationMismatchError names what differs."""
        if not self.calibration_path:
            return None
        cal_set = CalibrationSet.load(self.calibration_path)
        self._check_calibration(cal_set.calibrations[0], params)
        return cal_set

    def select_regime(self, state, params=None):
        """(the set-up of the regime of a measured flight state, or None, RegimeSelection): the
        bank a run in that flight state is to be filtered with (core/regimes.py). Without a
        calibration, or with a file of one regime for every flight state, the set-up itself."""
        from hums_mmae.core.regimes import EVERY_FLIGHT_STATE, RegimeSelection
        cal_set = self.calibration_set(params)
        if cal_set is None:
            return self, RegimeSelection(0, EVERY_FLIGHT_STATE)
        cal, sel = cal_set.select(state)
        if cal is None:
            return None, sel
        if len(cal_set.calibrations) == 1:
            return self, sel
        return dataclasses.replace(self, regime=cal.regime.name), sel

    def inputs_from_stamps(self, pulses_ns, samples_ns, params=None):
        """u (runs, samples, 2) of a flight as the MMAE node computes it (E16, nodes/align.py
        KnownInputs): from every tacho pulse the flight published (P,) and each run's sample
        stamps (runs, samples), integer ns. Unlike ``inputs_from_record`` the history is the
        flight's own: nothing before its first pulse (u NaN over its first revolution) and,
        before run r, the flight's earlier runs, not run r's own pre-run history. None without
        known inputs."""
        if self.known_inputs == 'none':
            return None
        design = (self.params() if params is None else params).rotor_speed
        pulses = np.asarray(pulses_ns, dtype=np.int64)
        return np.stack([tacho.tacho_inputs(pulses, t, design, self.regime_time_constant_s,
                                            self.speed_source, self.samples_per_rev)
                         for t in np.asarray(samples_ns, dtype=np.int64)])

    def calibration(self, params=None) -> Calibration | None:
        """The calibration of `calibration_path` (its `regime`'s, of a file of several), checked
        against this bank (None without one); CalibrationMismatchError names what differs."""
        if not self.calibration_path:
            return None
        cal_set = CalibrationSet.load(self.calibration_path)
        if self.regime is not None:
            cal = cal_set.for_regime(self.regime)
        elif len(cal_set.calibrations) == 1:
            cal = cal_set.calibrations[0]
        else:
            raise CalibrationMismatchError(
                f'calibration {self.calibration_path} holds {len(cal_set.calibrations)} flight '
                f'regimes ({", ".join(cal_set.regime_names)}): a bank is for one regime '
                '(BankSetup regime), selected from the run\'s flight state')
        return self._check_calibration(cal, params)

    def _check_calibration(self, cal: Calibration, params=None) -> Calibration:
        cal.check_matches(self.sensors.channels, self.sensors.sigma, self.samples_per_rev,
                          rotor_params_hash(self.params() if params is None else params),
                          source=f'calibration {self.calibration_path}')
        made_for = cal.provenance.get('known_inputs', 'none')
        if made_for != self.known_inputs:
            raise CalibrationMismatchError(
                f'calibration {self.calibration_path} was made for a bank with known inputs '
                f'{made_for!r}, this bank has {self.known_inputs!r}: its noise scales whiten '
                f'that bank\'s innovations, not this one\'s (--known-inputs)')
        made_for = cal.provenance.get('warm_start_revs', 0)
        if made_for != self.warm_start_revs:
            raise CalibrationMismatchError(
                f'calibration {self.calibration_path} was made for a bank with warm_start_revs '
                f'{made_for!r}, this bank has {self.warm_start_revs!r}: its noise scales whiten '
                'that start\'s innovations (E30)')
        made_for = cal.provenance.get('gust_model', 'none')
        if made_for != self.gust_model:
            raise CalibrationMismatchError(
                f'calibration {self.calibration_path} was made for a bank with gust model '
                f'{made_for!r}, this bank has {self.gust_model!r}: its noise scales whiten that '
                'bank\'s innovations, not this one\'s (--gust-model)')
        return cal

    def noise_scales(self, cal: Calibration | None = None) -> tuple:
        """(Q_w sigma scale, R sigma scale) of the filters: the set-up's times the calibration's."""
        if cal is None:
            return self.process_noise_scale, self.measurement_noise_scale
        return (self.process_noise_scale * cal.process_noise_scale,
                self.measurement_noise_scale * cal.measurement_noise_scale)

    def gust(self, cal: Calibration | None = None) -> gusts.GustModel | None:
        """The filters' gust (E18): the set-up's own, else the calibration's; None without."""
        if self.gust_model == 'none':
            return None
        if self.gust_sigma_w is not None:
            return gusts.GustModel(self.gust_sigma_w, self.gust_length_m)
        learnt = None if cal is None else getattr(cal, 'gust', None)
        if learnt is None:
            raise ParameterError(
                "gust_model 'dryden' needs the gust's intensity and scale: a calibration that "
                "learnt them (hums calibrate with --gust-model dryden) or gust_sigma_w and "
                'gust_length_m')
        return gusts.GustModel.from_dict(learnt)

    def gust_shaping(self, gust: gusts.GustModel | None, params=None):
        """The gust's discrete shaping filter at this bank's sample interval (E18), or None."""
        if gust is None:
            return None
        params = self.params() if params is None else params
        return gusts.shaping(gust, params.flight_speed, params.radius, params.tip_speed,
                             2.0 * np.pi / (params.rotor_speed * self.samples_per_rev))

    def gust_inputs(self, params=None):
        """Per hypothesis its gust inflow input matrices (b, d) (E17), or Nones without."""
        if self.gust_model == 'none':
            return [None] * len(self.hypotheses())
        params = self.params() if params is None else params
        return [inflow_input_matrices(params, f, self.sensors, self.samples_per_rev)
                for f in self.hypotheses()]

    def linearize(self, params=None) -> None:
        """Trim and linearize every hypothesis with its input matrices (the model cache),
        without the filters, which may need a calibration (a learnt gust)."""
        params = self.params() if params is None else params
        self.linear_models(params)
        self.speed_inputs(params)
        self.gust_inputs(params)

    def models(self, calibration: Calibration | None = None):
        """Every hypothesis's DiscreteModel; calibration: that one instead of calibration_path's
        (the calibration learning E31's statistics with its own bank)."""
        params = self.params()
        cal = self.calibration(params) if calibration is None else calibration
        q_scale, r_scale = self.noise_scales(cal)
        lins = self.linear_models(params)
        shaping = self.gust_shaping(self.gust(cal), params)
        models = [discrete_model(lin, q_scale, r_scale, speed, gust_in, shaping)
                  for lin, speed, gust_in in zip(lins, self.speed_inputs(params),
                                                 self.gust_inputs(params))]
        if cal is None:
            return models
        y_nominal = models[0].y0          # hypothesis 0 is the baseline (bank_hypotheses)
        return [dataclasses.replace(m, y0=cal.calibrated_y0(m.y0, y_nominal)) for m in models]

    def baseline_model_factory(self, params=None):
        """(nominal baseline model, model_for(q, r)): what core.calibration.calibrate needs.
        With gust states whose intensity and scale the calibration is to learn, model_for also
        takes the gust: model_for(q, r, gust) (gust a core.gust.GustModel)."""
        params = self.params() if params is None else params
        lin, speed = self.linear_models(params)[0], self.speed_inputs(params)[0]
        gust_in = self.gust_inputs(params)[0]
        fixed = None if self.gust_model == 'none' or self.gust_sigma_w is None else self.gust()

        def model_for(q, r, gust=None):
            gust = fixed if gust is None else gust
            return discrete_model(lin, self.process_noise_scale * q,
                                  self.measurement_noise_scale * r, speed, gust_in,
                                  self.gust_shaping(gust, params))

        # the nominal model's y0 is y*_0 whatever its gust: the gust states change no output mean
        return discrete_model(lin, self.process_noise_scale, self.measurement_noise_scale,
                              speed), model_for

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
