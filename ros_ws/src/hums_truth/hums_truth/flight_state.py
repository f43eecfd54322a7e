"""The flight state a HUMS measures: indicated airspeed and a gross-weight estimate, per run.

A HUMS picks the baseline a run is compared with by the flight regime (hums_mmae/core/regimes.py),
and it knows the flight condition only through its own sensors, not the truth's parameters. The
truth therefore records, per run, the flight condition of the run's flight (rigid/realistic.py
flight_params: its gross weight and airspeed) as measured:

    indicated airspeed  IAS = V sqrt(rho / rho_0) + b_V + e_V          [kt]
    gross weight        W_est = W (1 + b_W + e_W),  W = fuselage + blades  [kg]

with b a per-aircraft bias (the air-data system's installed position error; the weight-and-
balance / estimator bias of the aircraft) and e a per-run error (the airspeed's fluctuation
over the acquisition, the estimator's scatter). Magnitudes, as uniform bias half-widths and
per-run standard deviations:
  airspeed b_V U(-1.5, 1.5) kt, e_V N(0, 0.5 kt): 14 CFR 29.1323 bounds a certified rotorcraft
    airspeed system's error at +-3 % or 5 kt (whichever is greater) over the speed range; a
    calibrated air-data computer with position-error correction is good to about 1-2 kt in
    cruise (the accuracy class of TSO-C106 air-data computers), which is the figure used here;
  weight b_W U(-1.5, 1.5) %, e_W N(0, 0.5 %): helicopter gross-weight estimators from flight
    data (regime-recognition / usage-monitoring literature) report errors of 1-2 % of gross
    weight; a fuel-burn-and-take-off-weight estimate is of the same order.
These are the installed sensors' errors: they apply with the `sensors` effect of the truth's
fidelity (fidelity.py); without it the HUMS reads the exact values (the ideal truth: the
design condition). Streams (fidelity.py's seeding rules, none of the existing ones disturbed):
per aircraft `aircraft_generator(aircraft, 3)`, per run `run_effect_generators(run seed, ...,
item 6)`.
"""
from __future__ import annotations

import numpy as np

from .fidelity import Fidelity, aircraft_generator, run_effect_generators

KNOT = 0.514444                 # m/s
SEA_LEVEL_DENSITY = 1.225       # kg/m^3, ISA: the airspeed indicator's calibration
AIRSPEED_BIAS_KT = 1.5          # per-aircraft bias half-width [kt]
AIRSPEED_NOISE_KT = 0.5         # per-run error standard deviation [kt]
WEIGHT_BIAS_FRACTION = 0.015    # per-aircraft bias half-width [-]
WEIGHT_NOISE_FRACTION = 0.005   # per-run error standard deviation [-]
_AC_FLIGHT_STATE = 3            # fidelity.aircraft_generator item (1, 2, 100+ are taken)
_RUN_FLIGHT_STATE = 6           # fidelity.run_effect_generators item (1..5 are taken)


def true_flight_state(params) -> tuple:
    """(indicated airspeed [kt], gross weight [kg]) of a flight's parameters."""
    ias = params.flight_speed * np.sqrt(params.air_density / SEA_LEVEL_DENSITY) / KNOT
    weight = params.fuselage_mass + params.blades * params.mass_per_length * params.blade_length
    return float(ias), float(weight)


def measured_flight_states(flight_params_of_run, fidelity: Fidelity | None, *, aircraft: int,
                           run_seed: int, first_run: int) -> dict:
    """Per run the measured and the true flight state: flight_params_of_run, a list of each
    run's flight parameters (runs,). Returns arrays (runs,): airspeed_kt, gross_weight_kg (as
    measured) and true_airspeed_kt, true_gross_weight_kg."""
    true = np.array([true_flight_state(p) for p in flight_params_of_run], dtype=float).reshape(-1, 2)
    n_runs = true.shape[0]
    measured = true.copy()
    if fidelity is not None and fidelity.on('sensors') and n_runs:
        bias = aircraft_generator(aircraft, _AC_FLIGHT_STATE).uniform(-1.0, 1.0, 2)
        gens = run_effect_generators(run_seed, n_runs, first_run, _RUN_FLIGHT_STATE)
        noise = np.stack([g.standard_normal(2) for g in gens])
        measured[:, 0] = true[:, 0] + AIRSPEED_BIAS_KT * bias[0] + AIRSPEED_NOISE_KT * noise[:, 0]
        measured[:, 1] = true[:, 1] * (1.0 + WEIGHT_BIAS_FRACTION * bias[1]
                                       + WEIGHT_NOISE_FRACTION * noise[:, 1])
    return {'airspeed_kt': measured[:, 0], 'gross_weight_kg': measured[:, 1],
            'true_airspeed_kt': true[:, 0], 'true_gross_weight_kg': true[:, 1]}
