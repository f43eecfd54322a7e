"""Beam finite elements of the elastic blade, the crack-to-element map and closed-form checks.

Mesh: n equal elements from the clamp (root_offset) to the tip R. Each node carries five
degrees of freedom [v, v', w, w', phi]: in-plane (lead +) and out-of-plane (up +) bending by
cubic Hermite interpolation (C1), elastic twist by linear interpolation (C0). The root node is
clamped (all five zero), so a blade of n elements has 5 n degrees of freedom.

`shape_rows(mesh, r)` evaluates the interpolation rows at radii r: v = rows['v'] @ q etc. Every
integral of the blade model is a Gauss-Legendre sum over these rows (`gauss_points` per element:
exact for the mass, the bending/torsion stiffness of an untwisted element and the centrifugal
stiffening, whose integrand is polynomial of degree <= 6 in each element).

Closed-form references (uniform cantilever of length L, no rotation):
    bending  omega_k = (beta_k L)^2 sqrt(EI / (m L^4)),  beta_k L = 1.8751, 4.6941, 7.8548, ...
    torsion  omega_k = (2k - 1) pi / 2 sqrt(GJ / (I_p L^2))
and the Southwell coefficient of bending mode k, K_k = int T phi'^2 / (Omega^2 int m phi^2) with
the non-rotating mode shape phi and the centrifugal tension T = m Omega^2 (R^2 - r^2) / 2
(Rayleigh's quotient of the rotating blade with the non-rotating shape: Southwell's
omega^2 ~ omega_0^2 + K Omega^2 is an upper bound; Bramwell, Helicopter Dynamics 2001, 9.3:
K_1 = 1.193 for the clamped blade without offset).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import MeshError, check_location

DOF_PER_NODE = 5
V, DV, W, DW, PHI = range(5)
# beta_k L of the clamped-free beam (roots of cos x cosh x = -1)
CANTILEVER_BETA_L = (1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910)
SOUTHWELL_TEXTBOOK = {1: 1.193}   # Bramwell (2001) 9.3, uniform clamped blade, zero offset
# Minimum distance of a crack location from an element boundary, in element lengths.
BOUNDARY_MARGIN = 0.05


@dataclass(frozen=True)
class Mesh:
    """Node radii (n_elements + 1,) from the clamp to the tip [m]."""

    nodes: np.ndarray
    radius: float

    @classmethod
    def uniform(cls, root: float, radius: float, n_elements: int) -> Mesh:
        if not (isinstance(n_elements, (int, np.integer)) and n_elements >= 1):
            raise MeshError(f'mesh.elements = {n_elements!r}: must be a positive integer')
        return cls(np.linspace(root, radius, int(n_elements) + 1), float(radius))

    @property
    def n_elements(self) -> int:
        return len(self.nodes) - 1

    @property
    def n_dof(self) -> int:
        return DOF_PER_NODE * self.n_elements

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.nodes)

    def element_index(self, r) -> np.ndarray:
        """Element containing each radius r (a node belongs to the element outboard of it; the
        tip to the last element)."""
        r = np.asarray(r, float)
        return np.clip(np.searchsorted(self.nodes, r, side='right') - 1, 0, self.n_elements - 1)

    def crack_element(self, location: float, name: str = 'crack location') -> int:
        """Element strictly containing x/R = location; MeshError if it is on (or within
        BOUNDARY_MARGIN element lengths of) a boundary or outside the beam."""
        x = check_location(location, name)
        r = x * self.radius
        if not self.nodes[0] < r < self.nodes[-1]:
            raise MeshError(f'{name} x/R = {x:g} is outside the elastic beam '
                            f'({self.nodes[0] / self.radius:g} .. 1)')
        e = int(self.element_index(r))
        h = self.lengths[e]
        margin = min(r - self.nodes[e], self.nodes[e + 1] - r) / h
        if margin < BOUNDARY_MARGIN:
            raise MeshError(f'{name} x/R = {x:g} lies on (or within {BOUNDARY_MARGIN:g} element '
                            f'lengths of) the boundary of element {e} [{self.nodes[e] / self.radius:.4f}, '
                            f'{self.nodes[e + 1] / self.radius:.4f}] R of mesh.elements = '
                            f'{self.n_elements}: choose a mesh whose boundaries avoid it')
        return e

    def host(self, locations, name: str = 'crack locations') -> dict:
        """{location: element}: every location strictly inside its own element, else MeshError."""
        out = {}
        for x in locations:
            out[float(x)] = self.crack_element(x, name)
        seen = {}
        for x, e in out.items():
            if e in seen:
                raise MeshError(f'mesh.elements = {self.n_elements} is too coarse for the {name}: '
                                f'x/R = {seen[e]:g} and {x:g} fall in the same element {e}')
            seen[e] = x
        return out


def hermite(xi, h):
    """Cubic Hermite shape functions on [0, 1] for (f_a, f'_a, f_b, f'_b) and their first and
    second derivatives with respect to r (element length h). Arrays (..., 4)."""
    xi = np.asarray(xi, float)
    h = np.asarray(h, float)
    n = np.stack([1 - 3 * xi ** 2 + 2 * xi ** 3, h * (xi - 2 * xi ** 2 + xi ** 3),
                  3 * xi ** 2 - 2 * xi ** 3, h * (-xi ** 2 + xi ** 3)], -1)
    d = np.stack([-6 * xi + 6 * xi ** 2, h * (1 - 4 * xi + 3 * xi ** 2),
                  6 * xi - 6 * xi ** 2, h * (-2 * xi + 3 * xi ** 2)], -1) / h[..., None]
    dd = np.stack([-6 + 12 * xi, h * (-4 + 6 * xi), 6 - 12 * xi, h * (-2 + 6 * xi)], -1) / h[..., None] ** 2
    return n, d, dd


def shape_rows(mesh: Mesh, r) -> dict:
    """Interpolation rows (len(r), n_dof) at radii r for v, v', v'', w, w', w'', phi, phi'."""
    r = np.atleast_1d(np.asarray(r, float))
    e = mesh.element_index(r)
    h = mesh.lengths[e]
    xi = (r - mesh.nodes[e]) / h
    n, d, dd = hermite(xi, h)
    rows = {k: np.zeros((len(r), mesh.n_dof)) for k in ('v', 'dv', 'ddv', 'w', 'dw', 'ddw', 'phi', 'dphi')}
    # global dof of (node, component); the clamped root node (0) has none
    idx = np.arange(len(r))
    for a in (0, 1):                      # element end a (node e + a)
        node = e + a
        base = DOF_PER_NODE * (node - 1)  # first dof of the node (node >= 1)
        free = node >= 1
        ii, bb = idx[free], base[free]
        # v: values (col 2a) and slopes (col 2a + 1) of the Hermite functions
        for comp_val, comp_slope, key in ((V, DV, 'v'), (W, DW, 'w')):
            for k, arr in ((key, n), ('d' + key, d), ('dd' + key, dd)):
                rows[k][ii, bb + comp_val] = arr[free, 2 * a]
                rows[k][ii, bb + comp_slope] = arr[free, 2 * a + 1]
        lin = (1.0 - xi) if a == 0 else xi
        dlin = (-1.0 if a == 0 else 1.0) / h
        rows['phi'][ii, bb + PHI] = lin[free]
        rows['dphi'][ii, bb + PHI] = dlin[free]
    return rows


def gauss_points(mesh: Mesh, per_element: int):
    """Gauss-Legendre points (P,), weights (P,) and element index (P,) over the whole beam."""
    x, wq = np.polynomial.legendre.leggauss(per_element)
    a, h = mesh.nodes[:-1, None], mesh.lengths[:, None]
    r = a + 0.5 * h * (x[None] + 1.0)
    w = 0.5 * h * wq[None] * np.ones_like(r)
    e = np.repeat(np.arange(mesh.n_elements), per_element)
    return r.ravel(), w.ravel(), e


def span_points(r0: float, r1: float, n: int):
    """Gauss-Legendre points and weights on [r0, r1] (aerodynamic sections)."""
    x, wq = np.polynomial.legendre.leggauss(n)
    return 0.5 * (r1 - r0) * x + 0.5 * (r1 + r0), 0.5 * (r1 - r0) * wq


def foreshortening(mesh: Mesh, r, per_element: int = 4) -> np.ndarray:
    """A(r) = int_root^r (v'^T v' + w'^T w') d rho, (len(r), n_dof, n_dof): the axial shortening
    of the inextensible elastic axis is u(r) = -q^T A(r) q / 2."""
    r = np.atleast_1d(np.asarray(r, float))
    x, wq = np.polynomial.legendre.leggauss(per_element)

    def integral(a, b):
        """int_a^b for arrays of intervals inside one element each: (k, n, n)."""
        pts = 0.5 * (b - a)[:, None] * (x[None] + 1.0) + a[:, None]
        wts = 0.5 * (b - a)[:, None] * wq[None]
        rows = shape_rows(mesh, pts.ravel())
        dv = rows['dv'].reshape(len(a), per_element, -1)
        dw = rows['dw'].reshape(len(a), per_element, -1)
        return (np.einsum('kp,kpi,kpj->kij', wts, dv, dv) + np.einsum('kp,kpi,kpj->kij', wts, dw, dw))

    full = integral(mesh.nodes[:-1], mesh.nodes[1:])            # (n_el, n, n) per element
    cumulative = np.concatenate([np.zeros((1,) + full.shape[1:]), np.cumsum(full, axis=0)])
    e = mesh.element_index(r)
    return cumulative[e] + integral(mesh.nodes[e], r)


# ---------------------------------------------------------------------------------- closed forms
def cantilever_bending(k: int, ei: float, m: float, length: float) -> float:
    """k-th (1-based) bending frequency of the uniform clamped-free beam [rad/s]."""
    bl = CANTILEVER_BETA_L[k - 1] if k <= len(CANTILEVER_BETA_L) else (2 * k - 1) * np.pi / 2
    return bl ** 2 * np.sqrt(ei / (m * length ** 4))


def cantilever_torsion(k: int, gj: float, ip: float, length: float) -> float:
    return (2 * k - 1) * np.pi / 2 * np.sqrt(gj / (ip * length ** 2))


def cantilever_shape(k: int, x):
    """Non-rotating k-th bending mode shape phi(x) and phi'(x) (x = (r - e)/L in [0, 1])."""
    b = CANTILEVER_BETA_L[k - 1]
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    bx = b * np.asarray(x, float)
    phi = np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx))
    dphi = b * (np.sinh(bx) + np.sin(bx) - s * (np.cosh(bx) - np.cos(bx)))
    return phi, dphi


def southwell_coefficient(k: int, offset_ratio: float = 0.0, n: int = 400) -> float:
    """K_k = int T phi'^2 dr / (Omega^2 int m phi^2 dr) for the uniform blade clamped at
    r = e = offset_ratio * R (x = (r - e)/(R - e)), with the non-rotating shape (Rayleigh)."""
    xg, wg = np.polynomial.legendre.leggauss(n)
    x = 0.5 * (xg + 1.0)
    w = 0.5 * wg
    e = offset_ratio
    length = 1.0 - e
    r = e + length * x                        # r / R
    phi, dphi = cantilever_shape(k, x)
    tension = 0.5 * (1.0 - r ** 2)            # T / (m Omega^2 R^2)
    # d/dr = d/dx / L; lengths in units of R
    num = np.sum(w * tension * (dphi / length) ** 2) * length
    den = np.sum(w * phi ** 2) * length
    return float(num / den)
