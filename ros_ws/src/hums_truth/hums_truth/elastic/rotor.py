"""Two-bladed hingeless rotor with elastic blades on a fixed shaft: nonlinear modal equations.

State x (B, 4 n): modal coordinates eta of blade 1 (n), blade 2 (n), then their rates. Blade b
has its own basis: the first n rotating vacuum modes of its own structure (a cracked blade's
modes include the crack) at the reference collective (blade.py). Azimuth psi_b = Omega t + b pi
(blade 1 over the tail at t = 0, the tacho pulse), rotation counter-clockwise from above, as the
rigid rotor (rigid/rotor.py). The shaft is fixed, tilted forward by alpha_s (a trim unknown);
F0 = shaft axes, x forward, y left, z up.

Per blade the generalized forces are (blade.py for the structural and inertial terms):
    elastic + Kelvin-Voigt damping at the Gauss points, exact in the total pitch theta_t;
    centrifugal stiffening, in-plane softening, Coriolis flap-lag (quadratic), propeller moment;
    control-pitch inertia (I_p theta_c''), gravity (with its foreshortening term);
    aerodynamics (aero.blade_loads, the rigid rotor's quasi-steady blade elements with reverse
        flow and pitch damping) at Gauss sections from the cutout to the tip, in the local frame
        of the deflected section (slopes v', w' rotate it; geometric pitch theta_c + twist + phi),
        with the relative air from the freestream, the Glauert/Drees inflow (frozen, as the
        rigid rotor) and the blade's own velocity;
    process noise: distributed flap/lag loads and a torsion moment, uniform over the lifting
        span, held over each sample (w, 6 = 3 per blade).
The axial foreshortening is kept in the inertial terms and the hub loads, neglected in the
aerodynamic section positions (second order there). Cubic terms of the structural/inertial
equations are dropped; the aerodynamics are evaluated exactly (nonlinear).

Hub loads (snapshot 'hub_wrench'): the loads of the rotor on the shaft at the hub centre in F0,
summed over the blades; per blade the force summation F = sum (aero + gravity - m a) over the
mass points and sections, and the moment about the hub centre including the sections' rotary
inertia, then rotated from the blade frame to F0.
"""
from __future__ import annotations

import numpy as np

from .. import aero
from .blade import BladeStructure, ModalBlade
from .params import Crack, ElasticParams, crack_name

try:   # numba flight kernel of the truth's rotor (fast_rotor.py); this file is the reference
    from . import fast_rotor
except ImportError:   # pragma: no cover - numba is a dependency; the numpy path still works
    fast_rotor = None

NOISE_INPUTS = ('flap_load_b1', 'lag_load_b1', 'torsion_load_b1',
                'flap_load_b2', 'lag_load_b2', 'torsion_load_b2')
N_W = len(NOISE_INPUTS)
STRUCTURAL = ('second_order', 'exact')


class BlockOperator:
    """A per-blade operator (K, q, n). Small ones are stored as one block-diagonal (K n, K q)
    matrix (one matrix product for both blades of a batch); large ones (q >= LARGE) are applied
    blade by blade (the zero blocks would double their cost)."""

    LARGE = 100

    def __init__(self, op):
        op = np.asarray(op, float)
        k, q, n = op.shape
        self.shape = (k, q, n)
        self.blocks = op
        self.large = q >= self.LARGE
        self.blocks_t = np.ascontiguousarray(np.swapaxes(op, 1, 2))   # (K, n, q)
        if not self.large:
            mat = np.zeros((k * n, k * q))
            for b in range(k):
                mat[b * n:(b + 1) * n, b * q:(b + 1) * q] = op[b].T
            self.mat = mat
            self.mat_t = np.ascontiguousarray(mat.T)


def _mv(op: BlockOperator, vec):
    """(K, q, n) operator times (B, K, n) -> (B, K, q)."""
    k, q, n = op.shape
    if op.large:
        out = np.empty((vec.shape[0], k, q))
        for b in range(k):
            out[:, b] = vec[:, b] @ op.blocks_t[b]
        return out
    return (vec.reshape(-1, k * n) @ op.mat).reshape(-1, k, q)


def _mtv(op: BlockOperator, load):
    """Transpose: (K, q, n)^T times (B, K, q) -> (B, K, n)."""
    k, q, n = op.shape
    if op.large:
        out = np.empty((load.shape[0], k, n))
        for b in range(k):
            out[:, b] = load[:, b] @ op.blocks[b]
        return out
    return (load.reshape(-1, k * q) @ op.mat_t).reshape(-1, k, n)


class ElasticRotor:
    """Nonlinear equations of one hypothesis (undamaged or one crack) with n modes per blade."""

    def __init__(self, ep: ElasticParams, crack: Crack | None = None, n_modes: int | None = None,
                 *, residual=None, basis=None, n_elements: int | None = None,
                 structural: str = 'second_order'):
        """n_modes rotating modes per blade, plus optional residual vectors: residual = a pair
        (one per blade) of (n_dof, k) arrays, mass-orthonormal and mass-orthogonal to the modes,
        appended to each blade's basis. basis = callable(structure, modes) -> (n_dof, n) replaces
        the basis of each blade (experiments).

        structural: 'second_order' (default; the modal polynomial form of blade.ModalBlade, the
        Hodges-Dowell ordering, fast) or 'exact' (the elastic energy at the exact total pitch
        theta_c + twist + phi at the Gauss points: the truth's)."""
        if structural not in STRUCTURAL:
            raise ValueError(f"structural = {structural!r}: one of {STRUCTURAL}")
        self.structural = structural
        self.ep = ep
        self.crack = crack
        self.params = ep.aero_params()          # aero.py data; rotor_speed for integrate.py
        self.omega = ep.rotor_speed
        n_m = int(n_modes or ep.filter)
        if n_m < 1:
            raise ValueError(f'n_modes = {n_modes!r}: need at least one mode per blade')
        n_r = 0 if residual is None else int(np.shape(residual[0])[1])
        if residual is not None and (len(residual) != 2 or np.shape(residual[1])[1] != n_r):
            raise ValueError('residual: one (n_dof, k) array per blade, the same k')
        self.n_modes, self.n_residual = n_m, n_r
        n = n_m + n_r
        self.n = n
        self.n_x = 4 * n
        self.n_free = 2 * n                     # generalized coordinates (integrate/linearize)
        structures, self.modes, blades = [], [], []
        for b in range(2):
            cr = crack if (crack is not None and crack.blade == b) else None
            if b == 1 and cr is None and structures[0].crack is None:   # same blade: share
                st, modes = structures[0], self.modes[0]
            else:
                st = BladeStructure(ep, cr, n_elements, crack_point=crack)
                modes = st.modes(ep.rotor_speed, ep.reference_collective, n_m)
            if modes.shapes.shape[1] < n_m:
                raise ValueError(f'n_modes = {n_m}: the mesh has only {modes.shapes.shape[1]} modes')
            structures.append(st)
            self.modes.append(modes)
            if basis is not None:
                vectors = basis(st, modes)
            else:
                vectors = modes.shapes if residual is None else np.hstack([modes.shapes, residual[b]])
            if b == 1 and vectors.shape == blades[0].basis.shape and st is structures[0] \
                    and np.array_equal(vectors, blades[0].basis):
                blades.append(blades[0])
            else:
                blades.append(ModalBlade(st, vectors))
        n = blades[0].n
        self.n = n
        self.n_x = 4 * n
        self.n_free = 2 * n
        self.structures = structures
        self.blades = blades
        st0 = structures[0]
        self.crack_element = None if crack is None else structures[crack.blade].crack_element
        stack = lambda f: np.stack([f(bl) for bl in blades])  # noqa: E731
        p = lambda k: stack(lambda bl: bl.p[k])  # noqa: E731
        s = lambda k: stack(lambda bl: bl.s[k])  # noqa: E731
        self.n_p = st0.r_p.size
        self.n_s = st0.r_s.size
        self.op_pos = BlockOperator(np.concatenate([p('ddv'), p('ddw'), p('phi'), p('dphi')], axis=1))
        self.op_rate = BlockOperator(np.concatenate([p('ddv'), p('ddw'), p('dphi')], axis=1))
        self.op_sec = BlockOperator(np.concatenate([s('v'), s('w'), s('phi'), s('dv'), s('dw')], axis=1))
        self.op_sec_rate = BlockOperator(np.concatenate([s('v'), s('w'), s('phi')], axis=1))
        self.fore = stack(lambda bl: bl.fore)
        self.tension = stack(lambda bl: bl.tension)
        self.softening = stack(lambda bl: bl.softening)
        self.rotation = BlockOperator(self.softening - self.tension)
        self.fore_mass = BlockOperator(stack(lambda bl: bl.fore_mass))
        n2 = n * n
        self.coriolis = BlockOperator(stack(lambda bl: bl.coriolis).reshape(2, n2, n))
        self.stiffness = BlockOperator(stack(lambda bl: bl.stiffness.reshape(3 * n, n)))
        self.elastic = BlockOperator(stack(lambda bl: bl.elastic.reshape(3 * n, n)))
        self.quadratic = BlockOperator(stack(lambda bl: bl.quadratic.reshape(2 * n2, n)))
        self.pitch_forcing = stack(lambda bl: bl.pitch_forcing)
        self.gravity_v = stack(lambda bl: bl.gravity_v)
        self.gravity_w = stack(lambda bl: bl.gravity_w)
        self.control_inertia = stack(lambda bl: bl.control_inertia)
        self.mass_inv = stack(lambda bl: bl.mass_inv)
        self.half_sum = stack(lambda bl: bl.half_sum)
        self.half_diff = stack(lambda bl: bl.half_diff)
        self.gj_w = stack(lambda bl: bl.gj_w)
        self.tip = {k: stack(lambda bl: bl.tip[k]) for k in ('v', 'w', 'phi')}
        self.r_p, self.w_p, self.twist_p = st0.r_p, st0.w_p, st0.twist_p
        self.m_p = st0.m_p
        k1, k2 = ep.radius_of_gyration_flapwise, ep.radius_of_gyration_chordwise
        self.i_yy_p = ep.mass_per_length * k1 ** 2 * st0.w_p
        self.i_zz_p = ep.mass_per_length * k2 ** 2 * st0.w_p
        self.i_p_p = st0.ip_p
        self.prop_p = 0.5 * st0.dinertia_p * self.omega ** 2
        self.r_s, self.w_s, self.twist_s = st0.r_s, st0.w_s, st0.twist_s
        self.dinertia_p = st0.dinertia_p
        self.op_phi = BlockOperator(p('phi'))
        self.op_vwphi = BlockOperator(np.concatenate([p('v'), p('w'), p('phi')], axis=1))
        self.fore_flat_t = np.ascontiguousarray(np.swapaxes(self.fore.reshape(2, -1, n), 1, 2))
        self.twist_tip = ep.twist * 0.25
        self.mu = ep.structural_damping
        self.noise_sigma = ep.noise_sigma
        g = ep.gravity
        self.target_lift = ep.fuselage_mass * g
        self.target_propulsive = 0.5 * ep.air_density * ep.flight_speed ** 2 * ep.fuselage_flat_plate_area
        blade_mass = ep.mass_per_length * ep.blade_length
        thrust = self.target_lift + 2 * blade_mass * g
        dynamic = ep.air_density * np.pi * ep.radius ** 2 * ep.tip_speed ** 2
        self.thrust_coefficient = thrust / dynamic if dynamic > 0 else 0.0
        self._inflow_cache = None
        self._kernel_operators = None

    @property
    def name(self) -> str:
        return crack_name(self.crack)

    @property
    def can_fly(self) -> bool:
        """Whether fly() (whole flights in one numba call, integrate.py's 'kernel') is
        available: the truth's structural form 'exact' with numba."""
        return fast_rotor is not None and self.structural == 'exact'

    def fly(self, x0, t_start, dt, controls, **kw):
        """Integrate whole flights in one kernel call (fast_rotor.fly)."""
        if not self.can_fly:
            raise ValueError(f"fly() needs numba and structural 'exact', not {self.structural!r}")
        return fast_rotor.fly(self, x0, t_start, dt, controls, **kw)

    def kernel_operators(self):
        """This rotor's arrays in the kernel's layouts (fast_rotor.Operators), built once."""
        if self._kernel_operators is None:
            self._kernel_operators = fast_rotor.Operators(self)
        return self._kernel_operators

    def frequencies_per_rev(self) -> list:
        """Modal basis frequencies [/rev] of each blade, with labels."""
        return [dict(zip(m.labels, (m.omega / self.omega).tolist())) for m in self.modes]

    # ------------------------------------------------------------------------------------
    def _inflow(self, alpha_s):
        cached = self._inflow_cache
        if cached is None or cached[0].shape != alpha_s.shape or not np.array_equal(cached[0], alpha_s):
            cached = (alpha_s.copy(), *aero.momentum_inflow(self.params, self.thrust_coefficient, alpha_s))
            self._inflow_cache = cached
        return cached[1:]

    def _controls(self, t, controls, nb):
        t = np.broadcast_to(np.asarray(t, float), (nb,))
        c = np.broadcast_to(np.asarray(controls, float), (nb, 4))
        om = self.omega
        psi = om * t[:, None] + np.pi * np.arange(2)[None, :]
        cos, sin = np.cos(psi), np.sin(psi)
        t0, t1c, t1s = c[:, 0:1], c[:, 1:2], c[:, 2:3]
        theta = t0 + t1c * cos + t1s * sin
        theta_d = om * (-t1c * sin + t1s * cos)
        theta_dd = -om ** 2 * (t1c * cos + t1s * sin)
        return c, cos, sin, theta, theta_d, theta_dd

    def evaluate(self, x, t, controls, w=None, blade=None, snapshot=False):
        """State derivative (B, 4n), optionally with the sensor snapshot (hub loads, tips).

        x (B, 4n); t (B,) [s]; controls (B, 4) = theta_0.75, theta_1c, theta_1s, shaft tilt
        alpha_s (forward +) [rad]; w (B, 6) held process-noise loads or None. `blade` is
        accepted for the integrator's interface (no blade-to-blade scatter here)."""
        x = np.asarray(x, float)
        nb = x.shape[0]
        n, om = self.n, self.omega
        eta = x[:, :2 * n].reshape(nb, 2, n)
        etad = x[:, 2 * n:].reshape(nb, 2, n)
        c, cos, sin, theta, theta_d, theta_dd = self._controls(t, controls, nb)
        alpha_s = c[:, 3]
        nsec = self.n_s

        if self.structural == 'exact':
            q, pitch = self._structural_points(eta, etad, theta, theta_dd)
        else:
            q = self._structural_modal(eta, etad, theta, theta_dd)
            pitch = None
        tmp = _mv(self.coriolis, etad).reshape(nb, 2, n, n)
        q += 2.0 * om * np.matmul(tmp, eta[..., None])[..., 0]

        # --- gravity (blade frame) -------------------------------------------------------------
        g = self.ep.gravity
        gx = -g * np.sin(alpha_s)[:, None] * cos
        gy = g * np.sin(alpha_s)[:, None] * sin
        gz = -g * np.cos(alpha_s)[:, None] * np.ones_like(cos)
        q = q + (gy[..., None] * self.gravity_v[None] + gz[..., None] * self.gravity_w[None]
              - gx[..., None] * _mv(self.fore_mass, eta))

        # --- aerodynamics at the sections --------------------------------------------------------
        fs = _mv(self.op_sec, eta)
        v_s, w_s, ph_s, dv_s, dw_s = (fs[..., i * nsec:(i + 1) * nsec] for i in range(5))
        fsd = _mv(self.op_sec_rate, etad)
        vd_s, wd_s, phd_s = (fsd[..., i * nsec:(i + 1) * nsec] for i in range(3))
        r = self.r_s
        cb, sb = cos[..., None], sin[..., None]
        # position in F0 (relative to the hub) for the inflow distribution
        x0 = -cb * r + sb * v_s
        y0 = -sb * r - cb * v_s
        p = self.params
        lam_i, kx, ky = self._inflow(alpha_s)
        sh = (-1, 1, 1)
        lam = np.reshape(lam_i, sh) * (1.0 - np.reshape(kx, sh) * x0 / p.radius
                                       - np.reshape(ky, sh) * y0 / p.radius)
        speed = p.flight_speed
        air_x = np.reshape(-speed * np.cos(alpha_s), sh)
        air_z = np.reshape(-speed * np.sin(alpha_s), sh) - lam * p.tip_speed
        rx = -cb * air_x + om * v_s                   # air minus blade velocity, blade axes
        ry = sb * air_x - vd_s - om * r
        rz = air_z - wd_s
        # local lag frame of the deflected section: R = rot_z(atan v') rot_y(-atan w')
        #   R = [[ca cb, -sa, -ca sb], [sa cb, ca, -sa sb], [sb, 0, cb]]  (columns: span, lead, up)
        inv_a = 1.0 / np.sqrt(1.0 + dv_s ** 2)
        inv_b = 1.0 / np.sqrt(1.0 + dw_s ** 2)
        ca, sa, cbt, sbt = inv_a, dv_s * inv_a, inv_b, dw_s * inv_b
        rel_lag = np.stack([ca * cbt * rx + sa * cbt * ry + sbt * rz,
                            -sa * rx + ca * ry,
                            -ca * sbt * rx - sa * sbt * ry + cbt * rz], axis=-1)
        theta_sec = theta[..., None] + self.twist_s + ph_s
        rate_sec = theta_d[..., None] + phd_s
        f_lag, m_span = aero.blade_loads(p, rel_lag, theta_sec, rate_sec)
        fl0, fl1, fl2 = f_lag[..., 0], f_lag[..., 1], f_lag[..., 2]
        f_sec = np.stack([ca * cbt * fl0 - sa * fl1 - ca * sbt * fl2,
                          sa * cbt * fl0 + ca * fl1 - sa * sbt * fl2,
                          sbt * fl0 + cbt * fl2], axis=-1)
        if w is not None:
            wb = np.asarray(w, float).reshape(nb, 2, 3)
            f_sec = f_sec + np.stack([0.0 * wb[..., 0], wb[..., 1], wb[..., 0]], -1)[:, :, None, :]
            m_span = m_span + wb[..., 2:3]
        ws = self.w_s
        q += _mtv(self.op_sec_rate, np.concatenate([ws * f_sec[..., 1], ws * f_sec[..., 2],
                                                     ws * m_span], axis=-1))
        etadd = np.matmul(self.mass_inv[None], q[..., None])[..., 0]
        xdot = np.concatenate([x[:, 2 * n:], etadd.reshape(nb, 2 * n)], axis=1)
        if not snapshot:
            return xdot
        snap = self._snapshot(eta, etad, etadd, cos, sin, pitch, theta, theta_d, theta_dd,
                              (gx, gy, gz), f_sec, m_span, v_s, w_s)
        return xdot, snap

    def _structural_modal(self, eta, etad, theta, theta_dd):
        """Elastic, damping, rotation and propeller terms from the modal polynomial form
        (blade.ModalBlade._polynomial_form); the default (fast) path."""
        nb, n = eta.shape[0], self.n
        c, s = np.cos(2 * theta)[..., None], np.sin(2 * theta)[..., None]
        k = _mv(self.stiffness, eta)
        e = _mv(self.elastic, etad)
        q = -(k[..., :n] + c * k[..., n:2 * n] + s * k[..., 2 * n:])
        q -= self.mu * (e[..., :n] + c * e[..., n:2 * n] + s * e[..., 2 * n:])
        t = _mv(self.quadratic, eta).reshape(nb, 2, 2, n, n)
        t = c[..., None] * t[:, :, 0] + s[..., None] * t[:, :, 1]
        q -= np.matmul(t, eta[..., None])[..., 0]
        q -= c * self.pitch_forcing[None, :, 0] + s * self.pitch_forcing[None, :, 1]
        q -= theta_dd[..., None] * self.control_inertia[None]
        return q

    def _structural_points(self, eta, etad, theta, theta_dd):
        """The same terms evaluated at the Gauss points, exact in the elastic twist (reference
        for the tests: it agrees with the modal form to second order in the deflections)."""
        npt, mu, om = self.n_p, self.mu, self.omega
        f = _mv(self.op_pos, eta)
        kv, kw, ph, dph = (f[..., i * npt:(i + 1) * npt] for i in range(4))
        fr = _mv(self.op_rate, etad)
        kvd, kwd, dphd = (fr[..., i * npt:(i + 1) * npt] for i in range(3))
        pitch = theta[..., None] + self.twist_p + ph
        c2, s2 = np.cos(2 * pitch), np.sin(2 * pitch)
        hs, hd = self.half_sum[None], self.half_diff[None]
        dvv, dww, dvw = hs + hd * c2, hs - hd * c2, hd * s2
        a0 = theta[..., None] + self.twist_p                      # damping at the undeformed pitch
        c0, s0 = np.cos(2 * a0), np.sin(2 * a0)
        evv, eww, evw = hs + hd * c0, hs - hd * c0, hd * s0
        load = np.concatenate([
            dvv * kv + dvw * kw + mu * (evv * kvd + evw * kwd),
            dvw * kv + dww * kw + mu * (evw * kvd + eww * kwd),
            hd * (-s2 * (kv ** 2 - kw ** 2) + 2.0 * c2 * kv * kw) + self.prop_p * s2,
            self.gj_w[None] * (dph + mu * dphd)], axis=-1)
        q = -_mtv(self.op_pos, load)
        q += om ** 2 * _mv(self.rotation, eta)
        q -= theta_dd[..., None] * self.control_inertia[None]
        return q, pitch

    # ------------------------------------------------------------------------------------
    def _snapshot(self, eta, etad, etadd, cos, sin, pitch, theta, theta_d, theta_dd, grav,
                  f_sec, m_span, v_s, w_s):
        """Sensor snapshot. Force summation over the Gauss points with the exact kinematics of
        the deflected points (foreshortening included, no product dropped): per blade
        F = sum m (g - a) + sum aero, M = sum p x m (g - a) + sum p_s x aero - sum H (section
        rotary inertia, J alpha + omega x J omega), about the hub centre."""
        om = self.omega
        npt, n, nb = self.n_p, self.n, eta.shape[0]
        pos, vel, acc = _mv(self.op_vwphi, eta), _mv(self.op_vwphi, etad), _mv(self.op_vwphi, etadd)
        v, w = pos[..., :npt], pos[..., npt:2 * npt]
        vd, phd = vel[..., :npt], vel[..., 2 * npt:]
        vdd, wdd, phdd = acc[..., :npt], acc[..., npt:2 * npt], acc[..., 2 * npt:]
        if pitch is None:
            pitch = theta[..., None] + self.twist_p + pos[..., 2 * npt:]
        u, ud, udd = (np.empty((nb, 2, npt)) for _ in range(3))
        for b in range(2):                                           # foreshortening, exact
            fb = self.fore_flat_t[b]                                 # (n, P n)
            a_eta = (eta[:, b] @ fb).reshape(nb, npt, n)             # A_p eta
            a_etad = (etad[:, b] @ fb).reshape(nb, npt, n)
            u[:, b] = -0.5 * np.matmul(a_eta, eta[:, b, :, None])[..., 0]
            ud[:, b] = -np.matmul(a_eta, etad[:, b, :, None])[..., 0]
            udd[:, b] = (-np.matmul(a_eta, etadd[:, b, :, None])[..., 0]
                         - np.matmul(a_etad, etad[:, b, :, None])[..., 0])
        px = self.r_p + u
        gx, gy, gz = (gi[..., None] for gi in grav)
        m = self.m_p
        lx = m * (gx - udd + 2.0 * om * vd + om ** 2 * px)              # m (g - a)
        ly = m * (gy - vdd - 2.0 * om * ud + om ** 2 * v)
        lz = m * (gz - wdd)
        th_d = theta_d[..., None] + phd
        th_dd = theta_dd[..., None] + phdd
        c2, s2 = np.cos(2 * pitch), np.sin(2 * pitch)
        diff = self.i_yy_p - self.i_zz_p
        hx = self.i_p_p * th_dd - 0.5 * om ** 2 * diff * s2
        hy = om * th_d * (self.i_p_p + diff * c2)
        hz = om * th_d * diff * s2
        ws, rs = self.w_s, self.r_s
        ax_, ay_, az_ = (ws * f_sec[..., i] for i in range(3))
        force = np.stack([lx.sum(-1) + ax_.sum(-1), ly.sum(-1) + ay_.sum(-1),
                          lz.sum(-1) + az_.sum(-1)], -1)
        moment = np.stack([
            (v * lz - w * ly - hx).sum(-1) + (v_s * az_ - w_s * ay_ + ws * m_span).sum(-1),
            (w * lx - px * lz - hy).sum(-1) + (w_s * ax_ - rs * az_).sum(-1),
            (px * ly - v * lx - hz).sum(-1) + (rs * ay_ - v_s * ax_).sum(-1)], -1)
        # blade axes -> F0: columns e_x = (-cos, -sin, 0), e_y = (sin, -cos, 0), e_z
        def to_f0(vec):
            return np.stack([-cos * vec[..., 0] + sin * vec[..., 1],
                             -sin * vec[..., 0] - cos * vec[..., 1], vec[..., 2]], -1)
        per_blade = np.concatenate([to_f0(force), to_f0(moment)], axis=-1)   # (B, 2, 6)
        hub = per_blade.sum(axis=1)
        tip_v = (self.tip['v'][None] * eta).sum(-1)
        tip_w = (self.tip['w'][None] * eta).sum(-1)
        tip_phi = (self.tip['phi'][None] * eta).sum(-1)
        return {
            'hub_wrench': hub,
            'hub_wrench_blades': per_blade,                   # each blade's share, F0 axes
            'root_force': force, 'root_moment': moment,       # per blade, blade axes
            'tip_flap_displacement': tip_w,
            'tip_lag_displacement': -tip_v,
            'tip_pitch': theta + self.twist_tip + tip_phi,
            'elastic_tip_twist': tip_phi,
            'modal_acceleration': etadd,
        }
