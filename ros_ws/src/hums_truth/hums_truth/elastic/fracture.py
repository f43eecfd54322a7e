"""Local flexibility of an open edge crack (fracture mechanics), mesh-independent crack model.

A transverse edge crack of depth a across the whole chord, grown from the blade surface into a
section of thickness h (alpha = a/h), adds a local compliance at its station: the extra rotation
per unit moment (bending) or twist per unit torque. Every compliance here follows one method,
Paris' energy relation with Castigliano's theorem integrated over the crack front (strips of the
front carry the local stress; Dimarogonas & Papadopoulos, J. Sound Vib. 91, 1983):

    c = d^2 U / dQ^2,   U = int_front int_0^a G(a') da' db,   G_I = (1 - nu^2) K_I^2 / E,
                                                               G_III = K_III^2 / (2 mu),
with the stress-intensity factors K = sigma sqrt(pi a) F(a/h) of Tada, Paris & Irwin, The Stress
Analysis of Cracks Handbook (3rd ed. 2000) for the edge-cracked strip:

  flap bending (mode I, stress linear through the depth h):
      c_flap EI_flap = 6 pi (1 - nu^2) h f(alpha)        Ostachowicz & Krawczuk, J. Sound Vib.
      f(alpha) = 0.6272 a^2 - 1.04533 a^3 + ... + 19.6 a^10      150(2), 1991, eq. 4
      (f = int_0^alpha s F_bending(s)^2 ds; tests/elastic checks it against Tada's F_bending)
  chord bending (mode I, stress uniform through h, linear along the front; the chord cancels):
      c_chord EI_chord = 2 pi (1 - nu^2) h int_0^alpha s F_tension(s)^2 ds
  torsion (mode III, the antiplane shear along the front of a thin section, J = b h^3 / 3,
      taken at its surface value tau = 3 T / (b h^2) over the crack depth: an upper bound):
      c_torsion GJ = 3 pi h int_0^alpha s F_III(s)^2 ds = (12 / pi) h (-ln cos(pi alpha / 2)),
      F_III(alpha)^2 = tan(pi alpha / 2) / (pi alpha / 2)   (exact, Tada 2000)

The crack is an open (non-breathing) crack. In the finite-element model it is a rotational
spring in the element containing it: the exact cracked-element stiffness (intact flexibility plus
c, inverted; Gounaris & Dimarogonas, Comput. Struct. 28, 1988), which is a rank-one correction
of the intact element carried by one extra stiffness point at the crack radius (blade.py):

    K_cracked = K_element - s_eff B(r_c)^T B(r_c),   s_eff = EI^2 / (1 / c + EI kappa / L_e),
    kappa = 4 - 12 xi (1 - xi) (bending, cubic Hermite),  kappa = 1 (torsion, linear),

B the curvature (twist-rate) row at the crack, xi its position in the element of length L_e.
Its strain energy is exact for a static element at any element length and any crack position,
so the crack does not depend on the mesh (a reduced-stiffness zone of physical length shorter
than an element is not resolved by cubic elements and would depend on the element length).
"""
from __future__ import annotations

import numpy as np

# Ostachowicz & Krawczuk (1991) eq. 4: coefficients of alpha^2 .. alpha^10
OSTACHOWICZ_KRAWCZUK = (0.6272, -1.04533, 4.5948, -9.9736, 20.2948, -33.0351, 47.1063,
                        -40.7556, 19.6)
# Tada, Paris & Irwin (2000), single edge crack in a strip, accurate to 0.5 % for alpha <= 0.6
TADA_TENSION = (1.12, -0.231, 10.55, -21.72, 30.39)
TADA_BENDING = (1.122, -1.40, 7.33, -13.08, 14.0)
# The range of a/h over which the polynomials above are valid
MAX_DEPTH_RATIO = 0.6


def _poly(coefficients, alpha):
    return sum(c * alpha ** k for k, c in enumerate(coefficients))


def flap_function(alpha):
    """Ostachowicz & Krawczuk's f(a/h) for the bending compliance across the crack depth."""
    alpha = np.asarray(alpha, float)
    return sum(c * alpha ** (k + 2) for k, c in enumerate(OSTACHOWICZ_KRAWCZUK))


def _front_integral(shape, alpha, n=64):
    """int_0^alpha s F(s)^2 ds by Gauss-Legendre (F smooth on [0, alpha])."""
    x, w = np.polynomial.legendre.leggauss(n)
    s = 0.5 * alpha * (x + 1.0)
    return float(0.5 * alpha * np.sum(w * s * shape(s) ** 2))


def chord_function(alpha) -> float:
    """int_0^alpha s F_tension(s)^2 ds (chord bending: uniform stress through the depth)."""
    return _front_integral(lambda s: _poly(TADA_TENSION, s), float(alpha))


def bending_integral(alpha) -> float:
    """int_0^alpha s F_bending(s)^2 ds from Tada's bending factor (the check of flap_function)."""
    return _front_integral(lambda s: _poly(TADA_BENDING, s), float(alpha))


def torsion_function(alpha) -> float:
    """int_0^alpha s F_III(s)^2 ds = (4 / pi^2) (-ln cos(pi alpha / 2))."""
    return float(-4.0 / np.pi ** 2 * np.log(np.cos(0.5 * np.pi * float(alpha))))


def compliance_lengths(depth_ratio: float, thickness: float, poisson_ratio: float) -> dict:
    """c x stiffness [m] of each load path: {'flap': c EI_f, 'chord': c EI_c, 'torsion': c GJ}.
    A compliance length l adds the flexibility of a length l of intact beam."""
    a, h, nu = float(depth_ratio), float(thickness), float(poisson_ratio)
    return {'flap': 6.0 * np.pi * (1.0 - nu ** 2) * h * float(flap_function(a)),
            'chord': 2.0 * np.pi * (1.0 - nu ** 2) * h * chord_function(a),
            'torsion': 3.0 * np.pi * h * torsion_function(a)}


def spring_point_stiffness(stiffness: float, compliance_length: float, element_length: float,
                           xi: float, bending: bool) -> float:
    """s_eff = EI^2 / (1/c + EI kappa / L_e) = EI l / (1 + l kappa / L_e) [N m^3], the rank-one
    stiffness removed at the crack point, l = c EI the compliance length (see the module)."""
    if compliance_length <= 0.0:
        return 0.0
    kappa = 4.0 - 12.0 * xi * (1.0 - xi) if bending else 1.0
    return stiffness * compliance_length / (1.0 + compliance_length * kappa / element_length)


def equivalent_depth_ratio(kind: str, compliance_length: float, thickness: float,
                           poisson_ratio: float) -> float:
    """a/h whose compliance length of `kind` equals `compliance_length` (bisection on (0, 0.6])."""
    def length(alpha):
        return compliance_lengths(alpha, thickness, poisson_ratio)[kind]
    lo, hi = 0.0, MAX_DEPTH_RATIO
    if compliance_length >= length(hi):
        return float('inf')
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if length(mid) < compliance_length else (lo, mid)
    return 0.5 * (lo + hi)


def element_fraction_compliance(reduction: float, element_length: float) -> float:
    """Compliance length of the source's crack (one element's stiffness x (1 - reduction)):
    L_e (1 / (1 - reduction) - 1)."""
    return element_length * (1.0 / (1.0 - reduction) - 1.0)
