"""Textbook checks of the blade equations themselves (issue 2, section 4).

1. Vacuum, dampers off, hub fixed, constant collective: the Jacobi integral (rotating-frame
   energy) h = T2 - T0 + V is conserved. T is computed here independently of the Kane
   assembly, by differentiating the blade point positions of the hinge chain numerically.
2. Hover, identical blades, shaft fixed: the linear model is time-invariant in the rotating
   frame (every phase has the same F).
3. Zero hinge offset, uniform inflow, rigid pitch and lag, hub fixed: coning and first-harmonic
   flapping agree with the classical harmonic-balance solution of the linear flap equation
   (Johnson, Helicopter Theory ch. 5) to a few percent.
"""
import numpy as np
import pytest

from hums_truth import aero
from hums_truth.integrate import integrate
from hums_truth.linearize import _jacobians, _steps
from hums_truth.rigid.kinematics import rot_x, rot_y, rot_z
from hums_truth.rigid.rotor import ArticulatedRotor


def blade_kinetic_energy(params, q, qd, t, theta0, h=1e-6):
    """T of both blades (hub fixed) by central differences of the point positions in time."""
    length, e, omega = params.blade_length, params.hinge_offset, params.rotor_speed
    nodes, weights = np.polynomial.legendre.leggauss(3)
    r = 0.5 * length * (nodes + 1.0)
    w = 0.5 * length * weights * params.mass_per_length

    def frames(q_, t_):
        out = []
        for b in range(2):
            beta, zeta, th = q_[6 + 3 * b:9 + 3 * b]
            shaft = rot_z(np.array(omega * t_ + np.pi * b + np.pi))
            rot = shaft @ rot_y(np.array(-beta)) @ rot_z(np.array(-zeta)) @ rot_x(np.array(theta0 + th))
            out.append((shaft[:, 0] * e, rot))
        return out

    plus, minus = frames(q + h * qd, t + h), frames(q - h * qd, t - h)
    energy = 0.0
    for (o_p, r_p), (o_m, r_m) in zip(plus, minus):
        v_line = ((o_p[None] + r[:, None] * r_p[:, 0]) - (o_m[None] + r[:, None] * r_m[:, 0])) / (2 * h)
        energy += 0.5 * np.sum(w * np.sum(v_line ** 2, axis=1))
        chord_rate = (r_p[:, 1] - r_m[:, 1]) / (2 * h)     # chordwise mass: (1/2) I_theta |e_c'|^2
        energy += 0.5 * params.pitch_inertia * chord_rate @ chord_rate
    return energy


def test_vacuum_blades_conserve_jacobi_integral(params):
    vac = params.replace(air_density=0.0, gravity=0.0, lag_damping=0.0, pitch_damping=0.0)
    rotor = ArticulatedRotor(vac, locked=('fuselage',))
    theta0 = 0.12
    controls = np.array([[theta0, 0.0, 0.0, 0.0]])
    x0 = np.zeros((1, rotor.n_x))
    x0[0, :6] = [0.05, 0.02, 0.01, -0.03, 0.04, -0.005]      # flap, lag, pitch of both blades
    x0[0, 6:] = [1.0, -0.5, 2.0, 0.3, 0.2, -1.0]
    states, _ = integrate(rotor, x0, controls, 3 * 256, 256)
    dt = 2 * np.pi / (vac.rotor_speed * 256)
    k_pitch = vac.pitch_stiffness
    jacobi = []
    for k in range(0, states.shape[1], 32):
        q = np.zeros(12)
        qd = np.zeros(12)
        q[6:], qd[6:] = states[0, k, :6], states[0, k, 6:]
        t = k * dt
        t0 = blade_kinetic_energy(vac, q, 0 * qd, t, theta0)
        t2 = 0.5 * (blade_kinetic_energy(vac, q, qd, t, theta0)
                    + blade_kinetic_energy(vac, q, -qd, t, theta0)) - t0
        potential = 0.5 * k_pitch * (q[8] ** 2 + q[11] ** 2)
        jacobi.append(t2 - t0 + potential)
    jacobi = np.array(jacobi)
    motion_energy = 0.5 * k_pitch * (0.01 ** 2 + 0.005 ** 2)
    assert np.ptp(jacobi) < 1e-6 * max(abs(jacobi).max(), motion_energy) + 1e-6
    assert np.ptp(jacobi) / abs(jacobi).max() < 1e-7


def test_hover_fixed_shaft_linear_model_is_time_invariant(params):
    # gravity off (it is fixed in space, so the blades would see it at 1/rev); the inflow keeps
    # the thrust of the weight-based trim target
    hover = params.replace(advance_ratio=0.0, gravity=0.0)
    rotor = ArticulatedRotor(hover, locked=('fuselage',))
    rotor.thrust_coefficient = ArticulatedRotor(params).thrust_coefficient
    controls = np.array([0.15, 0.0, 0.0, 0.0])
    x = np.zeros((1, rotor.n_x))
    for _ in range(12):   # steady state in the rotating frame, Newton on x' = 0
        jac, _ = _jacobians(lambda xx, w, tt: rotor.evaluate(xx, tt, controls), x,
                            np.zeros((1, 12)), np.zeros(1), _steps(rotor), np.ones(12))
        x = x - np.linalg.solve(jac[0], rotor.evaluate(x, np.zeros(1), controls)[0])[None]
    n = 64
    t = np.arange(n) * 2 * np.pi / (hover.rotor_speed * n)
    orbit = np.repeat(x, n, axis=0)
    assert np.abs(rotor.evaluate(orbit, t, controls)).max() < 1e-9   # equilibrium at every azimuth
    assert x[0, 0] > 0.02                                             # coning under thrust
    f, _ = _jacobians(lambda xx, w, tt: rotor.evaluate(xx, tt, controls, w), orbit,
                      np.zeros((n, 12)), t, _steps(rotor), np.ones(12))
    assert np.abs(f - f[0]).max() < 1e-6 * np.abs(f[0]).max()


def classical_flapping(gamma, mu, lam, theta75, twist, theta1c, theta1s, x_root):
    """Harmonic balance of beta'' + beta = (gamma/2) int x (u_T^2 theta - u_T u_P) dx."""
    psi = np.linspace(0.0, 2 * np.pi, 128, endpoint=False)
    xg, wg = np.polynomial.legendre.leggauss(24)
    x = 0.5 * (1 - x_root) * xg + 0.5 * (1 + x_root)
    wx = 0.5 * (1 - x_root) * wg
    basis = np.stack([np.ones_like(psi), np.cos(psi), np.sin(psi)])
    d_basis = np.stack([0 * psi, -np.sin(psi), np.cos(psi)])

    def residual(b):
        beta = b @ basis
        beta_d = b @ d_basis
        beta_dd = -(b[1] * np.cos(psi) + b[2] * np.sin(psi))
        u_t = x[:, None] + mu * np.sin(psi)[None]
        u_p = lam + x[:, None] * beta_d[None] + mu * beta[None] * np.cos(psi)[None]
        theta = theta75 + twist * (x[:, None] - 0.75) + theta1c * np.cos(psi) + theta1s * np.sin(psi)
        moment = 0.5 * gamma * np.sum(wx[:, None] * x[:, None] * (u_t ** 2 * theta - u_t * u_p), axis=0)
        r = beta_dd + beta - moment
        return basis @ r / len(psi)

    r0 = residual(np.zeros(3))
    jac = np.stack([residual(np.eye(3)[i]) - r0 for i in range(3)], axis=1)
    return np.linalg.solve(jac, -r0)


def test_zero_offset_flapping_matches_classical_closed_form(params):
    p = params.replace(hinge_offset=0.0, root_cutout=0.02, inflow='uniform', gravity=0.0,
                       profile_drag=0.0, pitch_inertia=0.05, pitch_aero_damping=False)
    rotor = ArticulatedRotor(p, locked=('fuselage', 'lag', 'pitch'))
    controls = np.array([0.14, 0.01, -0.07, 0.12])
    x0 = np.zeros((1, rotor.n_x))
    x0[0, :2] = 0.04
    n = 128
    states, _ = integrate(rotor, x0, controls[None], 12 * n, n)
    beta = states[0, -n - 1:-1, 0]                         # blade 1, last revolution
    psi = 2 * np.pi * np.arange(n) / n
    measured = np.array([beta.mean(), 2 * np.mean(beta * np.cos(psi)), 2 * np.mean(beta * np.sin(psi))])
    lam_i, _, _ = aero.momentum_inflow(p, rotor.thrust_coefficient, np.array([controls[3]]))
    mu_x = p.advance_ratio * np.cos(controls[3])
    lam = p.advance_ratio * np.sin(controls[3]) + lam_i[0]
    gamma = p.air_density * p.lift_curve_slope * p.chord * p.radius ** 4 / (p.mass_per_length * p.radius ** 3 / 3)
    expected = classical_flapping(gamma, mu_x, lam, controls[0], p.twist, controls[1], controls[2],
                                  p.root_cutout / p.radius)
    scale = np.abs(expected).max()
    assert measured[0] == pytest.approx(expected[0], rel=0.03)
    assert np.abs(measured - expected).max() < 0.04 * scale, (measured, expected)
