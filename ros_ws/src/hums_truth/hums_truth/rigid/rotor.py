"""Two rigid articulated blades on a rigid fuselage: the nonlinear truth equations of motion.

Generalized coordinates q (12):
    0-2   fuselage CG displacement x, y, z (inertial trim frame F0, x forward, y left, z up
          along the trimmed shaft)          [m]
    3-5   fuselage roll, pitch, yaw (Euler Z-Y-X)                                  [rad]
    6+3b  blade b flap beta (up +), lag zeta (lag +), elastic pitch theta_e        [rad]
Azimuth psi_b = Omega t + b pi (blade 0 over the tail at t = 0, the tacho pulse); rotation is
counter-clockwise seen from above, so the advancing side is to starboard (psi = 90 deg).

Kinematic chain per blade: F0 -> fuselage (x, y, z, yaw, pitch, roll) -> hub (offset h) ->
shaft (prescribed Omega) -> hinge offset e -> flap hinge -> lag hinge (coincident) -> pitch
bearing (theta = theta_control(psi) + theta_e). The pitch link is a torsional spring
k_link * arm^2 on theta_e, the pitch damper acts on the total pitch-bearing rate (parameter
pitch_damper_rate: 'elastic' = on theta_e_dot only), the lag damper
on zeta_dot. Kane's method (kinematics.py) gives M(q, t) qddot = Q(q, qdot, t) - b(q, qdot, t):
the nonlinear form of the spec's M, C, K system (E14), linearized in linearize.py.
Blade mass: uniform line mass from the hinge to the tip plus a chordwise distribution that gives
the pitch inertia about the feathering axis (it supplies the propeller moment, Omega^2 I_theta).
"""
from __future__ import annotations

import os

import numpy as np

from .. import aero
from .faults import Fault, blade_parameters
from .kinematics import Motion, body_inertia_terms, cross, matvec, rot_x, rot_y, rot_z

try:   # numba backend of evaluate (fast_eom.py); the numpy code below is the reference
    from . import fast_eom
except ImportError:   # pragma: no cover - numba not installed
    fast_eom = None
BACKENDS = ('numba', 'numpy')

COORDINATES = ('fuselage_x', 'fuselage_y', 'fuselage_z', 'fuselage_roll', 'fuselage_pitch',
               'fuselage_yaw', 'flap_b1', 'lag_b1', 'pitch_b1', 'flap_b2', 'lag_b2', 'pitch_b2')
N_Q = len(COORDINATES)
FUSELAGE = (0, 1, 2, 3, 4, 5)
LAG = (7, 10)
PITCH = (8, 11)
FLAP = (6, 9)
# Process-noise inputs w: unmodelled loads, physical units.
NOISE_INPUTS = ('flap_moment_b1', 'lag_moment_b1', 'pitch_moment_b1',
                'flap_moment_b2', 'lag_moment_b2', 'pitch_moment_b2',
                'fuselage_fx', 'fuselage_fy', 'fuselage_fz',
                'fuselage_mx', 'fuselage_my', 'fuselage_mz')
N_W = len(NOISE_INPUTS)
LAG_MOMENT_INPUTS = (NOISE_INPUTS.index('lag_moment_b1'), NOISE_INPUTS.index('lag_moment_b2'))


def lag_euler_inertia(params, mass_per_length) -> np.ndarray:
    """e S + I of each blade about its lag hinge [kg m^2]: a shaft angular acceleration Omega'
    loads the lag hinge with the Euler moment Omega' (e S + I) (S, I: the blade's static moment
    and inertia about the hinge, uniform mass per length over hinge to tip)."""
    length = params.blade_length
    mpl = np.asarray(mass_per_length, float)
    return params.hinge_offset * mpl * length ** 2 / 2.0 + mpl * length ** 3 / 3.0

_EX, _EY, _EZ = np.eye(3)


class ArticulatedRotor:
    """Nonlinear equations of one hypothesis (parameters + fault) of the articulated rotor.

    locked: coordinate groups held at zero ('fuselage', 'lag', 'pitch'): a fixed shaft, a rigid
    lag or a rigid control system (used by the textbook checks); the state holds the free ones.
    backend: 'numba' (fast_eom.py, the default when numba imports) or 'numpy' (this file's
    vectorised code, the reference); both compute the same thing. The environment variable
    HUMS_EOM_BACKEND sets the default.
    """

    def __init__(self, params, fault: Fault | None = None, *, locked=(), n_sections: int = 12,
                 backend: str | None = None):
        if backend is None:   # HUMS_EOM_BACKEND=numpy selects the reference everywhere
            backend = os.environ.get('HUMS_EOM_BACKEND') or ('numpy' if fast_eom is None else 'numba')
        if backend not in BACKENDS:
            raise ValueError(f'backend {backend!r}: use one of {BACKENDS}')
        if backend == 'numba' and fast_eom is None:
            raise ValueError("backend 'numba' needs the numba package")
        self.backend = backend
        unknown = set(locked) - {'fuselage', 'lag', 'pitch'}
        if unknown:
            raise ValueError(f'unknown locked groups {sorted(unknown)}')
        self.params = params
        self.fault = fault
        self.locked = tuple(sorted(locked))
        held = set()
        for group, idx in (('fuselage', FUSELAGE), ('lag', LAG), ('pitch', PITCH)):
            if group in locked:
                held.update(idx)
        self.free = np.array([i for i in range(N_Q) if i not in held])
        self.n_free = len(self.free)
        self.n_x = 2 * self.n_free
        self.blade = blade_parameters(params, fault)
        self.r_hinge, self.weights, self.r_abs = aero.section_points(params, n_sections)
        p = params
        self.hub = np.asarray(p.hub_position, float)
        self.fus_inertia = np.diag(p.fuselage_inertia)
        # airframe hold (data/articulated.yaml, fuselage): x, y, z and yaw at the low position /
        # heading bandwidth, roll and pitch at the attitude bandwidth (docs/rotor.md, Fuselage)
        omega_hold = 2 * np.pi * np.array([p.hold_frequency_position] * 3 + [p.hold_frequency] * 2
                                          + [p.hold_frequency_position])
        mass6 = np.array([p.fuselage_mass] * 3 + list(p.fuselage_inertia))
        self.hold_stiffness = mass6 * omega_hold ** 2
        self.hold_damping = 2 * p.hold_damping_ratio * mass6 * omega_hold
        self.noise_sigma = np.array([p.flap_moment, p.lag_moment, p.pitch_moment] * 2
                                    + [p.fuselage_force] * 3 + [p.fuselage_moment] * 3)
        self._inflow_cache = None
        self.trim_load = np.zeros(6)   # steady airframe loads balancing the trimmed rotor (trim.py)
        # Trim targets: fuselage weight (the blades' weight is in the hub loads) and drag.
        self.target_lift = p.fuselage_mass * p.gravity
        self.target_propulsive = 0.5 * p.air_density * p.flight_speed ** 2 * p.fuselage_flat_plate_area
        blade_mass = p.mass_per_length * p.blade_length
        thrust = self.target_lift + p.blades * blade_mass * p.gravity
        dynamic = p.air_density * np.pi * p.radius ** 2 * p.tip_speed ** 2
        self.thrust_coefficient = thrust / dynamic if dynamic > 0 else 0.0   # vacuum: no inflow

    @property
    def can_fly(self) -> bool:
        """Whether fly() (whole flights in one numba call, integrate.py's 'kernel') is available."""
        return self.backend == 'numba'

    def fly(self, x0, t_start, dt, controls, **kw):
        """Integrate whole flights in one kernel call: fast_eom.fly (the numba backend only)."""
        if not self.can_fly:
            raise ValueError(f'fly() needs the numba backend, not {self.backend!r}')
        return fast_eom.fly(self, x0, t_start, dt, controls, **kw)

    @property
    def name(self) -> str:
        return 'baseline' if self.fault is None else self.fault.name

    # ------------------------------------------------------------------------------------
    def full_state(self, x):
        """(B, n_x) free state -> (q, qd) over all 12 coordinates (locked ones zero)."""
        b = x.shape[0]
        q = np.zeros((b, N_Q))
        qd = np.zeros((b, N_Q))
        q[:, self.free] = x[:, :self.n_free]
        qd[:, self.free] = x[:, self.n_free:]
        return q, qd

    def evaluate(self, x, t, controls, w=None, blade=None, snapshot=False):
        """State derivative (B, n_x) of the nonlinear truth, optionally with a sensor snapshot.

        x (B, n_x); t (B,) [s]; controls (B, 4) = theta_0.75, theta_1c, theta_1s, shaft tilt
        alpha_s (forward +) [rad]; w (B, 12) process-noise loads [N m, N] or None;
        blade: per-blade parameter overrides, arrays (B, 2) (blade-to-blade scatter).
        """
        if self.backend == 'numba':
            return fast_eom.evaluate(self, x, t, controls, w, blade, snapshot)
        p = self.params
        x = np.asarray(x, float)
        nb = x.shape[0]
        t = np.broadcast_to(np.asarray(t, float), (nb,))
        controls = np.broadcast_to(np.asarray(controls, float), (nb, 4))
        q, qd = self.full_state(x)
        bp = {k: np.broadcast_to(v, (nb, 2)) for k, v in (blade or self.blade).items()}
        omega_rotor = p.rotor_speed
        alpha_s = controls[:, 3]
        gravity = p.gravity * np.stack([np.sin(alpha_s), 0 * alpha_s, -np.cos(alpha_s)], -1)

        # --- fuselage and hub --------------------------------------------------------------
        rz, ry, rx = rot_z(q[:, 5]), rot_y(q[:, 4]), rot_x(q[:, 3])
        rzy = rz @ ry
        a_yaw = np.broadcast_to(_EZ, (nb, 3))
        a_pitch = rz[:, :, 1]
        a_roll = rzy[:, :, 0]
        omega_f = qd[:, 5, None] * a_yaw + qd[:, 4, None] * a_pitch + qd[:, 3, None] * a_roll
        alpha0_f = (qd[:, 4, None] * cross(qd[:, 5, None] * a_yaw, a_pitch)
                    + qd[:, 3, None] * cross(qd[:, 5, None] * a_yaw + qd[:, 4, None] * a_pitch,
                                                a_roll))
        v_part = np.zeros((nb, 3, N_Q))
        v_part[:, :, 0:3] = np.eye(3)
        w_part = np.zeros((nb, 3, N_Q))
        w_part[:, :, 3], w_part[:, :, 4], w_part[:, :, 5] = a_roll, a_pitch, a_yaw
        fus = Motion(rzy @ rx, q[:, 0:3], qd[:, 0:3], omega_f, v_part, w_part,
                     np.zeros((nb, 3)), alpha0_f)
        hub = fus.offset(matvec(fus.rot, self.hub))

        mass_matrix = np.zeros((nb, N_Q, N_Q))
        force = np.zeros((nb, N_Q))   # applied generalized forces minus velocity terms
        fus_inertia = fus.rot @ self.fus_inertia @ np.swapaxes(fus.rot, -1, -2)
        mm, b = body_inertia_terms(fus, p.fuselage_mass, np.zeros((nb, 3)), fus_inertia)
        mass_matrix += mm
        force -= b

        # --- blades: one batched pass over both ----------------------------------------------
        psi = omega_rotor * t[:, None] + np.pi * np.arange(2)[None, :]          # (B, 2)
        theta0, theta1c, theta1s = controls[:, 0:1], controls[:, 1:2], controls[:, 2:3]
        theta_c = theta0 + theta1c * np.cos(psi) + theta1s * np.sin(psi)
        theta_c_rate = omega_rotor * (-theta1c * np.sin(psi) + theta1s * np.cos(psi))
        theta_c_acc = -omega_rotor ** 2 * (theta1c * np.cos(psi) + theta1s * np.sin(psi))
        beta, zeta, theta_e = q[:, FLAP], q[:, LAG], q[:, PITCH]
        beta_d, zeta_d, theta_e_d = qd[:, FLAP], qd[:, LAG], qd[:, PITCH]

        def per_blade(a):
            return np.repeat(a[:, None], 2, axis=1)

        hub2 = Motion(*(per_blade(getattr(hub, f)) for f in
                        ('rot', 'pos', 'vel', 'omega', 'v_part', 'w_part', 'acc0', 'alpha0')))
        shaft_axis = hub2.rot[..., :, 2]
        shaft = hub2.hinge(shaft_axis, rot_z(psi + np.pi), np.full((nb, 2), omega_rotor), None)
        hinge_pt = shaft.offset(p.hinge_offset * shaft.rot[..., :, 0])
        axis_flap = -hinge_pt.rot[..., :, 1]       # flap up = rotation about the lead axis, negative
        flap = hinge_pt.hinge(axis_flap, rot_y(-beta), beta_d, None)
        axis_lag = -flap.rot[..., :, 2]            # lag (against rotation) about the flapped -z
        lag = flap.hinge(axis_lag, rot_z(-zeta), zeta_d, None)
        span_axis = lag.rot[..., :, 0]             # feathering axis
        pitch_rate = theta_c_rate + theta_e_d
        blade_m = lag.hinge(span_axis, rot_x(theta_c + theta_e), pitch_rate, None,
                            accel_prescribed=theta_c_acc)
        # partial angular velocities of the blade's own three hinges (columns 6+3b .. 8+3b)
        blade_m.w_part = blade_m.w_part.copy()
        for bi in range(2):
            j = 6 + 3 * bi
            blade_m.w_part[:, bi, :, j] = axis_flap[:, bi]
            blade_m.w_part[:, bi, :, j + 1] = axis_lag[:, bi]
            blade_m.w_part[:, bi, :, j + 2] = span_axis[:, bi]

        length = p.blade_length
        mpl = bp['mass_per_length']
        mass_b = mpl * length
        first_moment = (mass_b * length / 2.0)[..., None] * span_axis
        mass_scale = mpl / p.mass_per_length
        i_flap = mpl * length ** 3 / 3.0
        i_pitch = p.pitch_inertia * mass_scale
        j_local = np.zeros((nb, 2, 3, 3))
        j_local[..., 0, 0] = i_pitch
        j_local[..., 1, 1] = i_flap
        j_local[..., 2, 2] = i_flap + i_pitch
        inertia = blade_m.rot @ j_local @ np.swapaxes(blade_m.rot, -1, -2)
        mm, b = body_inertia_terms(blade_m, mass_b, first_moment, inertia)
        mass_matrix += mm.sum(axis=1)
        force -= b.sum(axis=1)

        # aerodynamics at the sections
        d_sec = self.r_hinge[None, None, :, None] * span_axis[:, :, None, :]       # (B,2,S,3)
        v_sec = blade_m.vel[:, :, None, :] + cross(blade_m.omega[:, :, None, :], d_sec)
        air = self._air_velocity(alpha_s, hinge_pt.pos[:, :, None, :] + d_sec - hub.pos[:, None, None, :])
        rel = np.einsum('bkji,bksj->bksi', lag.rot, air - v_sec)                   # lag-frame axes
        theta_sec = (theta_c + theta_e)[..., None] + p.twist * (self.r_abs / p.radius - 0.75)
        # feathering rate (control + elastic): the section's pitching relative to the flow; the
        # inertial spin about the span from coning and lag does not pitch the airfoil relative
        # to the air it sees (that is steady in the blade frame)
        rate_sec = pitch_rate[..., None]
        f_lag, m_span = aero.blade_loads(p, rel, theta_sec, rate_sec)
        f_sec = np.einsum('bkij,bksj->bksi', lag.rot, f_lag)
        w_q = self.weights[None, None, :, None]
        f_aero = (w_q * f_sec).sum(axis=2)
        m_aero = (w_q * cross(d_sec, f_sec)).sum(axis=2) + \
            (self.weights * m_span).sum(axis=2)[..., None] * span_axis
        f_ext = f_aero + mass_b[..., None] * gravity[:, None, :]
        m_ext = m_aero + cross(first_moment, gravity[:, None, :])
        if w is not None:
            w = np.asarray(w, float)
            wb = w[:, :6].reshape(nb, 2, 3)
            m_ext = m_ext + (wb[..., 0:1] * axis_flap + wb[..., 1:2] * axis_lag
                             + wb[..., 2:3] * span_axis)
        vt = np.swapaxes(blade_m.v_part, -1, -2)
        wt = np.swapaxes(blade_m.w_part, -1, -2)
        force += (matvec(vt, f_ext) + matvec(wt, m_ext)).sum(axis=1)

        # joints, airframe hold, trim loads
        force[:, LAG] -= bp['lag_damping'] * zeta_d
        k_pitch = bp['pitch_link_stiffness'] * p.pitch_horn_arm ** 2
        damper_rate = pitch_rate if p.pitch_damper_rate == 'total' else theta_e_d
        force[:, PITCH] -= k_pitch * theta_e + bp['pitch_damping'] * damper_rate
        force[:, 0:6] += self.trim_load - self.hold_stiffness * q[:, 0:6] - self.hold_damping * qd[:, 0:6]
        if w is not None:
            force[:, 0:6] += w[:, 6:12]

        free = self.free
        mf = mass_matrix[:, free[:, None], free[None, :]]
        qdd_free = np.linalg.solve(mf, force[:, free][..., None])[..., 0]
        xdot = np.concatenate([x[:, self.n_free:], qdd_free], axis=1)
        if not snapshot:
            return xdot
        qdd = np.zeros((nb, N_Q))
        qdd[:, free] = qdd_free
        snap = self._snapshot(q, qdd, fus, hub, blade_m, hinge_pt, mass_b, first_moment, inertia,
                              f_ext, m_ext, theta_c, theta_e)
        snap['mass_matrix'] = mf
        return xdot, snap

    # ------------------------------------------------------------------------------------
    def _air_velocity(self, alpha_s, pos_from_hub):
        """Air velocity in F0 at points given relative to the hub: freestream plus inflow."""
        p = self.params
        speed = p.flight_speed
        cached = self._inflow_cache
        if cached is None or cached[0].shape != alpha_s.shape or not np.array_equal(cached[0], alpha_s):
            cached = (alpha_s.copy(), *aero.momentum_inflow(p, self.thrust_coefficient, alpha_s))
            self._inflow_cache = cached
        lam_i, kx, ky = cached[1:]
        x_r = pos_from_hub[..., 0] / p.radius
        y_r = pos_from_hub[..., 1] / p.radius
        # psi = 0 over the tail: r cos psi = -x/R, r sin psi = -y/R (Drees, Johnson 4.1.7)
        shape = (-1,) + (1,) * (x_r.ndim - 1)
        lam = lam_i.reshape(shape) * (1.0 - kx.reshape(shape) * x_r - ky.reshape(shape) * y_r)
        air = np.zeros(pos_from_hub.shape)
        air[..., 0] = (-speed * np.cos(alpha_s)).reshape(shape)
        air[..., 2] = (-speed * np.sin(alpha_s)).reshape(shape) - lam * p.tip_speed
        return air

    def _snapshot(self, q, qdd, fus, hub, blade_m, hinge_pt, mass_b, first_moment, inertia,
                  f_ext, m_ext, theta_c, theta_e):
        """Physical quantities the sensors read (hums_sensors.measure)."""
        p = self.params
        acc_o = matvec(blade_m.v_part, qdd[:, None, :]) + blade_m.acc0
        alpha = matvec(blade_m.w_part, qdd[:, None, :]) + blade_m.alpha0
        w_s = cross(blade_m.omega, first_moment)
        # wrench the hub applies to each blade, at its hinge (Newton-Euler of the blade)
        f_hub_on_blade = (mass_b[..., None] * acc_o + cross(alpha, first_moment)
                          + cross(blade_m.omega, w_s) - f_ext)
        m_hub_on_blade = (matvec(inertia, alpha) + cross(blade_m.omega, matvec(inertia, blade_m.omega))
                          + cross(first_moment, acc_o) - m_ext)
        d_o = hinge_pt.pos - hub.pos[:, None, :]
        force = -f_hub_on_blade.sum(axis=1)
        moment = -(m_hub_on_blade + cross(d_o, f_hub_on_blade)).sum(axis=1)
        rot_t = np.swapaxes(fus.rot, -1, -2)
        hub_wrench = np.concatenate([matvec(rot_t, force), matvec(rot_t, moment)], axis=1)
        fus_acc = qdd[:, 0:3]
        fus_alpha = matvec(fus.w_part, qdd) + fus.alpha0
        length = p.blade_length
        beta, zeta = q[:, FLAP], q[:, LAG]
        return {
            'flap': beta, 'lag': zeta, 'elastic_pitch': theta_e,
            # flap hinge first, then lag on the flapped blade: tip = L (cb cz, -sz, sb cz)
            'tip_flap_displacement': length * np.sin(beta) * np.cos(zeta),
            'tip_lag_displacement': length * np.sin(zeta),
            'tip_pitch': theta_c + theta_e + 0.25 * p.twist,
            'hub_wrench': hub_wrench,
            'fuselage_rotation': fus.rot,
            'fuselage_acceleration': fus_acc,
            'fuselage_angular_velocity': fus.omega,
            'fuselage_angular_acceleration': fus_alpha,
        }
