"""`hums model check --blade elastic`: the checks a rotor dynamicist runs on the elastic blade.

1. Non-rotating cantilever (no twist, no pitch): FE flap, lag and torsion frequencies against
   the closed forms (beam.cantilever_bending / cantilever_torsion).
2. Rotating blade (no twist, no pitch): FE flap frequencies against Southwell's estimate
   omega^2 = omega_0^2 + K Omega^2 (K from Rayleigh's quotient with the non-rotating shape,
   textbook K_1 = 1.193), lag against omega_0^2 + (K - 1) Omega^2, torsion against
   omega_0^2 + (k_c^2 - k_f^2)/(k_c^2 + k_f^2) Omega^2 (propeller moment; exact for a uniform
   blade, so there the difference is the FE error). Southwell's bending value is an upper bound
   (Rayleigh); for this soft blade (omega_0 = 0.13/rev) the first flap mode is 5.5 % below it,
   because the rotating mode shape is far from the non-rotating one; the FE values match
   Hodges & Rutkowski's (1981) exact rotating-beam table (tests/elastic).
3. Convergence of the first rotating frequencies with mesh refinement.
4. The blade's rotating modes at the reference collective (the modal basis), with the crack.
5. Trim of the truth-fidelity model; Floquet multipliers of the filter model (and, unless
   quick, of the truth-size linearization); linearization error of the filter model.
6. Modal truncation: trimmed hub loads of the filters' mode count against the truth's (and
   the truth's against a 24-mode model unless quick), the crack signature with both, and the
   steady-state hub-load scatter under process noise of the filter and truth linear models
   (the deviation dynamics the filters carry).
7. The crack-location to element map of the mesh.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from hums_sensors import SensorSet

from ..harmonics import harmonic_amplitudes
from ..integrate import sample_interval
from ..linearize import linearization_error as relative_linearization_error
from .beam import SOUTHWELL_TEXTBOOK, Mesh, cantilever_bending, cantilever_torsion, southwell_coefficient
from .blade import BladeStructure
from .hypotheses import check_hypothesis_mesh, linear_model, make_rotor, reference_output, trimmed_rotor
from .params import ElasticParams
from .rotor import ElasticRotor
from .threads import single_blas_thread
from .trim import solve_trim

TOL_CLOSED_FORM = 1e-2        # relative, first three of each kind, 21 elements (bending: Hermite
                              #   cubics, ~1e-5; torsion: linear elements, O(h^2): 0.02/0.2/0.6 %)
TOL_SOUTHWELL = 0.06          # FE below Southwell's upper bound by at most this (first flap 5.5 %)
TOL_MESH = 5e-3               # 21 against 42 elements, first six rotating frequencies
TOL_SIGNATURE = 0.1           # crack signature, filter modes vs truth modes, relative rms
TOL_SCATTER = 0.15            # hub-load std under process noise, filter vs truth linear model


def _by_kind(modes, kind, count):
    out = []
    for k in range(1, count + 1):
        label = f'{kind} {k}'
        out.append(float(modes.omega[modes.labels.index(label)]) if label in modes.labels else np.nan)
    return out


def cantilever_check(ep: ElasticParams, n_elements: int | None = None) -> dict:
    """Non-rotating, untwisted, zero pitch: FE vs closed form [rad/s]."""
    st = BladeStructure(ep, None, n_elements)
    modes = st.modes(0.0, 0.0, 12, twist=False)
    length, m = ep.blade_length, ep.mass_per_length
    out = {}
    for kind, closed in (('flap', [cantilever_bending(k, ep.ei_flap, m, length) for k in (1, 2, 3)]),
                         ('lag', [cantilever_bending(k, ep.ei_chord, m, length) for k in (1, 2, 3)]),
                         ('torsion', [cantilever_torsion(k, ep.gj, ep.polar_inertia, length)
                                      for k in (1, 2, 3)])):
        fe = _by_kind(modes, kind, 3)
        out[kind] = {'fe_rad_s': fe, 'closed_form_rad_s': closed,
                     'relative_error': [f / c - 1.0 for f, c in zip(fe, closed)]}
    return out


def southwell_check(ep: ElasticParams) -> dict:
    """Rotating, untwisted, zero pitch: FE vs Southwell [/rev]."""
    st = BladeStructure(ep)
    om = ep.rotor_speed
    modes = st.modes(om, 0.0, 12, twist=False)
    length, m = ep.blade_length, ep.mass_per_length
    e = ep.root_offset / ep.radius
    out = {}
    k_s = [southwell_coefficient(k, e) for k in (1, 2, 3)]
    for kind, ei, shift in (('flap', ep.ei_flap, 0.0), ('lag', ep.ei_chord, -1.0)):
        w0 = [cantilever_bending(k, ei, m, length) for k in (1, 2, 3)]
        sw = [np.sqrt(w ** 2 + (k + shift) * om ** 2) / om for w, k in zip(w0, k_s)]
        fe = [f / om for f in _by_kind(modes, kind, 3)]
        out[kind] = {'fe_per_rev': fe, 'southwell_per_rev': sw, 'nonrotating_per_rev': [w / om for w in w0],
                     'southwell_coefficient': [k + shift for k in k_s],
                     'relative_difference': [f / s - 1.0 for f, s in zip(fe, sw)]}
    ratio = ep.propeller_inertia / ep.polar_inertia
    w0 = [cantilever_torsion(k, ep.gj, ep.polar_inertia, length) for k in (1, 2, 3)]
    sw = [np.sqrt(w ** 2 + ratio * om ** 2) / om for w in w0]
    fe = [f / om for f in _by_kind(modes, 'torsion', 3)]
    out['torsion'] = {'fe_per_rev': fe, 'southwell_per_rev': sw, 'southwell_coefficient': [ratio] * 3,
                      'relative_difference': [f / s - 1.0 for f, s in zip(fe, sw)]}
    out['textbook_flap_coefficient'] = {'K1_rayleigh': k_s[0], 'K1_textbook': SOUTHWELL_TEXTBOOK[1],
                                        'root_offset_ratio': e}
    return out


def mesh_convergence(ep: ElasticParams, elements=(7, 14, 21, 42), n: int = 6) -> dict:
    """First n rotating frequencies [/rev] at the reference collective for each mesh."""
    om = ep.rotor_speed
    table = {}
    for ne in elements:
        modes = BladeStructure(ep, None, ne).modes(om, ep.reference_collective, n)
        table[ne] = dict(zip(modes.labels, (modes.omega / om).tolist()))
    finest = table[max(elements)]
    change = {ne: max(abs(freq[k] / finest[k] - 1.0) for k in freq if k in finest)
              for ne, freq in table.items()}
    return {'frequencies_per_rev': {str(k): v for k, v in table.items()},
            'max_relative_change_to_finest': {str(k): v for k, v in change.items()},
            'finest': max(elements)}


def output_scatter(lin) -> np.ndarray:
    """Steady-state std of each sensor channel under the held process noise (periodic
    Lyapunov solution, averaged over the phases)."""
    q = np.diag(lin.noise_sigma ** 2)
    n_ph, n = lin.phi.shape[:2]
    psi = np.eye(n)
    s = np.zeros((n, n))
    for k in range(n_ph):
        s = lin.phi[k] @ s @ lin.phi[k].T + lin.gamma[k] @ q @ lin.gamma[k].T
        psi = lin.phi[k] @ psi
    p = solve_discrete_lyapunov(psi, s)
    var = np.zeros(lin.h.shape[1])
    for k in range(n_ph):
        var += np.diag(lin.h[k] @ p @ lin.h[k].T + lin.d[k] @ q @ lin.d[k].T)
        p = lin.phi[k] @ p @ lin.phi[k].T + lin.gamma[k] @ q @ lin.gamma[k].T
    return np.sqrt(var / n_ph)


def linearization_error(rotor, trim, lin, size: float) -> float:
    """The linear model's relative error over one revolution (linearize.linearization_error)
    for a perturbation of the initial state of relative size ``size`` of the orbit's own
    amplitudes (scaled state: modal displacement, rate / Omega), alternating in sign."""
    n_ph = trim.samples_per_rev
    scale = np.concatenate([np.ones(2 * rotor.n), np.full(2 * rotor.n, 1.0 / rotor.omega)])
    amp = np.maximum(np.abs(trim.orbit[:n_ph]).max(axis=0) * scale, 1e-3)
    delta0 = size * amp / scale * np.where(np.arange(amp.size) % 2 == 0, 1.0, -1.0)
    return relative_linearization_error(rotor, trim, lin.phi, delta0, scale)


def truncation_check(ep: ElasticParams, samples_per_rev: int = 128, quick: bool = False,
                     crack_location: float = 0.15) -> dict:
    hub = SensorSet.from_names(['hub'])
    n_f, n_t = ep.filter, ep.truth
    so = 'second_order'                       # the same structural form: isolate the modes
    y_t = reference_output(ep, None, hub, samples_per_rev, n_t, so)
    y_f = reference_output(ep, None, hub, samples_per_rev, n_f, so)
    crack = ep.default_crack(crack_location)
    sig_t = reference_output(ep, crack, hub, samples_per_rev, n_t, so) - y_t
    sig_f = reference_output(ep, crack, hub, samples_per_rev, n_f, so) - y_f
    y_exact = reference_output(ep, None, hub, samples_per_rev, n_t, 'exact')
    sig_exact = reference_output(ep, crack, hub, samples_per_rev, n_t, 'exact') - y_exact
    lin_f = linear_model(ep, None, hub, samples_per_rev, n_modes=n_f, periodic='reduced')
    lin_t = linear_model(ep, None, hub, samples_per_rev, n_modes=n_t, periodic='reduced')
    std_f, std_t = output_scatter(lin_f), output_scatter(lin_t)
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))  # noqa: E731
    out = {
        'filter_modes': n_f, 'truth_modes': n_t, 'channels': list(hub.channels),
        'trim_loads_harmonics_truth': harmonic_amplitudes(y_t, 4).tolist(),
        'trim_loads_error_filter_vs_truth': {
            'rms': rms(y_f - y_t), 'max_harmonic': float(harmonic_amplitudes(y_f - y_t, 4).max()),
            'harmonics': harmonic_amplitudes(y_f - y_t, 4).tolist()},
        'signature_location': crack_location,
        'signature_rms_truth': rms(sig_t), 'signature_rms_filter_modes': rms(sig_f),
        'signature_error_relative': rms(sig_f - sig_t) / rms(sig_t),
        'structure_exact_vs_second_order': {
            'trim_loads_rms': rms(y_exact - y_t),
            'trim_loads_max_harmonic': float(harmonic_amplitudes(y_exact - y_t, 4).max()),
            'signature_error_relative': rms(sig_exact - sig_t) / rms(sig_t)},
        'process_noise_std_filter': std_f.tolist(), 'process_noise_std_truth': std_t.tolist(),
        'process_noise_std_ratio': (std_f / std_t).tolist(),
    }
    if not quick:
        n_ref = 24
        rot = ElasticRotor(ep, None, n_ref)
        with single_blas_thread():
            trim = solve_trim(rot, samples_per_rev, substeps=2)   # second order, as y_t
        t = np.arange(samples_per_rev) * sample_interval(rot, samples_per_rev)
        _, snap = rot.evaluate(trim.orbit[:samples_per_rev], t, trim.controls, snapshot=True)
        y_ref = hub.measure(snap)
        out['reference_modes'] = n_ref
        out['trim_loads_error_truth_vs_reference'] = {
            'rms': rms(y_t - y_ref), 'max_harmonic': float(harmonic_amplitudes(y_t - y_ref, 4).max())}
    return out


def model_check(ep: ElasticParams, samples_per_rev: int = 128, quick: bool = False) -> dict:
    """All checks with pass/fail; `quick` skips the 24-mode reference and the truth Floquet."""
    failures = []
    cant = cantilever_check(ep)
    for kind, res in cant.items():
        worst = max(abs(e) for e in res['relative_error'])
        if not worst < TOL_CLOSED_FORM:
            failures.append(f'cantilever {kind}: FE vs closed form {worst:.2e} > {TOL_CLOSED_FORM}')
    south = southwell_check(ep)
    for kind in ('flap', 'lag'):      # Rayleigh upper bound with the non-rotating shape
        for k, d in enumerate(south[kind]['relative_difference']):
            if not (-TOL_SOUTHWELL <= d <= 1e-6):
                failures.append(f'Southwell {kind} {k + 1}: FE/Southwell - 1 = {d:+.3f} outside '
                                f'[-{TOL_SOUTHWELL}, 0] (Southwell is an upper bound)')
    for k, d in enumerate(south['torsion']['relative_difference']):   # exact for a uniform blade:
        if not abs(d) < TOL_CLOSED_FORM:                               # the FE discretization error
            failures.append(f'rotating torsion {k + 1}: FE vs exact {d:+.3f}')
    conv = mesh_convergence(ep)
    if not conv['max_relative_change_to_finest'][str(ep.elements)] < TOL_MESH:
        failures.append(f"mesh: {ep.elements} vs {conv['finest']} elements "
                        f"{conv['max_relative_change_to_finest'][str(ep.elements)]:.2e} > {TOL_MESH}")
    hosting = check_hypothesis_mesh(ep)
    mesh = Mesh.uniform(ep.root_offset, ep.radius, ep.elements)
    crack_map = {f'{x:g}': {'element': e, 'from_x_R': float(mesh.nodes[e] / ep.radius),
                            'to_x_R': float(mesh.nodes[e + 1] / ep.radius)} for x, e in sorted(hosting.items())}
    hub = SensorSet.from_names(['hub'])
    basis = {}
    for label, crack in (('undamaged', None), ('crack_0.15', ep.default_crack(0.15))):
        rot = make_rotor(ep, crack, ep.truth)
        basis[label] = rot.frequencies_per_rev()[crack.blade if crack else 0]
    rot_t, trim_t = trimmed_rotor(ep, None, ep.truth, samples_per_rev, ep.truth_structure)
    rot_f, trim_f = trimmed_rotor(ep, None, ep.filter, samples_per_rev)
    lin_f = linear_model(ep, None, hub, samples_per_rev)
    mult_f = np.abs(lin_f.floquet_multipliers())
    floquet = {'filter_max_multiplier': float(mult_f.max()),
               'filter_multipliers_sorted': np.sort(mult_f)[::-1].tolist()}
    for name, crack in zip(('crack_0.15', 'crack_0.35', 'crack_0.55', 'crack_0.75'),
                           [ep.default_crack(x) for x in ep.filter_locations]):
        floquet[f'filter_max_multiplier_{name}'] = float(np.abs(
            linear_model(ep, crack, hub, samples_per_rev).floquet_multipliers()).max())
    if not quick:
        lin_t = linear_model(ep, None, hub, samples_per_rev, n_modes=ep.truth, periodic='reduced')
        floquet['truth_size_max_multiplier'] = float(np.abs(lin_t.floquet_multipliers()).max())
    for key, value in floquet.items():
        if 'max_multiplier' in key and not value < 1.0:
            failures.append(f'Floquet {key} = {value:.4f} >= 1 (unstable periodic orbit)')
    with single_blas_thread():
        lin_err = {f'{s:g}': linearization_error(rot_f, trim_f, lin_f, s) for s in (1e-2, 1e-3)}
    if not (lin_err['0.001'] < 0.05 and lin_err['0.001'] < lin_err['0.01']):
        failures.append(f'linearization error {lin_err}')
    for label, trim in (('truth', trim_t), ('filter', trim_f)):
        if trim.residual > 1e-6 or trim.periodicity > 1e-6:
            failures.append(f'{label} trim residual {trim.residual:.1e} periodicity {trim.periodicity:.1e}')
    trunc = truncation_check(ep, samples_per_rev, quick)
    if not trunc['signature_error_relative'] < TOL_SIGNATURE:
        failures.append(f"crack signature with {ep.filter} modes off by "
                        f"{trunc['signature_error_relative']:.2%} of the {ep.truth}-mode one")
    worst_ratio = max(abs(r - 1.0) for r in trunc['process_noise_std_ratio'])
    if not worst_ratio < TOL_SCATTER:
        failures.append(f'hub-load scatter under process noise, filter vs truth modes: {worst_ratio:.2%}')
    return {
        'blade': 'elastic', 'samples_per_rev': samples_per_rev, 'quick': quick,
        'mesh_elements': ep.elements, 'filter_modes': ep.filter, 'truth_modes': ep.truth,
        'cantilever': cant, 'southwell': south, 'mesh_convergence': conv,
        'crack_elements': crack_map, 'modal_basis_per_rev': basis,
        'trim': {'truth': trim_t.as_dict(), 'filter': trim_f.as_dict(),
                 'targets': {'lift_N': rot_t.target_lift, 'propulsive_N': rot_t.target_propulsive}},
        'floquet': floquet, 'linearization_error': lin_err, 'modal_truncation': trunc,
        'tolerances': {'closed_form': TOL_CLOSED_FORM, 'southwell': TOL_SOUTHWELL, 'mesh': TOL_MESH,
                       'signature': TOL_SIGNATURE, 'scatter': TOL_SCATTER},
        'passed': not failures, 'failures': failures,
    }
