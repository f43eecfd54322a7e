"""`hums model check`: the checks a rotor dynamicist runs before trusting the articulated model.

Per hypothesis (baseline and each fault at a level):
- rotating natural frequencies in vacuum, hub fixed, dampers off, at zero pitch (the fan-plot
  values: flap ~ sqrt(1 + 3e/2(R-e)), lag ~ sqrt(3e/2(R-e)), pitch ~ sqrt(k/I + 1) per rev),
  per blade (a fault changes only its own blade);
- Floquet multipliers of the coupled rotor-fuselage linear model about its own trim (all inside
  the unit circle = stable periodic orbit), and the trim residual and thrust;
- the relative error of the linear model for a small perturbation over one revolution, against
  the nonlinear truth, for two perturbation sizes (it must be small and shrink with the size).
"""
from __future__ import annotations

import numpy as np

from hums_sensors import SensorSet

from ..integrate import integrate
from ..linearize import _jacobians, _steps, linearize
from .faults import FAULT_NAMES, Fault
from .hypotheses import linear_model, trimmed_rotor
from .rotor import ArticulatedRotor

SPEC_RANGES = {'flap': (1.02, 1.06), 'lag': (0.2, 0.35), 'pitch': (3.0, 6.0)}


def natural_frequencies(params, fault=None) -> dict:
    """Rotating natural frequencies [/rev] of each blade, vacuum, hub fixed, undamped."""
    vac = params.replace(air_density=0.0, gravity=0.0, lag_damping=0.0, pitch_damping=0.0)
    rotor = ArticulatedRotor(vac, fault, locked=('fuselage',))
    x0 = np.zeros((1, rotor.n_x))
    f, _ = _jacobians(lambda x, w, t: rotor.evaluate(x, t, np.zeros(4)), x0, np.zeros((1, 12)),
                      np.zeros(1), _steps(rotor), np.ones(12))
    omega = params.rotor_speed
    out = {'flap': [0.0, 0.0], 'lag': [0.0, 0.0], 'pitch': [0.0, 0.0]}
    n = rotor.n_free
    # with the hub fixed the blades are uncoupled: each blade's (q, qdot) block is exact, and it
    # avoids mixing the two blades' equal frequencies in one degenerate eigenspace
    for blade in range(2):
        cols = [j for j, idx in enumerate(rotor.free) if 6 + 3 * blade <= idx < 9 + 3 * blade]
        idx = np.array(cols + [c + n for c in cols])
        eigval, eigvec = np.linalg.eig(f[0][np.ix_(idx, idx)])
        for lam, vec in zip(eigval, eigvec.T):
            if lam.imag <= 0:
                continue
            dof = int(np.argmax(np.abs(vec[:len(cols)])))   # dominant coordinate
            out[('flap', 'lag', 'pitch')[dof]][blade] = float(abs(lam) / omega)
    return out


def linearization_error(rotor, trim, lin, size: float) -> float:
    """max_k |x_nl - x* - x_lin| / max_k |x_nl - x*| over one revolution, scaled state norm."""
    n_ph = trim.samples_per_rev
    direction = np.zeros(rotor.n_x)
    for j, idx in enumerate(rotor.free):
        direction[j] = 1.0 if idx >= 6 else (0.01 if idx < 3 else 0.001)
    direction[[j for j, idx in enumerate(rotor.free) if idx in (8, 11)]] = 0.1
    delta0 = size * direction
    states, _ = integrate(rotor, trim.orbit[:1] + delta0, trim.controls, n_ph, n_ph)
    nonlinear = states[0] - trim.orbit
    linear = np.empty_like(nonlinear)
    linear[0] = delta0
    for k in range(n_ph):
        linear[k + 1] = lin.phi[k] @ linear[k]
    scale = np.concatenate([np.ones(rotor.n_free), np.full(rotor.n_free, 1.0 / rotor.params.rotor_speed)])
    return float(np.max(np.abs((nonlinear - linear) * scale)) / np.max(np.abs(nonlinear * scale)))


def check_hypothesis(params, fault: Fault | None, samples_per_rev: int = 128) -> dict:
    rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
    tip = SensorSet.from_names(['tip'])
    lin = linear_model(params, fault, tip, samples_per_rev, 'zoh')
    exact = linearize(rotor, trim, tip, 'step_map')
    multipliers = lin.floquet_multipliers()
    return {
        'hypothesis': 'baseline' if fault is None else fault.label(),
        'natural_frequency_per_rev': natural_frequencies(params, fault),
        'floquet_max_multiplier': float(np.max(np.abs(multipliers))),
        'floquet_max_multiplier_step_map': float(np.max(np.abs(exact.floquet_multipliers()))),
        'trim': trim.as_dict(),
        'trim_targets': {'lift_N': rotor.target_lift, 'propulsive_N': rotor.target_propulsive},
        'linearization_error': {f'{size:g}': linearization_error(rotor, trim, exact, size)
                                for size in (1e-2, 1e-3)},
        'linearization_error_zoh_1e-3': linearization_error(rotor, trim, lin, 1e-3),
    }


def model_check(params, level: int = 3, samples_per_rev: int = 128) -> dict:
    """The check for the baseline and every fault at `level`, with pass/fail against the spec."""
    results = [check_hypothesis(params, None, samples_per_rev)]
    results += [check_hypothesis(params, Fault(name, level=level), samples_per_rev)
                for name in FAULT_NAMES]
    failures = []
    for res in results:
        for dof, (low, high) in SPEC_RANGES.items():
            for b, value in enumerate(res['natural_frequency_per_rev'][dof]):
                if not low <= value <= high:
                    failures.append(f"{res['hypothesis']}: {dof} blade {b + 1} {value:.3f}/rev "
                                    f'outside {low}-{high}')
        if res['floquet_max_multiplier'] >= 1.0:
            failures.append(f"{res['hypothesis']}: unstable, Floquet |mult| {res['floquet_max_multiplier']:.4f}")
        if res['trim']['residual'] > 1e-6:
            failures.append(f"{res['hypothesis']}: trim residual {res['trim']['residual']:.2e}")
        err = res['linearization_error']
        if not (err['0.001'] < 0.05 and err['0.001'] < err['0.01']):
            failures.append(f"{res['hypothesis']}: linearization error {err}")
    return {'samples_per_rev': samples_per_rev, 'level': level, 'hypotheses': results,
            'spec_ranges': SPEC_RANGES, 'passed': not failures, 'failures': failures}
