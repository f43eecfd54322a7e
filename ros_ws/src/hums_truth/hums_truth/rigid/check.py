"""`hums model check`: the checks a rotor dynamicist runs before trusting the articulated model.

Per hypothesis (baseline and each fault at a level):
- rotating natural frequencies in vacuum, hub fixed, dampers off, at zero pitch (the fan-plot
  values: flap ~ sqrt(1 + 3e/2(R-e)), lag ~ sqrt(3e/2(R-e)), pitch ~ sqrt(k/I + 1) per rev),
  per blade (a fault changes only its own blade);
- Floquet multipliers of the coupled rotor-fuselage linear model about its own trim (all inside
  the unit circle = stable periodic orbit), each named by the states taking part in it
  (`floquet_modes`), the lag modes of the rotor on a locked hub for comparison, and the trim
  residual and thrust;
- the relative error of the linear model for a small perturbation over one revolution, against
  the nonlinear truth, for two perturbation sizes (it must be small and shrink with the size).
"""
from __future__ import annotations

import numpy as np

from hums_sensors import SensorSet

from ..linearize import _jacobians, _steps, linearize
from ..linearize import linearization_error as relative_linearization_error
from .faults import FAULT_NAMES, Fault
from .hypotheses import linear_model, trimmed_rotor
from .rotor import FLAP, LAG, PITCH, ArticulatedRotor
from .trim import solve_trim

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


_FUSELAGE_PARTS = ('fuselage translation x', 'fuselage translation y', 'fuselage heave',
                   'fuselage roll', 'fuselage pitch', 'fuselage yaw')
MODE_SHARE = 0.15   # a state group is named in a mode when it holds >= 15 % of its kinetic energy


def _energy_forms(rotor, mass_matrix) -> dict:
    """Hermitian kinetic-energy forms (on the free velocities) of each physical state group.

    The blades enter in multiblade form: with two blades, collective (b1 + b2)/2 and differential
    (b1 - b2)/2 (the only non-collective coordinate of a two-bladed rotor; in the fixed frame it
    is the cyclic motion, a 1/rev-modulated tilt or in-plane whirl). Weights: the diagonal of the
    mass matrix, m_ii |qd_i|^2; the blade pair m (|qd1 + qd2|^2 + |qd1 - qd2|^2) / 2."""
    index = {idx: j for j, idx in enumerate(rotor.free)}
    diag = np.real(np.diag(mass_matrix))
    n = rotor.n_free
    forms = {}
    for i, name in enumerate(_FUSELAGE_PARTS):
        if i in index:
            a = np.zeros((n, n))
            a[index[i], index[i]] = diag[index[i]]
            forms[name] = a
    for dof, (i1, i2) in (('flap', FLAP), ('lag', LAG), ('pitch', PITCH)):
        if i1 not in index:
            continue
        j1, j2 = index[i1], index[i2]
        m = 0.5 * (diag[j1] + diag[j2])
        for form, sign in (('collective', 1.0), ('differential', -1.0)):
            u = np.zeros(n)
            u[j1], u[j2] = 1.0, sign
            forms[f'blade {dof} {form}'] = 0.5 * m * np.outer(u, u)
    return forms


def mode_participation(forms: dict, velocity) -> dict:
    """Kinetic-energy share of each state group (_energy_forms) in one complex mode shape."""
    energy = {k: float(np.real(np.conj(velocity) @ a @ velocity)) for k, a in forms.items()}
    total = sum(energy.values()) or 1.0
    return {k: v / total for k, v in energy.items()}


def _split_degenerate(forms, vectors):
    """A repeated multiplier (two identical blades on a locked hub) has a 2-D eigenspace in which
    any combination is a mode: return the combinations of extreme collective share, i.e. the
    collective and the differential mode (eigenvectors of the collective energy form relative
    to the total one in that span)."""
    total = sum(forms.values())
    collective = sum(a for k, a in forms.items() if k.endswith('collective'))
    vh = vectors.conj().T
    _, coef = np.linalg.eig(np.linalg.solve(vh @ total @ vectors, vh @ collective @ vectors))
    return vectors @ coef


def floquet_modes(rotor, trim, lin) -> list:
    """The Floquet multipliers of `lin` (one per conjugate pair), largest first, each named.

    frequency_per_rev: the Floquet exponent's imaginary part is defined modulo 1/rev; the integer
    is taken from the nearest eigenvalue of the revolution-averaged F (the constant-coefficient
    approximation), so a flap mode reads ~1.04/rev, not 0.04. damping_ratio = -Re s / |s| with
    s = ln(mu) / T + i 2 pi k / T. mode: the state groups holding >= MODE_SHARE of the mode's
    kinetic energy at azimuth 0, largest first (mode_participation)."""
    omega = rotor.params.rotor_speed
    period = 2 * np.pi / omega
    mult, vecs = np.linalg.eig(lin.monodromy())
    mean_eig = np.linalg.eigvals(lin.f.mean(axis=0))
    _, snap = rotor.evaluate(trim.orbit[:1], np.zeros(1), trim.controls, snapshot=True)
    n = rotor.n_free
    forms = _energy_forms(rotor, snap['mass_matrix'][0])
    keep = [k for k in np.argsort(-np.abs(mult)) if mult[k].imag >= -1e-12 * abs(mult[k])]
    velocity = {k: vecs[n:, k] for k in keep}       # one of each conjugate pair
    for a, b in zip(keep, keep[1:]):
        if abs(mult[a] - mult[b]) < 1e-6 * abs(mult[a]):
            velocity[a], velocity[b] = _split_degenerate(forms, np.stack([velocity[a], velocity[b]], 1)).T
    out = []
    for k in keep:
        mu = mult[k]
        s = np.log(mu) / period
        near = mean_eig[np.argmin(np.abs(np.exp(mean_eig * period) - mu))]
        shift = np.round((abs(near.imag) - s.imag) / omega)
        s = complex(s.real, s.imag + shift * omega)
        share = mode_participation(forms, velocity[k])
        named = [name for name, v in sorted(share.items(), key=lambda kv: -kv[1]) if v >= MODE_SHARE]
        out.append({'multiplier': float(abs(mu)), 'frequency_per_rev': float(abs(s.imag) / omega),
                    'damping_ratio': float(-s.real / abs(s)) if abs(s) > 0 else 0.0,
                    'mode': ' + '.join(named[:3]),
                    'participation': {k2: round(float(v), 3) for k2, v in share.items() if v >= 0.01}})
    return out


def lag_modes(modes) -> list:
    """The modes whose largest share is a blade lag coordinate."""
    return [m for m in modes if m['mode'].startswith('blade lag')]


def hub_locked_modes(params, fault, samples_per_rev: int = 128) -> list:
    """Floquet modes of the rotor on a locked hub (fuselage held), trimmed on its own."""
    rotor = ArticulatedRotor(params, fault, locked=('fuselage',))
    trim = solve_trim(rotor, samples_per_rev)
    lin = linearize(rotor, trim, SensorSet.from_names(['tip']), 'zoh')
    return floquet_modes(rotor, trim, lin)


def linearization_error(rotor, trim, lin, size: float) -> float:
    """The linear model's relative error over one revolution (linearize.linearization_error)
    for a perturbation of relative size ``size``: angles ``size``, hub and lag states scaled."""
    direction = np.zeros(rotor.n_x)
    for j, idx in enumerate(rotor.free):
        direction[j] = 1.0 if idx >= 6 else (0.01 if idx < 3 else 0.001)
    direction[[j for j, idx in enumerate(rotor.free) if idx in (8, 11)]] = 0.1
    scale = np.concatenate([np.ones(rotor.n_free), np.full(rotor.n_free, 1.0 / rotor.params.rotor_speed)])
    return relative_linearization_error(rotor, trim, lin.phi, size * direction, scale)


def check_hypothesis(params, fault: Fault | None, samples_per_rev: int = 128) -> dict:
    rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
    tip = SensorSet.from_names(['tip'])
    lin = linear_model(params, fault, tip, samples_per_rev, 'zoh')
    exact = linearize(rotor, trim, tip, 'step_map')
    multipliers = lin.floquet_multipliers()
    modes = floquet_modes(rotor, trim, lin)
    locked = hub_locked_modes(params, fault, samples_per_rev)
    return {
        'hypothesis': 'baseline' if fault is None else fault.label(),
        'natural_frequency_per_rev': natural_frequencies(params, fault),
        'floquet_max_multiplier': float(np.max(np.abs(multipliers))),
        'floquet_max_multiplier_step_map': float(np.max(np.abs(exact.floquet_multipliers()))),
        'floquet_modes': modes,
        'lag_modes_hub_locked': lag_modes(locked),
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
