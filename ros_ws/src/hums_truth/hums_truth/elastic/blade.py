"""One elastic blade: finite-element structure, rotating modes and the modal projection.

Kinematics (rotating blade frame: x radial from the shaft axis, y lead, z up, rotation Omega
about z). A point of the elastic axis at radius r moves to p = (r + u, v, w), with the axial
foreshortening of the inextensible axis u = -q^T A(r) q / 2 (beam.foreshortening). Its
inertial acceleration, in rotating axes, is

    a = (u'' - 2 Omega v' - Omega^2 (r + u),  v'' + 2 Omega u' - Omega^2 v,  w'')   (dots: time)

Virtual work of the inertia forces over the Gauss points gives, up to second order in the
deflections (cubic terms dropped, Hodges & Dowell 1974 moderate-deflection ordering):
    mass                M = int m (Nv^T Nv + Nw^T Nw) + I_p Nphi^T Nphi
    centrifugal tension Omega^2 int m r A(r) dr                (stiffening, flap and lag)
    in-plane softening  -Omega^2 int m Nv^T Nv                  (lag ~ sqrt(K - 1) Omega)
    Coriolis            2 Omega int m [Nv^T (q^T A qdot) - (A q) (Nv qdot)]   (flap-lag, quadratic)
and the section's rigid-body rotation about the elastic axis (pitch theta_t = theta_control +
twist + phi) gives I_p theta_t'' + (I_zz - I_yy) Omega^2 sin theta_t cos theta_t (propeller moment).
Elastic energy: U = 1/2 int [kappa^T D(theta_t) kappa + GJ phi'^2], kappa = (v'', w''), with the
bending stiffness rotated to the section's principal axes at the total pitch,
    D(a) = (EI_c + EI_f)/2 I + (EI_c - EI_f)/2 [[cos 2a, sin 2a], [sin 2a, -cos 2a]],
so the pitch and twist couple flap and lag bending (Houbolt & Brooks 1958) and the elastic
twist phi enters nonlinearly (bending-torsion coupling). Kelvin-Voigt damping mu dU/d(rates).

`BladeStructure` holds the FE rows at the Gauss points; `mass_matrix()`/`stiffness_matrix()`
are the linear rotating-blade matrices in vacuum about the undeformed blade (used for the modes,
the closed-form and Southwell checks); `ModalBlade` projects every operator on a modal basis
for the rotor equations (rotor.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from .beam import Mesh, foreshortening, gauss_points, shape_rows, span_points
from .fracture import compliance_lengths, spring_point_stiffness
from .params import Crack, ElasticParams, MeshError

KINDS = ('lag', 'flap', 'torsion')


class BladeStructure:
    """Finite-element blade (one crack at most) on a mesh of `n_elements` equal elements."""

    def __init__(self, ep: ElasticParams, crack: Crack | None = None, n_elements: int | None = None,
                 crack_point: Crack | None = None):
        self.ep = ep
        self.crack = crack
        self.mesh = Mesh.uniform(ep.root_offset, ep.radius, n_elements or ep.elements)
        ne = self.mesh.n_elements
        scale = np.ones(ne)
        self.crack_element = None
        r, w, e = gauss_points(self.mesh, ep.gauss_points)
        # The physical crack is a rotational spring (flap, chord) and a torsional spring in its
        # element (fracture.py): one extra point at the crack radius, of zero weight for every
        # distributed quantity (mass, inertia), carrying the rank-one stiffness the spring
        # removes. `crack_point` puts the point (without the spring) on an undamaged blade too,
        # so that both blades of a cracked rotor share their points (rotor.py).
        crack_point = crack if (crack is not None and crack.physical) else crack_point
        spring = np.zeros(3)
        if crack_point is not None and crack_point.physical:
            r_c = crack_point.location * ep.radius
            if not self.mesh.nodes[0] < r_c < self.mesh.nodes[-1]:
                raise MeshError(f'crack location x/R = {crack_point.location:g} is outside the '
                                f'elastic beam ({self.mesh.nodes[0] / ep.radius:g} .. 1)')
            e_c = int(self.mesh.element_index(r_c))
            if crack is not None:
                self.crack_element = e_c
                length_e = self.mesh.lengths[e_c]
                xi = (r_c - self.mesh.nodes[e_c]) / length_e
                lengths = compliance_lengths(crack.depth_ratio, ep.section_thickness,
                                             ep.poisson_ratio)
                spring = np.array([
                    spring_point_stiffness(ep.ei_flap, lengths['flap'], length_e, xi, True),
                    spring_point_stiffness(ep.ei_chord, lengths['chord'], length_e, xi, True),
                    spring_point_stiffness(ep.gj, lengths['torsion'], length_e, xi, False)])
            r, w, e = np.append(r, r_c), np.append(w, 0.0), np.append(e, e_c)
        elif crack is not None:
            self.crack_element = self.mesh.crack_element(crack.location)
            scale[self.crack_element] = 1.0 - crack.reduction
        self.stiffness_scale = scale
        self.r_p, self.w_p, self.e_p = r, w, e
        self.rows = shape_rows(self.mesh, r)
        self.fore = foreshortening(self.mesh, r)
        # Stiffness per point and its quadrature weight; the crack point has weight 1 and the
        # negative stiffness of its spring (the rank-one correction), every other point w_p.
        n_gauss = ne * ep.gauss_points
        self.ei_flap = ep.ei_flap * scale[e]
        self.ei_chord = ep.ei_chord * scale[e]
        self.gj = ep.gj * scale[e]
        self.stiffness_weight = w.copy()
        if r.size > n_gauss:
            self.ei_flap[n_gauss:], self.ei_chord[n_gauss:], self.gj[n_gauss:] = -spring
            self.stiffness_weight[n_gauss:] = 1.0
        self.m_p = ep.mass_per_length * w
        self.ip_p = ep.polar_inertia * w
        self.dinertia_p = ep.propeller_inertia * w
        self.twist_p = ep.twist * (r / ep.radius - 0.75)
        rs, ws = span_points(ep.root_cutout, ep.radius, ep.aero_sections)
        self.r_s, self.w_s = rs, ws
        self.rows_s = shape_rows(self.mesh, rs)
        self.twist_s = ep.twist * (rs / ep.radius - 0.75)
        self.rows_tip = shape_rows(self.mesh, [ep.radius])
        self.rows_root = shape_rows(self.mesh, [ep.root_offset])

    @property
    def n_dof(self) -> int:
        return self.mesh.n_dof

    def pitch_at_points(self, collective: float, twist: bool = True) -> np.ndarray:
        return collective + (self.twist_p if twist else 0.0)

    def mass_matrix(self) -> np.ndarray:
        rw = self.rows
        return (np.einsum('p,pi,pj->ij', self.m_p, rw['v'], rw['v'])
                + np.einsum('p,pi,pj->ij', self.m_p, rw['w'], rw['w'])
                + np.einsum('p,pi,pj->ij', self.ip_p, rw['phi'], rw['phi']))

    def elastic_matrix(self, pitch) -> np.ndarray:
        """Bending (at section pitch `pitch`, (P,) or scalar) plus torsion stiffness."""
        rw = self.rows
        a = np.broadcast_to(np.asarray(pitch, float), self.r_p.shape)
        s, d = 0.5 * (self.ei_chord + self.ei_flap), 0.5 * (self.ei_chord - self.ei_flap)
        c2, s2 = np.cos(2 * a), np.sin(2 * a)
        wt = self.stiffness_weight
        wv, ww = wt * (s + d * c2), wt * (s - d * c2)
        wvw = wt * d * s2
        return (np.einsum('p,pi,pj->ij', wv, rw['ddv'], rw['ddv'])
                + np.einsum('p,pi,pj->ij', ww, rw['ddw'], rw['ddw'])
                + np.einsum('p,pi,pj->ij', wvw, rw['ddv'], rw['ddw'])
                + np.einsum('p,pi,pj->ij', wvw, rw['ddw'], rw['ddv'])
                + np.einsum('p,pi,pj->ij', wt * self.gj, rw['dphi'], rw['dphi']))

    def rotation_matrix(self, pitch) -> np.ndarray:
        """Stiffness from rotation at Omega = 1: tension, in-plane softening, propeller moment."""
        rw = self.rows
        a = np.broadcast_to(np.asarray(pitch, float), self.r_p.shape)
        return (np.einsum('p,pij->ij', self.m_p * self.r_p, self.fore)
                - np.einsum('p,pi,pj->ij', self.m_p, rw['v'], rw['v'])
                + np.einsum('p,pi,pj->ij', self.dinertia_p * np.cos(2 * a), rw['phi'], rw['phi']))

    def stiffness_matrix(self, omega: float, collective: float = 0.0, twist: bool = True) -> np.ndarray:
        pitch = self.pitch_at_points(collective, twist)
        return self.elastic_matrix(pitch) + omega ** 2 * self.rotation_matrix(pitch)

    def modes(self, omega: float, collective: float = 0.0, n: int | None = None,
              twist: bool = True) -> Modes:
        """Undamped vacuum modes about the undeformed blade, sorted by frequency, mass-normalised."""
        mass = self.mass_matrix()
        stiff = self.stiffness_matrix(omega, collective, twist)
        lam, vec = eigh(0.5 * (stiff + stiff.T), mass)
        if n is not None:
            lam, vec = lam[:n], vec[:, :n]
        rw = self.rows
        # kinetic energy of each mode per kind: sum_p m_p (rows_p . vec_k)^2, the rows
        # projected first (as a five-index einsum this was a third of a rotor's construction)
        energy = np.stack([self.m_p @ (rw['v'] @ vec) ** 2, self.m_p @ (rw['w'] @ vec) ** 2,
                           self.ip_p @ (rw['phi'] @ vec) ** 2])
        kind = np.argmax(energy, axis=0)
        # sign convention: positive tip displacement (or twist) of the dominant kind
        tip = self.rows_tip
        tip_value = np.stack([tip['v'][0] @ vec, tip['w'][0] @ vec, tip['phi'][0] @ vec])
        sign = np.sign(tip_value[kind, np.arange(vec.shape[1])])
        sign[sign == 0] = 1.0
        vec = vec * sign
        labels, count = [], {k: 0 for k in KINDS}
        for k in kind:
            count[KINDS[k]] += 1
            labels.append(f'{KINDS[k]} {count[KINDS[k]]}')
        return Modes(np.sqrt(np.maximum(lam, 0.0)), vec, tuple(labels), energy / energy.sum(axis=0))


@dataclass(frozen=True)
class Modes:
    omega: np.ndarray      # (n,) natural frequencies [rad/s]
    shapes: np.ndarray     # (n_dof, n) mass-normalised
    labels: tuple          # e.g. ('lag 1', 'flap 1', ...)
    energy: np.ndarray     # (3, n) kinetic-energy fractions lag, flap, torsion

    def per_rev(self, omega_rotor: float) -> np.ndarray:
        return self.omega / omega_rotor

    def frequency(self, label: str) -> float:
        return float(self.omega[self.labels.index(label)])


class ModalBlade:
    """Every operator of the blade equations projected on a modal basis (n_dof, n)."""

    def __init__(self, structure: BladeStructure, basis: np.ndarray):
        st = structure
        self.structure = st
        self.basis = basis
        rw, rs = st.rows, st.rows_s
        proj = {k: rw[k] @ basis for k in ('v', 'w', 'phi', 'ddv', 'ddw', 'dphi')}
        self.p = proj                                                      # (P, n) each
        self.fore = basis.T @ st.fore @ basis                              # (P, n, n)
        m = st.m_p
        self.mass = (np.einsum('p,pa,pb->ab', m, proj['v'], proj['v'])
                     + np.einsum('p,pa,pb->ab', m, proj['w'], proj['w'])
                     + np.einsum('p,pa,pb->ab', st.ip_p, proj['phi'], proj['phi']))
        self.mass_inv = np.linalg.inv(self.mass)
        self.tension = np.einsum('p,pab->ab', m * st.r_p, self.fore)        # x Omega^2
        self.softening = np.einsum('p,pa,pb->ab', m, proj['v'], proj['v'])  # x Omega^2
        self.fore_mass = np.einsum('p,pab->ab', m, self.fore)
        # Coriolis: Q_j = 2 Omega (C2 - C1)[j, a, b] eta_a etadot_b
        c1 = np.einsum('p,pja,pb->jab', m, self.fore, proj['v'])
        c2 = np.einsum('p,pj,pab->jab', m, proj['v'], self.fore)
        self.coriolis = c2 - c1
        self.gravity_v = m @ proj['v']
        self.gravity_w = m @ proj['w']
        self.control_inertia = st.ip_p @ proj['phi']
        self.s = {k: rs[k] @ basis for k in ('v', 'w', 'phi', 'dv', 'dw')}   # (S, n)
        self.tip = {k: st.rows_tip[k][0] @ basis for k in ('v', 'w', 'phi')}
        # per-point section data
        self.half_sum = 0.5 * (st.ei_chord + st.ei_flap) * st.stiffness_weight
        self.half_diff = 0.5 * (st.ei_chord - st.ei_flap) * st.stiffness_weight
        self.gj_w = st.gj * st.stiffness_weight
        self._polynomial_form(st.ep.rotor_speed)

    def _polynomial_form(self, omega: float) -> None:
        """The structural forces as modal matrices and tensors, exact in the control pitch
        theta_c (through c = cos 2 theta_c, s = sin 2 theta_c), to second order in the deflections:

            Q = -(K_A + c K_C + s K_S) eta - mu (E_A + c E_C + s E_S) etadot
                - (c T_C + s T_S)[eta, eta] - (c f_C + s f_S)

        D(theta_c + twist + phi) = D(a0) + phi D'(a0) + O(phi^2) with
        R(2 theta_c + 2 twist) = c R(2 twist) + s R'(2 twist), R' = dR/d(angle); the propeller
        moment (I_zz - I_yy) Omega^2 sin(2 a) / 2 likewise to second order in phi. Kelvin-Voigt
        damping at the undeformed pitch (its deflection-rate products dropped)."""
        st, p = self.structure, self.p
        pv, pw, pf, pdf = p['ddv'], p['ddw'], p['phi'], p['dphi']
        cw, sw = np.cos(2 * st.twist_p), np.sin(2 * st.twist_p)
        hs, hd = self.half_sum, self.half_diff

        def gram(wv, ww, wvw):
            return (np.einsum('p,pa,pb->ab', wv, pv, pv) + np.einsum('p,pa,pb->ab', ww, pw, pw)
                    + np.einsum('p,pa,pb->ab', wvw, pv, pw) + np.einsum('p,pa,pb->ab', wvw, pw, pv))

        e_a = gram(hs, hs, 0 * hs) + np.einsum('p,pa,pb->ab', self.gj_w, pdf, pdf)
        e_c = gram(hd * cw, -hd * cw, hd * sw)
        e_s = gram(-hd * sw, hd * sw, hd * cw)
        prop = st.dinertia_p * omega ** 2                      # (I_zz - I_yy) Omega^2 w_p
        ff = np.einsum('p,pa,pb->ab', prop * cw, pf, pf)
        fs = np.einsum('p,pa,pb->ab', prop * sw, pf, pf)
        self.elastic = np.stack([e_a, e_c, e_s])               # E_A, E_C, E_S
        self.stiffness = np.stack([e_a + omega ** 2 * (self.tension - self.softening),
                                   e_c + ff, e_s - fs])         # K_A, K_C, K_S
        self.pitch_forcing = np.stack([0.5 * (prop * sw) @ pf, 0.5 * (prop * cw) @ pf])  # f_C, f_S

        def cubic(xvv, xww, xvw):
            g = (np.einsum('p,pa,pb->pab', xvv, pv, pv) + np.einsum('p,pa,pb->pab', xww, pw, pw)
                 + np.einsum('p,pa,pb->pab', xvw, pv, pw) + np.einsum('p,pa,pb->pab', xvw, pw, pv))
            return 0.5 * np.einsum('pj,pab->jab', pf, g) + np.einsum('pjb,pa->jab', g, pf)

        fff = np.einsum('pj,pa,pb->pjab', pf, pf, pf)
        t_c = cubic(-2 * hd * sw, 2 * hd * sw, 2 * hd * cw) - np.einsum('p,pjab->jab', prop * sw, fff)
        t_s = cubic(-2 * hd * cw, 2 * hd * cw, -2 * hd * sw) - np.einsum('p,pjab->jab', prop * cw, fff)
        self.quadratic = np.stack([t_c, t_s])                  # T_C, T_S  (j, a, b)

    @property
    def n(self) -> int:
        return self.basis.shape[1]
