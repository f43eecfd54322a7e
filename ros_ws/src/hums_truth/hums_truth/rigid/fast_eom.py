"""Numba backend of `ArticulatedRotor.evaluate`: the same equations, one scalar loop per run.

rotor.py vectorises the Kane assembly over the batch with numpy; at the batch sizes of the
Monte-Carlo truth (B ~ 150) its cost is numpy call overhead. This module computes exactly the same
quantities with plain scalar loops per run, following rotor.py / kinematics.py / aero.py
line by line (their comments are repeated where the physics is), so that the two can be audited
side by side; tests/truth/test_fast_backend.py checks them equal to rounding.

Representation inside a run:
  3-vectors are tuples (x, y, z), 3x3 rotations tuples of rows.
  Partial velocities V = d v_O / d qdot and partial angular velocities W = d omega / d qdot are
  kept only on the columns that can be non-zero (the others are exactly zero in the numpy code,
  so skipping them changes no sum): the fuselage on columns 0-5, each blade on the fuselage's
  0-5 plus its own three hinge columns 6+3b .. 8+3b ("local" columns, `cols` maps them to q).
  The blades' reference point O is the hinge point: the flap and lag hinges are coincident and
  the pitch bearing is on the span axis through it, so V of a blade has only columns 0-5.
The inflow (Glauert momentum + Drees, aero.momentum_inflow) is computed in numpy by the caller,
with the same per-rotor cache as the numpy path, and passed in per run.
The free block of the mass matrix, symmetric positive definite, is assembled on and above its
diagonal and solved by Cholesky (numpy.linalg.solve uses LU with partial pivoting: twice the
work). The blade sections' sin 2 alpha comes from the inflow angle's cos / sin (U_T, U_P over U)
and the section pitch by angle addition instead of atan2 and sin, and blade 2's azimuth
functions are blade 1's negated. Sums are grouped differently here and there, so the two
backends agree to rounding (about 1e-12 relative), not bit for bit.
`fly` runs integrate.py's RK4 loop over whole flights inside the kernel (`_fly_chunk`: one run
to its end after another, parallel over the runs in `_fly_parallel`), with the same arithmetic
in the same order as the Python loop over samples, so its results are that loop's bit for bit;
what it saves is the loop's Python and call cost per sample and RK4 stage.
The kernels compile on first use (about 10 s, the parallel one 3 s more, the flight kernels as
much again) into __pycache__ next to this file (cache=True); later processes load them in about
0.2 s.
"""
from __future__ import annotations

import time

import numpy as np
from numba import get_num_threads, njit, prange

from .. import aero
from ..integrate import fly_over_runs

# Layout of the packed scalar parameters `par` (see pack_parameters).
P_OMEGA = 0            # rotor speed Omega [rad/s]
P_GRAVITY = 1
P_FUS_MASS = 2
P_HINGE_OFFSET = 3     # e
P_BLADE_LENGTH = 4     # L = R - e
P_MPL_NOMINAL = 5      # nominal mass per length (the pitch inertia scales with the actual one)
P_PITCH_INERTIA = 6
P_TWIST = 7
P_RADIUS = 8
P_FLIGHT_SPEED = 9
P_TIP_SPEED = 10
P_RHO = 11
P_LIFT_SLOPE = 12
P_CD0 = 13
P_CHORD = 14
P_PITCH_AERO_DAMPING = 15   # 1.0 / 0.0
P_HORN_ARM = 16
P_HUB = 17             # 17..19 hub position relative to the CG, body axes
P_HOLD_K = 20          # 20..25 airframe hold stiffness
P_HOLD_C = 26          # 26..31 airframe hold damping
P_PITCH_DAMPER_TOTAL = 32   # 1.0: the pitch damper on the total bearing rate, 0.0: elastic only
N_PAR = 33

# Serial or parallel (prange over the runs, numba's threads) kernel, when evaluate(parallel=None):
# below PARALLEL_MIN_BATCH runs always serial (a launch costs more than it saves), from
# PARALLEL_ALWAYS_BATCH always parallel, in between whichever has been faster lately (_Chooser:
# a parallel launch is several times slower than the serial kernel while the other core is busy,
# e.g. on a shared machine). Both give bit-identical results.
PARALLEL_MIN_BATCH = 32
PARALLEL_ALWAYS_BATCH = 4096
_JIT = {'cache': True, 'fastmath': False, 'error_model': 'numpy'}
# The snapshot arrays of the kernels (s_flap .. s_alpha), in their order: ArticulatedRotor._snapshot's.
SNAPSHOT_NAMES = ('flap', 'lag', 'elastic_pitch', 'tip_flap_displacement', 'tip_lag_displacement',
                  'tip_pitch', 'hub_wrench', 'fuselage_rotation', 'fuselage_acceleration',
                  'fuselage_angular_velocity', 'fuselage_angular_acceleration')


# --- small vector helpers (kinematics.py: cross, matvec, rot_x/y/z) ----------------------------
@njit(**_JIT)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(**_JIT)
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(**_JIT)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(**_JIT)
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(**_JIT)
def _neg(a):
    return (-a[0], -a[1], -a[2])


@njit(**_JIT)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**_JIT)
def _col(m, j):
    return (m[0][j], m[1][j], m[2][j])


@njit(**_JIT)
def _matvec(m, v):
    return (_dot(m[0], v), _dot(m[1], v), _dot(m[2], v))


@njit(**_JIT)
def _matTvec(m, v):
    """m^T v."""
    return (m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2])


@njit(**_JIT)
def _matmul(a, b):
    c0, c1, c2 = _col(b, 0), _col(b, 1), _col(b, 2)
    return ((_dot(a[0], c0), _dot(a[0], c1), _dot(a[0], c2)),
            (_dot(a[1], c0), _dot(a[1], c1), _dot(a[1], c2)),
            (_dot(a[2], c0), _dot(a[2], c1), _dot(a[2], c2)))


@njit(**_JIT)
def _rot_diag_rot_t(r, d0, d1, d2):
    """r diag(d0, d1, d2) r^T (an inertia tensor from body to inertial axes)."""
    a = ((r[0][0] * d0, r[0][1] * d1, r[0][2] * d2),
         (r[1][0] * d0, r[1][1] * d1, r[1][2] * d2),
         (r[2][0] * d0, r[2][1] * d1, r[2][2] * d2))
    return ((_dot(a[0], r[0]), _dot(a[0], r[1]), _dot(a[0], r[2])),
            (_dot(a[1], r[0]), _dot(a[1], r[1]), _dot(a[1], r[2])),
            (_dot(a[2], r[0]), _dot(a[2], r[1]), _dot(a[2], r[2])))


@njit(**_JIT)
def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


@njit(**_JIT)
def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


@njit(**_JIT)
def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


@njit(**_JIT)
def _vget(a, body, k):
    """Column k of body's partial (angular) velocities a[body] (3, n_local)."""
    return (a[body, 0, k], a[body, 1, k], a[body, 2, k])


@njit(**_JIT)
def _vset(a, body, k, v):
    a[body, 0, k] = v[0]
    a[body, 1, k] = v[1]
    a[body, 2, k] = v[2]


# --- Kane's generalized inertia of one rigid body (kinematics.body_inertia_terms) --------------
@njit(**_JIT)
def _body_inertia_terms(vp, wp, body, ncol, mass, s, inertia, omega, acc0, alpha0, mm, b, cols):
    """Add M (ncol x ncol on the global columns cols[body]) to mm and the velocity terms to b.

    first_moment s = mass * (CM - O) and inertia J about O, both in inertial axes;
    generalized inertia force = M qddot + b with
        M = m V^T V + W^T J W + W^T [s]x V - V^T [s]x W
        b = V^T (m a0 + alpha0 x s + omega x (omega x s)) + W^T (J alpha0 + omega x J omega + s x a0)
    M is evaluated column by column as V^T (m V - [s]x W) + W^T (J W + [s]x V) (the same four
    terms, grouped: two 3-vector dot products per entry), on and above the diagonal only, and
    mirrored: it is symmetric, which the Cholesky factorization of _solve relies on.
    """
    for bcol in range(ncol):
        v_b = _vget(vp, body, bcol)
        w_b = _vget(wp, body, bcol)
        lin_b = _sub(_scale(mass, v_b), _cross(s, w_b))        # m V - [s]x W
        ang_b = _add(_matvec(inertia, w_b), _cross(s, v_b))    # J W + [s]x V
        gb = cols[body, bcol]
        # M is symmetric (([s]x)^T = -[s]x): the upper triangle, mirrored
        for acol in range(bcol + 1):
            ga = cols[body, acol]
            m_ab = _dot(_vget(vp, body, acol), lin_b) + _dot(_vget(wp, body, acol), ang_b)
            mm[ga, gb] += m_ab
            if acol != bcol:
                mm[gb, ga] += m_ab
    w_s = _cross(omega, s)
    lin = _add(_add(_scale(mass, acc0), _cross(alpha0, s)), _cross(omega, w_s))
    ang = _add(_add(_matvec(inertia, alpha0), _cross(omega, _matvec(inertia, omega))),
               _cross(s, acc0))
    for acol in range(ncol):
        b[cols[body, acol]] += _dot(_vget(vp, body, acol), lin) + _dot(_vget(wp, body, acol), ang)


@njit(**_JIT)
def _solve(a, rhs, n):
    """Solve a x = rhs in place for the symmetric positive definite mass matrix a (its lower
    triangle is overwritten by the Cholesky factor L, rhs by x): half the work of an LU with
    pivoting, and no pivot search. Returns False if a is not positive definite (singular or
    not a mass matrix; numpy.linalg.solve raises LinAlgError for the singular case)."""
    for k in range(n):
        d = a[k, k]
        for c in range(k):
            d -= a[k, c] * a[k, c]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        a[k, k] = d
        inv = 1.0 / d
        for r in range(k + 1, n):
            acc = a[r, k]
            for c in range(k):
                acc -= a[r, c] * a[k, c]
            a[r, k] = acc * inv
    for k in range(n):              # L y = rhs
        acc = rhs[k]
        for c in range(k):
            acc -= a[k, c] * rhs[c]
        rhs[k] = acc / a[k, k]
    for k in range(n - 1, -1, -1):  # L^T x = y
        acc = rhs[k]
        for r in range(k + 1, n):
            acc -= a[r, k] * rhs[r]
        rhs[k] = acc / a[k, k]
    return True


# --- one run ------------------------------------------------------------------------------------
@njit(**_JIT)
def _scratch(n_free):
    """The work arrays of _eval_run (allocated once per batch or run, not per evaluation)."""
    return (np.empty(12), np.empty(12), np.empty(12), np.empty((12, 12)), np.empty((12, 12)),
            np.empty(12), np.empty(12), np.empty(12), np.empty(12), np.empty((n_free, n_free)),
            np.empty(n_free), np.empty((2, 3, 9)), np.empty((2, 3, 9)), np.empty((2, 9), np.int64),
            np.empty((2, 7, 3)), np.empty((2, 3, 3)), np.empty((2, 3)))


@njit(**_JIT)
def _eval_run(i, x, xi, t_i, controls, w, wi, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b,
              trim_load, lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, snapshot,
              store_mass, xdot, js, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch,
              s_hub, s_rot, s_acc, s_omega, s_alpha, s_mass, scratch):
    """The state derivative of one run (ArticulatedRotor.evaluate for one batch row).

    i indexes the run's controls, blade parameters, trim loads and inflow; the state is row xi
    of x (its derivative goes to row xi of xdot), the held loads row wi of w, the snapshot row
    js of the s_* arrays (the mass matrix only if store_mass). Returns False if the mass matrix
    is exactly singular.
    """
    n_q = 12
    n_free = free.shape[0]
    omega_rotor = par[P_OMEGA]
    length = par[P_BLADE_LENGTH]
    radius = par[P_RADIUS]
    q, qd, qdd, mm_fus, mm_bl, b_fus, b_bl, gen_bl, force, lu, rhs, vb, wb, cols, bvec, bmat, bsc = scratch
    # full_state: locked coordinates zero
    for k in range(n_q):
        q[k] = 0.0
        qd[k] = 0.0
    for k in range(n_free):
        q[free[k]] = x[xi, k]
        qd[free[k]] = x[xi, n_free + k]
    alpha_s = controls[i, 3]
    gravity = (par[P_GRAVITY] * np.sin(alpha_s), par[P_GRAVITY] * (0.0 * alpha_s),
               par[P_GRAVITY] * (-np.cos(alpha_s)))

    air_x = -par[P_FLIGHT_SPEED] * np.cos(alpha_s)     # freestream in F0 (x, z)
    air_z0 = -par[P_FLIGHT_SPEED] * np.sin(alpha_s)

    # --- fuselage and hub ------------------------------------------------------------------
    rz, ry, rx = _rot_z(q[5]), _rot_y(q[4]), _rot_x(q[3])
    rzy = _matmul(rz, ry)
    a_yaw = (0.0, 0.0, 1.0)
    a_pitch = _col(rz, 1)
    a_roll = _col(rzy, 0)
    omega_f = _add(_add(_scale(qd[5], a_yaw), _scale(qd[4], a_pitch)), _scale(qd[3], a_roll))
    alpha0_f = _add(_scale(qd[4], _cross(_scale(qd[5], a_yaw), a_pitch)),
                    _scale(qd[3], _cross(_add(_scale(qd[5], a_yaw), _scale(qd[4], a_pitch)),
                                         a_roll)))
    rot_f = _matmul(rzy, rx)
    fus_pos = (q[0], q[1], q[2])
    fus_vel = (qd[0], qd[1], qd[2])
    # hub = fus.offset(R_f hub): v_part - [d]x w_part on the rotation columns, acc0 = 0 + ...
    d_h = _matvec(rot_f, (par[P_HUB], par[P_HUB + 1], par[P_HUB + 2]))
    wxd_h = _cross(omega_f, d_h)
    hub_pos = _add(fus_pos, d_h)
    hub_vel = _add(fus_vel, wxd_h)
    hub_v_roll = _neg(_cross(d_h, a_roll))
    hub_v_pitch = _neg(_cross(d_h, a_pitch))
    hub_v_yaw = _neg(_cross(d_h, a_yaw))
    hub_acc0 = _add(_cross(alpha0_f, d_h), _cross(omega_f, wxd_h))

    for r in range(n_q):
        b_fus[r] = 0.0
        b_bl[r] = 0.0
        gen_bl[r] = 0.0
        for c in range(n_q):
            mm_fus[r, c] = 0.0
            mm_bl[r, c] = 0.0
    # fuselage: local columns 0-5, V = [I 0], W = [0 a_roll a_pitch a_yaw], s = 0, a0 = 0
    for r in range(3):
        for c in range(9):
            vb[0, r, c] = 0.0
            wb[0, r, c] = 0.0
            vb[1, r, c] = 0.0
            wb[1, r, c] = 0.0
    for c in range(6):
        cols[0, c] = c
    vb[0, 0, 0] = 1.0
    vb[0, 1, 1] = 1.0
    vb[0, 2, 2] = 1.0
    _vset(wb, 0, 3, a_roll)
    _vset(wb, 0, 4, a_pitch)
    _vset(wb, 0, 5, a_yaw)
    fus_inertia = _matmul(_matmul(rot_f, ((fus_j[0, 0], fus_j[0, 1], fus_j[0, 2]),
                                          (fus_j[1, 0], fus_j[1, 1], fus_j[1, 2]),
                                          (fus_j[2, 0], fus_j[2, 1], fus_j[2, 2]))),
                          ((rot_f[0][0], rot_f[1][0], rot_f[2][0]),
                           (rot_f[0][1], rot_f[1][1], rot_f[2][1]),
                           (rot_f[0][2], rot_f[1][2], rot_f[2][2])))
    zero3 = (0.0, 0.0, 0.0)
    _body_inertia_terms(vb, wb, 0, 6, par[P_FUS_MASS], zero3, fus_inertia, omega_f, zero3,
                        alpha0_f, mm_fus, b_fus, cols)

    # --- blades ------------------------------------------------------------------------------
    theta0, theta1c, theta1s = controls[i, 0], controls[i, 1], controls[i, 2]
    shaft_axis = _col(rot_f, 2)
    for bi in range(2):
        j = 6 + 3 * bi
        # azimuth psi = Omega t + pi b: blade 2's cos / sin are blade 1's negated
        if bi == 0:
            cpsi, spsi = np.cos(omega_rotor * t_i), np.sin(omega_rotor * t_i)
        else:
            cpsi, spsi = -cpsi, -spsi
        theta_c = theta0 + theta1c * cpsi + theta1s * spsi
        theta_c_rate = omega_rotor * (-theta1c * spsi + theta1s * cpsi)
        theta_c_acc = -omega_rotor ** 2 * (theta1c * cpsi + theta1s * spsi)
        beta, zeta, theta_e = q[j], q[j + 1], q[j + 2]
        beta_d, zeta_d, theta_e_d = qd[j], qd[j + 1], qd[j + 2]
        # shaft: prescribed rotation Omega about the hub's z axis (W unchanged)
        # rot_z(psi + pi): cos(psi + pi) = -cos psi, sin(psi + pi) = -sin psi
        rot_s = _matmul(rot_f, ((-cpsi, spsi, 0.0), (-spsi, -cpsi, 0.0), (0.0, 0.0, 1.0)))
        omega_s = _add(omega_f, _scale(omega_rotor, shaft_axis))
        alpha0_s = _add(alpha0_f, _scale(omega_rotor, _cross(omega_f, shaft_axis)))
        # hinge point = shaft.offset(e x_shaft)
        d_e = _scale(par[P_HINGE_OFFSET], _col(rot_s, 0))
        wxd_e = _cross(omega_s, d_e)
        hp_pos = _add(hub_pos, d_e)
        hp_vel = _add(hub_vel, wxd_e)
        hp_v_roll = _sub(hub_v_roll, _cross(d_e, a_roll))
        hp_v_pitch = _sub(hub_v_pitch, _cross(d_e, a_pitch))
        hp_v_yaw = _sub(hub_v_yaw, _cross(d_e, a_yaw))
        hp_acc0 = _add(_add(hub_acc0, _cross(alpha0_s, d_e)), _cross(omega_s, wxd_e))
        # flap up = rotation about the lead axis, negative
        axis_flap = _neg(_col(rot_s, 1))
        rot_fl = _matmul(rot_s, _rot_y(-beta))
        omega_fl = _add(omega_s, _scale(beta_d, axis_flap))
        alpha0_fl = _add(alpha0_s, _scale(beta_d, _cross(omega_s, axis_flap)))
        # lag (against rotation) about the flapped -z
        axis_lag = _neg(_col(rot_fl, 2))
        rot_l = _matmul(rot_fl, _rot_z(-zeta))
        omega_l = _add(omega_fl, _scale(zeta_d, axis_lag))
        alpha0_l = _add(alpha0_fl, _scale(zeta_d, _cross(omega_fl, axis_lag)))
        # feathering axis; pitch bearing theta = theta_control(psi) + theta_e
        span_axis = _col(rot_l, 0)
        pitch_rate = theta_c_rate + theta_e_d
        rot_b = _matmul(rot_l, _rot_x(theta_c + theta_e))
        omega_b = _add(omega_l, _scale(pitch_rate, span_axis))
        alpha0_b = _add(_add(alpha0_l, _scale(pitch_rate, _cross(omega_l, span_axis))),
                        _scale(theta_c_acc, span_axis))
        # partials on the local columns 0-5 (fuselage) and 6-8 (this blade's hinges)
        for c in range(6):
            cols[bi, c] = c
        for c in range(3):
            cols[bi, 6 + c] = j + c
        vb[bi, 0, 0] = 1.0
        vb[bi, 1, 1] = 1.0
        vb[bi, 2, 2] = 1.0
        _vset(vb, bi, 3, hp_v_roll)
        _vset(vb, bi, 4, hp_v_pitch)
        _vset(vb, bi, 5, hp_v_yaw)
        _vset(wb, bi, 3, a_roll)
        _vset(wb, bi, 4, a_pitch)
        _vset(wb, bi, 5, a_yaw)
        _vset(wb, bi, 6, axis_flap)
        _vset(wb, bi, 7, axis_lag)
        _vset(wb, bi, 8, span_axis)

        mpl = mpl_b[i, bi]
        mass_b = mpl * length
        first_moment = _scale(mass_b * length / 2.0, span_axis)
        mass_scale = mpl / par[P_MPL_NOMINAL]
        i_flap = mpl * length ** 3 / 3.0
        i_pitch = par[P_PITCH_INERTIA] * mass_scale
        inertia = _rot_diag_rot_t(rot_b, i_pitch, i_flap, i_flap + i_pitch)
        _body_inertia_terms(vb, wb, bi, 9, mass_b, first_moment, inertia, omega_b, hp_acc0,
                            alpha0_b, mm_bl, b_bl, cols)

        # aerodynamics at the sections
        f_aero = zero3
        m_aero = zero3
        m_span_sum = 0.0
        theta_total = theta_c + theta_e
        # feathering rate (control + elastic): the section's pitching relative to the flow;
        # the inertial spin about the span from coning and lag does not pitch the airfoil
        # relative to the air it sees (steady in the blade frame)
        rate_sec = pitch_rate                    # the same at every section
        c2_theta, s2_theta = np.cos(2.0 * theta_total), np.sin(2.0 * theta_total)
        for sec in range(r_hinge.shape[0]):
            d_sec = _scale(r_hinge[sec], span_axis)
            v_sec = _add(hp_vel, _cross(omega_b, d_sec))
            # air velocity in F0 relative to the hub: freestream plus inflow
            pos = _sub(_add(hp_pos, d_sec), hub_pos)
            x_r = pos[0] / radius
            y_r = pos[1] / radius
            # psi = 0 over the tail: r cos psi = -x/R, r sin psi = -y/R (Drees, Johnson 4.1.7)
            lam = lam_i[i] * (1.0 - kx[i] * x_r - ky[i] * y_r)
            air = (air_x, 0.0, air_z0 - lam * par[P_TIP_SPEED])
            rel = _matTvec(rot_l, _sub(air, v_sec))            # lag-frame axes
            # aero.blade_loads: U_T = -u_y, U_P = -u_z; c_l = (a/2) sin(2 alpha); c_d = c_d0,
            # alpha = theta_sec - phi, phi = atan2(U_P, U_T) the inflow angle, so
            # sin 2 alpha = sin 2 theta_sec cos 2 phi - cos 2 theta_sec sin 2 phi with
            # cos 2 phi = (U_T^2 - U_P^2) / U^2, sin 2 phi = 2 U_T U_P / U^2 (any quadrant:
            # reverse flow included), and 2 theta_sec = 2 theta + 2 twist (r / R - 0.75) by
            # angle addition from the section's sec_twist: no atan2 / sin per section
            u_t = -rel[1]
            u_p = -rel[2]
            speed_sq = u_t ** 2 + u_p ** 2
            speed = np.sqrt(speed_sq)
            c2s = c2_theta * sec_twist[sec, 0] - s2_theta * sec_twist[sec, 1]
            s2s = s2_theta * sec_twist[sec, 0] + c2_theta * sec_twist[sec, 1]
            if speed_sq > 0.0:
                sin_2alpha = (s2s * (u_t ** 2 - u_p ** 2) - c2s * (2.0 * u_t * u_p)) / speed_sq
            else:                                # atan2(0, 0) = 0: alpha = theta_sec
                sin_2alpha = s2s
            cl = 0.5 * par[P_LIFT_SLOPE] * sin_2alpha
            half_rho_c_q = 0.5 * par[P_RHO] * par[P_CHORD] * speed
            f_lag = (0.0, half_rho_c_q * (-cl * u_p - par[P_CD0] * u_t),
                     half_rho_c_q * (cl * u_t - par[P_CD0] * u_p))
            m_span = 0.0
            if par[P_PITCH_AERO_DAMPING] != 0.0:
                # quasi-steady thin-airfoil pitch damping about c/4, -(pi/8) rho c^3 |U_T| theta_dot
                m_span = (-(np.pi / 8.0) * par[P_RHO] * par[P_CHORD] ** 3 * np.abs(u_t)
                          * rate_sec)
            f_sec = _matvec(rot_l, f_lag)
            f_aero = _add(f_aero, _scale(weights[sec], f_sec))
            m_aero = _add(m_aero, _scale(weights[sec], _cross(d_sec, f_sec)))
            m_span_sum += weights[sec] * m_span
        m_aero = _add(m_aero, _scale(m_span_sum, span_axis))
        f_ext = _add(f_aero, _scale(mass_b, gravity))
        m_ext = _add(m_aero, _cross(first_moment, gravity))
        if has_w:
            m_ext = _add(m_ext, _add(_add(_scale(w[wi, 3 * bi], axis_flap),
                                          _scale(w[wi, 3 * bi + 1], axis_lag)),
                                     _scale(w[wi, 3 * bi + 2], span_axis)))
        for c in range(9):
            gen_bl[cols[bi, c]] += _dot(_vget(vb, bi, c), f_ext) + _dot(_vget(wb, bi, c), m_ext)

        # kept for the snapshot
        bvec[bi, 0, 0], bvec[bi, 0, 1], bvec[bi, 0, 2] = hp_pos
        bvec[bi, 1, 0], bvec[bi, 1, 1], bvec[bi, 1, 2] = hp_acc0
        bvec[bi, 2, 0], bvec[bi, 2, 1], bvec[bi, 2, 2] = alpha0_b
        bvec[bi, 3, 0], bvec[bi, 3, 1], bvec[bi, 3, 2] = omega_b
        bvec[bi, 4, 0], bvec[bi, 4, 1], bvec[bi, 4, 2] = first_moment
        bvec[bi, 5, 0], bvec[bi, 5, 1], bvec[bi, 5, 2] = f_ext
        bvec[bi, 6, 0], bvec[bi, 6, 1], bvec[bi, 6, 2] = m_ext
        for r in range(3):
            for c in range(3):
                bmat[bi, r, c] = inertia[r][c]
        bsc[bi, 0] = mass_b
        bsc[bi, 1] = theta_c
        bsc[bi, 2] = pitch_rate

    # applied generalized forces minus velocity terms, mass matrix
    for r in range(n_q):
        force[r] = (-b_fus[r] - b_bl[r]) + gen_bl[r]
    # joints, airframe hold, trim loads
    for bi in range(2):
        j = 6 + 3 * bi
        force[j + 1] -= lag_c_b[i, bi] * qd[j + 1]
        k_pitch = k_link_b[i, bi] * par[P_HORN_ARM] ** 2
        damper_rate = bsc[bi, 2] if par[P_PITCH_DAMPER_TOTAL] > 0.5 else qd[j + 2]
        force[j + 2] -= k_pitch * q[j + 2] + pitch_c_b[i, bi] * damper_rate
    for r in range(6):
        force[r] += trim_load[i, r] - par[P_HOLD_K + r] * q[r] - par[P_HOLD_C + r] * qd[r]
    if has_w:
        for r in range(6):
            force[r] += w[wi, 6 + r]

    for a in range(n_free):
        rhs[a] = force[free[a]]
        for c in range(n_free):
            lu[a, c] = mm_fus[free[a], free[c]] + mm_bl[free[a], free[c]]
            if snapshot and store_mass:
                s_mass[js, a, c] = lu[a, c]
    ok = _solve(lu, rhs, n_free)
    for k in range(n_free):
        xdot[xi, k] = x[xi, n_free + k]
        xdot[xi, n_free + k] = rhs[k]
    if not snapshot:
        return ok

    # --- snapshot: the physical quantities the sensors read (ArticulatedRotor._snapshot) -----
    for k in range(n_q):
        qdd[k] = 0.0
    for k in range(n_free):
        qdd[free[k]] = rhs[k]
    force_h = zero3
    moment_h = zero3
    for bi in range(2):
        j = 6 + 3 * bi
        hp_pos = (bvec[bi, 0, 0], bvec[bi, 0, 1], bvec[bi, 0, 2])
        acc0 = (bvec[bi, 1, 0], bvec[bi, 1, 1], bvec[bi, 1, 2])
        alpha0 = (bvec[bi, 2, 0], bvec[bi, 2, 1], bvec[bi, 2, 2])
        omega = (bvec[bi, 3, 0], bvec[bi, 3, 1], bvec[bi, 3, 2])
        first_moment = (bvec[bi, 4, 0], bvec[bi, 4, 1], bvec[bi, 4, 2])
        f_ext = (bvec[bi, 5, 0], bvec[bi, 5, 1], bvec[bi, 5, 2])
        m_ext = (bvec[bi, 6, 0], bvec[bi, 6, 1], bvec[bi, 6, 2])
        inertia = ((bmat[bi, 0, 0], bmat[bi, 0, 1], bmat[bi, 0, 2]),
                   (bmat[bi, 1, 0], bmat[bi, 1, 1], bmat[bi, 1, 2]),
                   (bmat[bi, 2, 0], bmat[bi, 2, 1], bmat[bi, 2, 2]))
        mass_b = bsc[bi, 0]
        acc_v = zero3
        alpha_v = zero3
        for c in range(9):
            qc = qdd[cols[bi, c]]
            acc_v = _add(acc_v, _scale(qc, _vget(vb, bi, c)))
            alpha_v = _add(alpha_v, _scale(qc, _vget(wb, bi, c)))
        acc_o = _add(acc_v, acc0)
        alpha = _add(alpha_v, alpha0)
        w_s = _cross(omega, first_moment)
        # wrench the hub applies to each blade, at its hinge (Newton-Euler of the blade)
        f_hub_on_blade = _sub(_add(_add(_scale(mass_b, acc_o), _cross(alpha, first_moment)),
                                   _cross(omega, w_s)), f_ext)
        m_hub_on_blade = _sub(_add(_add(_matvec(inertia, alpha),
                                        _cross(omega, _matvec(inertia, omega))),
                                   _cross(first_moment, acc_o)), m_ext)
        d_o = _sub(hp_pos, hub_pos)
        force_h = _add(force_h, f_hub_on_blade)
        moment_h = _add(moment_h, _add(m_hub_on_blade, _cross(d_o, f_hub_on_blade)))
        theta_e = q[j + 2]
        s_flap[js, bi] = q[j]
        s_lag[js, bi] = q[j + 1]
        s_pitch[js, bi] = theta_e
        # flap hinge first, then lag on the flapped blade: tip = L (cb cz, -sz, sb cz)
        s_tip_flap[js, bi] = length * np.sin(q[j]) * np.cos(q[j + 1])
        s_tip_lag[js, bi] = length * np.sin(q[j + 1])
        s_tip_pitch[js, bi] = bsc[bi, 1] + theta_e + 0.25 * par[P_TWIST]
    f_body = _matTvec(rot_f, _neg(force_h))
    m_body = _matTvec(rot_f, _neg(moment_h))
    for k in range(3):
        s_hub[js, k] = f_body[k]
        s_hub[js, 3 + k] = m_body[k]
        s_acc[js, k] = qdd[k]
        for c in range(3):
            s_rot[js, k, c] = rot_f[k][c]
    s_omega[js, 0], s_omega[js, 1], s_omega[js, 2] = omega_f
    fus_alpha = _add(_add(_add(_scale(qdd[3], a_roll), _scale(qdd[4], a_pitch)),
                          _scale(qdd[5], a_yaw)), alpha0_f)
    s_alpha[js, 0], s_alpha[js, 1], s_alpha[js, 2] = fus_alpha
    return ok


# --- runs lo..hi-1 of the batch -------------------------------------------------------------
@njit(**_JIT)
def _chunk(lo, hi, x, t, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load,
           lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, snapshot, xdot, s_flap,
           s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot, s_acc, s_omega,
           s_alpha, s_mass, singular):
    """Runs lo..hi-1 with one set of scratch arrays (the batch loop of ArticulatedRotor.evaluate)."""
    scratch = _scratch(free.shape[0])
    for i in range(lo, hi):
        wi = i if has_w else 0
        ok = _eval_run(i, x, i, t[i], controls, w, wi, has_w, mpl_b, lag_c_b,
                       k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j, r_hinge,
                       weights, sec_twist, free, snapshot, True, xdot, i, s_flap, s_lag, s_pitch,
                       s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha,
                       s_mass, scratch)
        singular[i] = not ok


@njit(parallel=True, **_JIT)
def _batch_parallel(x, t, controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load,
                    lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, snapshot, xdot,
                    s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot,
                    s_acc, s_omega, s_alpha, s_mass, singular, n_chunks):
    nb = x.shape[0]
    for c in prange(n_chunks):
        _chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x, t, controls, w, has_w, mpl_b,
               lag_c_b, k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j, r_hinge,
               weights, sec_twist, free, snapshot, xdot, s_flap, s_lag, s_pitch, s_tip_flap,
               s_tip_lag, s_tip_pitch, s_hub, s_rot, s_acc, s_omega, s_alpha, s_mass, singular)


@njit(**_JIT)
def _unkept_snapshot():
    """One snapshot row (s_flap .. s_alpha, then a 1 x 1 mass matrix) for samples not kept."""
    return (np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2)),
            np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 6)), np.empty((1, 3, 3)),
            np.empty((1, 3)), np.empty((1, 3)), np.empty((1, 3)), np.empty((1, 1, 1)))


# --- whole flights: the RK4 loop of integrate.py inside the kernel ---------------------------
@njit(**_JIT)
def _fly_chunk(lo, hi, x0, t_s, dt_s, substeps, controls, w, has_w, mpl_b, lag_c_b, k_link_b,
               pitch_c_b, trim_load, lam_i, kx, ky, par_s, inject, base, gust, has_gust, ratio,
               dyn, e_step, g_step, mean, q_force, radius, fus_j, r_hinge, weights, sec_twist, free,
               keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub,
               s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end, singular):
    """Fly runs lo..hi-1 over the T = len(t_s) sample intervals, each run to its end in turn.

    The arithmetic is integrate.rk4_interval's, element by element in the same order, so a
    flight gives bit for bit what the Python loop over samples gives with the numba backend.
    Sample k starts at azimuth time t_s[k], lasts dt_s[k] (substeps RK4 steps) under the held
    loads w[r T + k] and the parameters par_s[k] (par_s[0] if it has one row). inject: the
    run's inflow (lam_i, kx, ky) is set per sample from base (B, 3) = (lambda_0, lambda_s,
    lambda_c) + the dynamic-inflow states (dyn: their exact step, e_step and g_step, driven by
    the hub wrench at the sample's start minus mean) + the gust gust[r T + k], times ratio[k]
    (realistic.py). keep: the snapshot at the start of samples k >= k_rec goes to row
    r (T - k_rec) + k - k_rec of the s_* arrays.
    """
    n_x = x0.shape[1]
    n_t = t_s.shape[0]
    n_rec = n_t - k_rec
    n_par = par_s.shape[0]
    scratch = _scratch(free.shape[0])
    xst = np.empty((1, n_x))
    stages = np.empty((4, 1, n_x))   # the RK4 slopes k1..k4
    k1, k2, k3, k4 = stages[0], stages[1], stages[2], stages[3]
    xc = np.empty(n_x)
    # one snapshot row for the samples that are not kept (the dynamic inflow reads its hub wrench)
    (t_flap, t_lag, t_pitch, t_tip_flap, t_tip_lag, t_tip_pitch, t_hub, t_rot, t_acc, t_omega,
     t_alpha, t_mass) = _unkept_snapshot()
    for r in range(lo, hi):
        for j in range(n_x):
            xc[j] = x0[r, j]
            if store_states:
                states[r, 0, j] = xc[j]
        d0, d1, d2 = 0.0, 0.0, 0.0          # dynamic-inflow perturbation (lambda_0, _s, _c)
        c0, c1, c2 = 0.0, 0.0, 0.0          # its loads (C_T, C_adv, C_aft) at the sample's start
        ok = True
        for k in range(n_t):
            par = par_s[k if n_par > 1 else 0]
            if inject:
                l0, l1, l2 = base[r, 0] + d0, base[r, 1] + d1, base[r, 2] + d2
                if has_gust:
                    g = r * n_t + k
                    l0, l1, l2 = l0 + gust[g, 0], l1 + gust[g, 1], l2 + gust[g, 2]
                l0, l1, l2 = l0 * ratio[k], l1 * ratio[k], l2 * ratio[k]
                lam_i[r] = l0
                kx[r] = l2 / l0
                ky[r] = l1 / l0
            t = t_s[k]
            h = dt_s[k] / substeps
            half = 0.5 * h
            sixth = h / 6.0
            wi = r * n_t + k if has_w else 0
            record = keep and k >= k_rec
            js = r * n_rec + (k - k_rec) if record else 0
            for sub in range(substeps):
                ti = t + sub * h
                snap = sub == 0 and (record or dyn)
                for j in range(n_x):
                    xst[0, j] = xc[j]
                if record:
                    ok = _eval_run(r, xst, 0, ti, controls, w, wi, has_w, mpl_b, lag_c_b,
                                   k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j,
                                   r_hinge, weights, sec_twist, free, snap, False, k1, js, s_flap,
                                   s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub,
                                   s_rot, s_acc, s_omega, s_alpha, t_mass, scratch)
                else:
                    ok = _eval_run(r, xst, 0, ti, controls, w, wi, has_w, mpl_b, lag_c_b,
                                   k_link_b, pitch_c_b, trim_load, lam_i, kx, ky, par, fus_j,
                                   r_hinge, weights, sec_twist, free, snap, False, k1, 0, t_flap,
                                   t_lag, t_pitch, t_tip_flap, t_tip_lag, t_tip_pitch, t_hub,
                                   t_rot, t_acc, t_omega, t_alpha, t_mass, scratch)
                if snap and dyn:
                    if record:
                        h2, h3, h4 = s_hub[js, 2], s_hub[js, 3], s_hub[js, 4]
                    else:
                        h2, h3, h4 = t_hub[0, 2], t_hub[0, 3], t_hub[0, 4]
                    c0 = (h2 - mean[2]) / q_force
                    c1 = -(h3 - mean[3]) / (q_force * radius)
                    c2 = (h4 - mean[4]) / (q_force * radius)
                # k2, k3, k4: each from the state advanced along the previous slope (RK4)
                for stage in range(1, 4):
                    step = half if stage < 3 else h
                    prev = stages[stage - 1]
                    for j in range(n_x):
                        xst[0, j] = xc[j] + step * prev[0, j]
                    if ok:
                        ok = _eval_run(r, xst, 0, ti + step, controls, w, wi, has_w, mpl_b,
                                       lag_c_b, k_link_b, pitch_c_b, trim_load, lam_i, kx, ky,
                                       par, fus_j, r_hinge, weights, sec_twist, free, False, False,
                                       stages[stage], 0, t_flap, t_lag, t_pitch, t_tip_flap,
                                       t_tip_lag, t_tip_pitch, t_hub, t_rot, t_acc, t_omega,
                                       t_alpha, t_mass, scratch)
                if not ok:
                    break
                for j in range(n_x):
                    xc[j] = xc[j] + sixth * (k1[0, j] + 2.0 * k2[0, j] + 2.0 * k3[0, j] + k4[0, j])
            if not ok:
                break
            if dyn:    # lam+ = E lam + G C (realistic.inflow_step), C held over the sample
                n0 = (d0 * e_step[0, 0] + d1 * e_step[0, 1] + d2 * e_step[0, 2]
                      + (c0 * g_step[0, 0] + c1 * g_step[0, 1] + c2 * g_step[0, 2]))
                n1 = (d0 * e_step[1, 0] + d1 * e_step[1, 1] + d2 * e_step[1, 2]
                      + (c0 * g_step[1, 0] + c1 * g_step[1, 1] + c2 * g_step[1, 2]))
                n2 = (d0 * e_step[2, 0] + d1 * e_step[2, 1] + d2 * e_step[2, 2]
                      + (c0 * g_step[2, 0] + c1 * g_step[2, 1] + c2 * g_step[2, 2]))
                d0, d1, d2 = n0, n1, n2
            if store_states:
                for j in range(n_x):
                    states[r, k + 1, j] = xc[j]
        singular[r] = not ok
        for j in range(n_x):
            x_end[r, j] = xc[j]


@njit(parallel=True, **_JIT)
def _fly_parallel(x0, t_s, dt_s, substeps, controls, w, has_w, mpl_b, lag_c_b, k_link_b,
                  pitch_c_b, trim_load, lam_i, kx, ky, par_s, inject, base, gust, has_gust, ratio,
                  dyn, e_step, g_step, mean, q_force, radius, fus_j, r_hinge, weights, sec_twist,
                  free, keep, k_rec, s_flap, s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch,
                  s_hub, s_rot, s_acc, s_omega, s_alpha, store_states, states, x_end, singular,
                  n_chunks):
    nb = x0.shape[0]
    for c in prange(n_chunks):
        _fly_chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x0, t_s, dt_s, substeps,
                   controls, w, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load, lam_i, kx,
                   ky, par_s, inject, base, gust, has_gust, ratio, dyn, e_step, g_step, mean,
                   q_force, radius, fus_j, r_hinge, weights, sec_twist, free, keep, k_rec, s_flap,
                   s_lag, s_pitch, s_tip_flap, s_tip_lag, s_tip_pitch, s_hub, s_rot, s_acc,
                   s_omega, s_alpha, store_states, states, x_end, singular)


# --- Python side ---------------------------------------------------------------------------------
def pack_parameters(rotor) -> np.ndarray:
    """The scalar parameters of `rotor` in the P_* layout."""
    p = rotor.params
    par = np.empty(N_PAR)
    par[:P_HUB] = (p.rotor_speed, p.gravity, p.fuselage_mass, p.hinge_offset, p.blade_length,
                   p.mass_per_length, p.pitch_inertia, p.twist, p.radius, p.flight_speed,
                   p.tip_speed, p.air_density, p.lift_curve_slope, p.profile_drag, p.chord,
                   1.0 if p.pitch_aero_damping else 0.0, p.pitch_horn_arm)
    par[P_HUB:P_HUB + 3] = rotor.hub
    par[P_HOLD_K:P_HOLD_K + 6] = rotor.hold_stiffness
    par[P_HOLD_C:P_HOLD_C + 6] = rotor.hold_damping
    par[P_PITCH_DAMPER_TOTAL] = 1.0 if p.pitch_damper_rate == 'total' else 0.0
    return par


def section_twist(rotor) -> np.ndarray:
    """(cos, sin) of twice each section's twist angle twist (r / R - 0.75), (S, 2): the kernel's
    sections' pitch theta + twist (r / R - 0.75) by angle addition (aero.blade_loads' sin 2 alpha)."""
    p = rotor.params
    two_twist = 2.0 * p.twist * (np.asarray(rotor.r_abs, float) / p.radius - 0.75)
    return np.ascontiguousarray(np.stack([np.cos(two_twist), np.sin(two_twist)], axis=1))


def _f64(a, shape):
    """C-contiguous, writable float64 array of `shape` (numba compiles one signature)."""
    if (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == shape
            and a.flags.c_contiguous and a.flags.writeable):
        return a
    out = np.empty(shape)
    out[...] = a          # broadcasts as numpy.broadcast_to would (and raises like it)
    return out


def inflow(rotor, alpha_s):
    """(lam_i, kx, ky) per run, with the same cache as ArticulatedRotor._air_velocity."""
    cached = rotor._inflow_cache
    if cached is None or cached[0].shape != alpha_s.shape or not np.array_equal(cached[0], alpha_s):
        cached = (alpha_s.copy(), *aero.momentum_inflow(rotor.params, rotor.thrust_coefficient,
                                                        alpha_s))
        rotor._inflow_cache = cached
    return cached[1:]


class _Chooser:
    """Per batch-size octave, moving averages of the serial and parallel cost per run; picks the
    cheaper, and now and then tries the other one (the load of the machine changes): that fresh
    sample replaces its stale average. An exploration that loses doubles the interval to the next
    one (up to EXPLORE_MAX calls), one that wins resets it to EXPLORE."""

    EXPLORE = 200
    EXPLORE_MAX = 3200

    def __init__(self):
        self.stats = {}   # octave -> [serial s/run, parallel s/run, calls, interval, next exploration]
        self.warm = [False, False]
        self.exploring = False

    @staticmethod
    def _parallel_wins(st):
        return st[1] < 0.8 * st[0]       # parallel only when clearly cheaper

    def pick(self, nb):
        self.exploring = False
        if nb < PARALLEL_MIN_BATCH or get_num_threads() < 2:
            return False
        if nb >= PARALLEL_ALWAYS_BATCH:
            return True
        st = self.stats.setdefault(nb.bit_length(), [None, None, 0, self.EXPLORE, self.EXPLORE])
        st[2] += 1
        if st[0] is None or st[1] is None:
            return st[0] is not None
        faster = self._parallel_wins(st)
        if st[2] >= st[4]:
            self.exploring = True
            return not faster
        return faster

    def record(self, nb, parallel, seconds):
        if not self.warm[parallel]:      # the first call compiles or loads the kernel
            self.warm[parallel] = True
            return
        st = self.stats.get(nb.bit_length())
        if st is None:
            return
        old = st[parallel]
        st[parallel] = seconds / nb if old is None or self.exploring else 0.5 * old + 0.5 * seconds / nb
        if self.exploring and st[0] is not None and st[1] is not None:
            lost = self._parallel_wins(st) != parallel
            st[3] = min(2 * st[3], self.EXPLORE_MAX) if lost else self.EXPLORE
            st[4] = st[2] + st[3]
        self.exploring = False


_CHOOSER = _Chooser()


def _blade_arrays(rotor, blade, nb):
    """Per run and blade (nb, 2): mass per length, lag damping, pitch-link stiffness, pitch
    damping (`blade`, else the rotor's own), and the trim loads (nb, 6), as the kernels take them."""
    bp = blade or rotor.blade
    return (_f64(bp['mass_per_length'], (nb, 2)), _f64(bp['lag_damping'], (nb, 2)),
            _f64(bp['pitch_link_stiffness'], (nb, 2)), _f64(bp['pitch_damping'], (nb, 2)),
            _f64(rotor.trim_load, (nb, 6)))


def evaluate(rotor, x, t, controls, w=None, blade=None, snapshot=False, parallel=None):
    """ArticulatedRotor.evaluate computed by the numba kernel (same arguments and results)."""
    x = np.asarray(x, float)
    if x.ndim != 2 or x.shape[1] != rotor.n_x:
        raise ValueError(f'x must be (B, {rotor.n_x}), got {x.shape}')
    nb = x.shape[0]
    x = _f64(x, x.shape)
    t = _f64(t, (nb,))
    controls = _f64(controls, (nb, 4))
    mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load = _blade_arrays(rotor, blade, nb)
    lam_i, kx, ky = (_f64(v, (nb,)) for v in inflow(rotor, controls[:, 3]))
    has_w = w is not None
    w_arr = _f64(w, (nb, 12)) if has_w else np.zeros((1, 12))
    free = np.ascontiguousarray(rotor.free, np.int64)
    n_free = free.shape[0]
    par = pack_parameters(rotor)
    fus_j = _f64(rotor.fus_inertia, (3, 3))
    r_hinge = _f64(rotor.r_hinge, rotor.r_hinge.shape)
    weights = _f64(rotor.weights, rotor.weights.shape)
    sec_twist = section_twist(rotor)
    xdot = np.empty((nb, 2 * n_free))
    ns = nb if snapshot else 1
    snap = (np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)),
            np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 6)), np.empty((ns, 3, 3)),
            np.empty((ns, 3)), np.empty((ns, 3)), np.empty((ns, 3)),
            np.empty((ns, n_free, n_free)))
    singular = np.zeros(nb, np.bool_)
    args = (x, t, controls, w_arr, has_w, mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load,
            lam_i, kx, ky, par, fus_j, r_hinge, weights, sec_twist, free, bool(snapshot), xdot,
            *snap, singular)
    auto = parallel is None
    if auto:
        parallel = _CHOOSER.pick(nb)
        start = time.perf_counter()
    threads = get_num_threads() if parallel else 1
    if threads > 1 and nb > 1:
        _batch_parallel(*args, min(nb, threads))
    else:
        _chunk(0, nb, *args)
    if auto:
        _CHOOSER.record(nb, parallel and threads > 1, time.perf_counter() - start)
    if singular.any():
        raise np.linalg.LinAlgError('Singular matrix')
    if not snapshot:
        return xdot
    return xdot, dict(zip(SNAPSHOT_NAMES + ('mass_matrix',), snap))


def flight_outputs(nb, n_t, n_x, keep_from, store_states):
    """The flight kernels' output arrays (fly, deviation.fly): (keep, k_rec, the snapshot arrays
    in SNAPSHOT_NAMES' order with leading axis nb (n_t - keep_from), states, x_end, singular)."""
    keep = keep_from is not None
    k_rec = int(keep_from) if keep else 0
    ns = nb * (n_t - k_rec) if keep else 1
    snap = (np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)),
            np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 6)), np.empty((ns, 3, 3)),
            np.empty((ns, 3)), np.empty((ns, 3)), np.empty((ns, 3)))
    states = np.empty((nb, n_t + 1, n_x) if store_states else (1, 1, n_x))
    return keep, k_rec, snap, states, np.empty((nb, n_x)), np.zeros(nb, np.bool_)


def fly(rotor, x0, t_start, dt, controls, *, substeps, noise=None, blade=None, keep_from=None,
        store_states=True, par_per_sample=None, injection=None, parallel=None):
    """Integrate runs x0 (B, n_x) over T = len(t_start) sample intervals in one kernel call.

    t_start (T,): the azimuth time of each interval's start [s]; dt (T,): its length; controls
    (B, 4); noise (B, T, 12) held loads or None; blade: per-run overrides (B, 2) as evaluate's.
    keep_from: None (no snapshots) or the first sample whose start snapshot is kept.
    par_per_sample: (T, N_PAR) packed parameters per sample (a varying rotor speed), else the
    rotor's. injection: None (the rotor's momentum inflow) or a dict with base (B, 3), gust
    (B, T, 3) or None, ratio (T,) and dynamic: None or (e_step, g_step, mean (6,), q_force,
    radius) (realistic.py). parallel: None = over numba's threads when there are several runs.
    Returns (states (B, T + 1, n_x) or the final states (B, n_x), snapshot dict of arrays with
    leading axes (B * (T - keep_from),) or None).
    """
    x0 = np.asarray(x0, float)
    if x0.ndim != 2 or x0.shape[1] != rotor.n_x:
        raise ValueError(f'x0 must be (B, {rotor.n_x}), got {x0.shape}')
    nb, n_x = x0.shape
    x0 = _f64(x0, x0.shape)
    t_s = _f64(t_start, np.shape(t_start))
    n_t = t_s.shape[0]
    dt_s = _f64(dt, (n_t,))
    controls = _f64(controls, (nb, 4))
    mpl_b, lag_c_b, k_link_b, pitch_c_b, trim_load = _blade_arrays(rotor, blade, nb)
    has_w = noise is not None
    w = _f64(noise, (nb, n_t, 12)).reshape(nb * n_t, 12) if has_w else np.zeros((1, 12))
    par_s = (pack_parameters(rotor)[None] if par_per_sample is None
             else _f64(par_per_sample, (n_t, N_PAR)))
    inject = injection is not None
    if inject:
        lam_i, kx, ky = np.empty(nb), np.empty(nb), np.empty(nb)
        base = _f64(injection['base'], (nb, 3))
        has_gust = injection.get('gust') is not None
        gust = _f64(injection['gust'], (nb, n_t, 3)).reshape(nb * n_t, 3) if has_gust else np.zeros((1, 3))
        ratio = _f64(injection['ratio'], (n_t,))
        dynamic = injection.get('dynamic')
    else:
        lam_i, kx, ky = (_f64(v, (nb,)).copy() for v in inflow(rotor, controls[:, 3]))
        base, gust, has_gust, ratio, dynamic = np.zeros((1, 3)), np.zeros((1, 3)), False, np.ones(1), None
    dyn = dynamic is not None
    if dyn:
        e_step, g_step, mean, q_force, radius = dynamic
        e_step, g_step, mean = _f64(e_step, (3, 3)), _f64(g_step, (3, 3)), _f64(mean, (6,))
    else:
        e_step, g_step, mean, q_force, radius = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(6), 1.0, 1.0
    keep, k_rec, snap, states, x_end, singular = flight_outputs(nb, n_t, n_x, keep_from,
                                                                store_states)
    args = (x0, t_s, dt_s, int(substeps), controls, w, has_w, mpl_b, lag_c_b, k_link_b,
            pitch_c_b, trim_load, lam_i, kx, ky, par_s, inject, base, gust, has_gust, ratio, dyn,
            e_step, g_step, mean, float(q_force), float(radius), _f64(rotor.fus_inertia, (3, 3)),
            _f64(rotor.r_hinge, rotor.r_hinge.shape), _f64(rotor.weights, rotor.weights.shape),
            section_twist(rotor), np.ascontiguousarray(rotor.free, np.int64),
            keep, k_rec, *snap, bool(store_states), states, x_end, singular)
    fly_over_runs(_fly_chunk, _fly_parallel, nb, args, parallel)
    if singular.any():
        raise np.linalg.LinAlgError('Singular matrix')
    return (states if store_states else x_end), (dict(zip(SNAPSHOT_NAMES, snap)) if keep else None)
