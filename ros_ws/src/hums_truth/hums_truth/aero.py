"""Quasi-steady blade-element aerodynamics with reverse flow, and the momentum inflow model.

Sections are Gauss-Legendre points over the lifting span (root cutout to tip). At each section
the air velocity relative to the blade, in the blade's lag frame (x span, y lead, z up), gives
U_T = -u_y and U_P = -u_z (positive for flow arriving at the leading edge and flowing down).
The radial component is neglected (yawed-flow independence).

    alpha = theta_section - atan2(U_P, U_T)
    c_l   = (a / 2) sin(2 alpha)      # = a alpha for small alpha; with period pi it gives the
                                      # correct sign in reverse flow (U_T < 0) and stays smooth
    c_d   = c_d0

Lift is normal and drag parallel to the in-plane relative flow. Quasi-steady thin-airfoil pitch
damping about the quarter chord, M = -(pi/8) rho c^3 |U_T| theta_dot (Theodorsen with a = -1/2),
theta_dot the feathering rate (control + elastic pitch rate).
"""
from __future__ import annotations

import numpy as np

from .params import RotorParams


def section_points(params: RotorParams, n_sections: int = 12):
    """Gauss-Legendre section radii from the hinge, and their weights [m]."""
    nodes, weights = np.polynomial.legendre.leggauss(n_sections)
    r0, r1 = params.root_cutout, params.radius
    radius = 0.5 * (r1 - r0) * nodes + 0.5 * (r1 + r0)
    return radius - params.hinge_offset, 0.5 * (r1 - r0) * weights, radius


def momentum_inflow(params: RotorParams, thrust_coefficient, alpha_shaft):
    """Glauert momentum inflow in forward flight (Johnson, Helicopter Theory 4.1.7).

    Returns (lambda_induced, kx, ky): the mean induced inflow ratio and the Drees first-harmonic
    coefficients (zero for the uniform model). Vectorised over alpha_shaft.
    """
    mu_x = params.advance_ratio * np.cos(alpha_shaft)
    lam_free = params.advance_ratio * np.sin(alpha_shaft)   # freestream through the disk, down +
    ct = np.asarray(thrust_coefficient, float)
    if np.all(ct <= 0.0):        # vacuum or no thrust: no induced inflow (avoids 0/0 in hover)
        zero = 0.0 * lam_free
        return zero, zero, zero
    lam_i = np.sqrt(np.maximum(ct, 0.0) / 2.0) + 0.0 * lam_free
    for _ in range(30):   # Newton on g(l) = l - ct / (2 sqrt(mu^2 + (lf + l)^2))
        root = np.sqrt(mu_x ** 2 + (lam_free + lam_i) ** 2)
        g = lam_i - ct / (2.0 * root)
        dg = 1.0 + ct * (lam_free + lam_i) / (2.0 * root ** 3)
        lam_i = lam_i - g / dg
    if params.inflow == 'uniform':
        return lam_i, 0.0 * lam_i, 0.0 * lam_i
    chi = np.arctan2(mu_x, lam_free + lam_i)            # wake skew angle
    mu = params.advance_ratio
    kx = (4.0 / 3.0) * (1.0 - np.cos(chi) - 1.8 * mu ** 2) / np.maximum(np.sin(chi), 1e-6)
    ky = -2.0 * mu + 0.0 * lam_i
    return lam_i, kx, ky


def blade_loads(params: RotorParams, rel_air_lag_frame, theta_section, pitch_rate):
    """Section loads per unit span in the lag frame.

    rel_air_lag_frame: (..., n_sec, 3) air velocity relative to the section, lag-frame axes.
    theta_section: (..., n_sec) geometric pitch; pitch_rate: (..., n_sec) about the span axis.
    Returns force (..., n_sec, 3) in lag-frame axes and the moment about the span axis (..., n_sec).
    """
    rho, a, cd0, c = params.air_density, params.lift_curve_slope, params.profile_drag, params.chord
    u_t = -rel_air_lag_frame[..., 1]
    u_p = -rel_air_lag_frame[..., 2]
    speed = np.sqrt(u_t ** 2 + u_p ** 2)
    alpha = theta_section - np.arctan2(u_p, u_t)
    cl = 0.5 * a * np.sin(2.0 * alpha)
    half_rho_c_q = 0.5 * rho * c * speed
    force = np.zeros_like(rel_air_lag_frame)
    force[..., 1] = half_rho_c_q * (-cl * u_p - cd0 * u_t)
    force[..., 2] = half_rho_c_q * (cl * u_t - cd0 * u_p)
    moment = np.zeros_like(u_t)
    if params.pitch_aero_damping:
        moment = -(np.pi / 8.0) * rho * c ** 3 * np.abs(u_t) * pitch_rate
    return force, moment
