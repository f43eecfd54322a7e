"""Numba flight kernel of the elastic truth: ElasticRotor.evaluate (structural 'exact') per run.

rotor.py vectorises the modal equations over the runs with numpy: at the truth's size (16 modes
per blade, 84 Gauss points, 16 aero sections) a batched call spends most of its time in
element-wise temporaries over (runs, blades, points) and in the Python loop over samples and
RK4 stages. This module computes the same quantities per run with plain loops, following
rotor.py's evaluate / _structural_points / _snapshot line by line (the physics is commented
there), and flies whole flights inside the kernel (integrate.py's RK4, one run to its end after
another, parallel over the runs). tests/truth/test_elastic_kernel.py checks derivative and
snapshot against rotor.py and a kernel flight against the Python loop over samples.

What differs from rotor.py is arithmetic order, not equations:
  - every operator product is written as a sum of columns (`out[r] += op_t[m, r] * x[m]`, r
    inner), which vectorises without reassociating a sum; numpy's BLAS groups the sums
    differently, so the two agree to rounding (about 1e-13 relative), not bit for bit;
  - cos / sin of twice the undeformed pitch theta + twist(r) come from the angle-addition
    formula with cos / sin of 2 twist(r) precomputed (two products instead of two libm calls per
    Gauss point), equal to the direct evaluation to rounding.
Only the truth's structural form 'exact' has a kernel (ElasticRotor.can_fly); the filters'
'second_order' rotor is only ever linearised, and keeps the numpy path.
The kernels compile on first use (about 15 s) into __pycache__ (cache=True); later processes
load them in well under a second.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..integrate import fly_over_runs

# packed scalars `par`
P_OMEGA, P_MU, P_GRAVITY, P_RADIUS, P_FLIGHT_SPEED, P_TIP_SPEED = 0, 1, 2, 3, 4, 5
P_RHO, P_LIFT_SLOPE, P_CD0, P_CHORD, P_PITCH_DAMPING, P_TWIST_TIP = 6, 7, 8, 9, 10, 11
N_PAR = 12
# the snapshot per sample: hub wrench (6), per blade (2 x 6) wrench in F0, root force and moment
# in blade axes (2 x 3 each), tip flap, tip lag, tip pitch, elastic tip twist (2 each)
N_SNAP = 6 + 12 + 6 + 6 + 8
_POINTS, _SECTIONS = 17, 18      # their places in Operators.arrays()
_JIT = {'cache': True, 'fastmath': False, 'error_model': 'numpy'}


class Operators:
    """The arrays of one ElasticRotor in the layouts the kernel reads (built once per rotor)."""

    def __init__(self, rotor):
        c = np.ascontiguousarray
        n = rotor.n
        self.n = n
        self.n_p, self.n_s = rotor.n_p, rotor.n_s
        self.pos_t = c(rotor.op_pos.blocks_t)            # (2, n, 4P): forward products
        self.rate_t = c(rotor.op_rate.blocks_t)          # (2, n, 3P)
        self.sec_t = c(rotor.op_sec.blocks_t)            # (2, n, 5S)
        self.sec_rate_t = c(rotor.op_sec_rate.blocks_t)  # (2, n, 3S)
        self.vwphi_t = c(rotor.op_vwphi.blocks_t)        # (2, n, 3P)
        # Coriolis: q_i += 2 Omega sum_jm C[i n + j, m] etad_m eta_j, stored [m, j n + i]
        self.coriolis = c(np.transpose(rotor.coriolis.blocks.reshape(2, n, n, n),
                                       (0, 3, 2, 1)).reshape(2, n, n * n))
        self.rotation_t = c(np.swapaxes(rotor.rotation.blocks, 1, 2))     # (2, n, n) [j, i]
        self.fore_mass_t = c(np.swapaxes(rotor.fore_mass.blocks, 1, 2))
        self.mass_inv_t = c(np.swapaxes(rotor.mass_inv, 1, 2))
        # foreshortening A_p (P, n, n) per blade, stored [j, i P + p]: A_p eta for all p, i at once
        fore = rotor.fore
        self.fore_t = c(np.transpose(fore, (0, 3, 2, 1)).reshape(2, n, n * rotor.n_p))
        self.gravity_v, self.gravity_w = c(rotor.gravity_v), c(rotor.gravity_w)
        self.control_inertia = c(rotor.control_inertia)
        self.half_sum, self.half_diff, self.gj_w = c(rotor.half_sum), c(rotor.half_diff), c(rotor.gj_w)
        self.tip = c(np.stack([rotor.tip['v'], rotor.tip['w'], rotor.tip['phi']], axis=1))   # (2, 3, n)
        two_twist = 2.0 * rotor.twist_p
        # per point (P, k): twist, prop moment, cos / sin 2 twist, mass, r, I_yy - I_zz, I_p
        self.points = c(np.stack([rotor.twist_p, rotor.prop_p, np.cos(two_twist), np.sin(two_twist),
                                  rotor.m_p, rotor.r_p, rotor.i_yy_p - rotor.i_zz_p, rotor.i_p_p],
                                 axis=1))
        self.sections = c(np.stack([rotor.r_s, rotor.w_s, rotor.twist_s], axis=1))   # (S, 3)
        p = rotor.params
        par = np.empty(N_PAR)
        par[P_OMEGA], par[P_MU], par[P_GRAVITY] = rotor.omega, rotor.mu, rotor.ep.gravity
        par[P_RADIUS], par[P_FLIGHT_SPEED], par[P_TIP_SPEED] = p.radius, p.flight_speed, p.tip_speed
        par[P_RHO], par[P_LIFT_SLOPE], par[P_CD0] = p.air_density, p.lift_curve_slope, p.profile_drag
        par[P_CHORD] = p.chord
        par[P_PITCH_DAMPING] = 1.0 if p.pitch_aero_damping else 0.0
        par[P_TWIST_TIP] = rotor.twist_tip
        self.par = par

    def arrays(self):
        return (self.pos_t, self.rate_t, self.sec_t, self.sec_rate_t, self.vwphi_t, self.coriolis,
                self.rotation_t, self.fore_mass_t, self.mass_inv_t, self.fore_t, self.gravity_v,
                self.gravity_w, self.control_inertia, self.half_sum, self.half_diff, self.gj_w,
                self.tip, self.points, self.sections, self.par)


# |2 phi| (twice the elastic twist at a Gauss point) up to which _sincos_small is used: its
# Taylor series to y^11 / y^12 then errs by less than y^13 / 13! < 3e-18 (rounding is 1e-16)
SMALL_ANGLE = 0.25


@njit(inline='always', **_JIT)
def _sincos_small(y):
    """(cos y, sin y) for |y| <= SMALL_ANGLE by their Taylor polynomials (Horner), branch-free
    so that the loop over the Gauss points vectorises (a libm call per point does not)."""
    y2 = y * y
    s = y * (1.0 + y2 * (-1.0 / 6.0 + y2 * (1.0 / 120.0 + y2 * (-1.0 / 5040.0 + y2 * (
        1.0 / 362880.0 + y2 * (-1.0 / 39916800.0))))))
    c = 1.0 + y2 * (-0.5 + y2 * (1.0 / 24.0 + y2 * (-1.0 / 720.0 + y2 * (1.0 / 40320.0 + y2 * (
        -1.0 / 3628800.0 + y2 * (1.0 / 479001600.0))))))
    return c, s


@njit(inline='always', **_JIT)
def _blade_pitch(om, t, b, ctrl):
    """Blade b's azimuth psi = Omega t + pi b (cos, sin) and its control pitch with its first
    two time derivatives (rotor._controls): theta = theta_0 + theta_1c cos psi + theta_1s sin psi."""
    psi = om * t + np.pi * b
    cb, sb = np.cos(psi), np.sin(psi)
    return (cb, sb, ctrl[0] + ctrl[1] * cb + ctrl[2] * sb, om * (-ctrl[1] * sb + ctrl[2] * cb),
            -om ** 2 * (ctrl[1] * cb + ctrl[2] * sb))


@njit(**_JIT)
def _columns(op_t, x, out):
    """out = op x with op given transposed (n, q): a sum of columns, vectorised over q."""
    q = out.shape[0]
    for r in range(q):
        out[r] = 0.0
    for m in range(x.shape[0]):
        xm = x[m]
        for r in range(q):
            out[r] += op_t[m, r] * xm


@njit(cache=True, fastmath={'reassoc'}, error_model='numpy')
def _rows_sub(op_t, load, out):
    """out -= op^T load with op^T given (n, q): n reductions over q, which vectorise only when
    the sum may be reassociated (the one fast-math flag of the kernel; deterministic, and equal
    to the ordered sum to rounding)."""
    for i in range(out.shape[0]):
        acc = 0.0
        for r in range(op_t.shape[1]):
            acc += op_t[i, r] * load[r]
        out[i] -= acc


@njit(**_JIT)
def _scratch(n, n_p, n_s):
    return (np.empty(4 * n_p), np.empty(3 * n_p), np.empty(4 * n_p), np.empty(5 * n_s),
            np.empty(3 * n_s), np.empty(3 * n_s), np.empty(n), np.empty((2, n)), np.empty((2, n_p)),
            np.empty((2, n_p)), np.empty((2, n_s, 3)), np.empty((2, n_s)), np.empty((2, 5 * n_s)),
            np.empty(3 * n_p), np.empty(3 * n_p), np.empty(3 * n_p), np.empty(n_p * n),
            np.empty(n_p * n), np.empty(n_p), np.empty(n_p), np.empty(n_p), np.empty(n_p),
            np.empty(n_p), np.empty(n * n), np.empty(n))


@njit(**_JIT)
def _deriv(x, t, ctrl, lam_i, kx, ky, w, has_w, ops, xdot, snapshot, snap, scratch):
    """State derivative of one run into xdot; with snapshot, the sensor quantities into snap."""
    (pos_t, rate_t, sec_t, sec_rate_t, vwphi_t, coriolis, rotation_t, fore_mass_t,
     mass_inv_t, fore_t, gravity_v, gravity_w, control_inertia, half_sum, half_diff, gj_w, tip,
     points, sections, par) = ops
    (f, fr, load, fs, fsd, sload, q, etadd, c2_p, s2_p, f_sec, m_span, fs_keep, pp, pv, pa,
     a_eta, a_etad, c0_p, s0_p, fore_u, fore_ud, fore_udd, cor_t, sload_q) = scratch
    n = q.shape[0]
    n_p = points.shape[0]
    n_s = sections.shape[0]
    om = par[P_OMEGA]
    mu = par[P_MU]
    alpha_s = ctrl[3]
    sin_as, cos_as = np.sin(alpha_s), np.cos(alpha_s)
    g = par[P_GRAVITY]
    air_x = -par[P_FLIGHT_SPEED] * cos_as
    air_z0 = -par[P_FLIGHT_SPEED] * sin_as
    radius = par[P_RADIUS]
    for b in range(2):
        eta = x[b * n:(b + 1) * n]
        etad = x[2 * n + b * n:2 * n + (b + 1) * n]
        cb, sb, theta, theta_d, theta_dd = _blade_pitch(om, t, b, ctrl)
        # --- structure, exact in the total pitch (rotor._structural_points) ---------------
        _columns(pos_t[b], eta, f)           # kv, kw, phi, dphi at the points
        _columns(rate_t[b], etad, fr)        # kvd, kwd, dphid
        c2t, s2t = np.cos(2.0 * theta), np.sin(2.0 * theta)
        # cos / sin of 2 (theta + twist) by angle addition, then of 2 (theta + twist + phi) by
        # angle addition with cos / sin of the small 2 phi (_sincos_small; libm above its range)
        small = True
        for p in range(n_p):
            if abs(2.0 * f[2 * n_p + p]) > SMALL_ANGLE:
                small = False
        for p in range(n_p):
            c0 = c2t * points[p, 2] - s2t * points[p, 3]
            s0 = s2t * points[p, 2] + c2t * points[p, 3]
            c0_p[p], s0_p[p] = c0, s0
            two_phi = 2.0 * f[2 * n_p + p]
            if small:
                cp, sp = _sincos_small(two_phi)
            else:
                cp, sp = np.cos(two_phi), np.sin(two_phi)
            c2_p[b, p] = c0 * cp - s0 * sp
            s2_p[b, p] = s0 * cp + c0 * sp
        for p in range(n_p):
            kv, kw, dph = f[p], f[n_p + p], f[3 * n_p + p]
            kvd, kwd, dphd = fr[p], fr[n_p + p], fr[2 * n_p + p]
            c2, s2 = c2_p[b, p], s2_p[b, p]
            hs, hd = half_sum[b, p], half_diff[b, p]
            dvv, dww, dvw = hs + hd * c2, hs - hd * c2, hd * s2
            # damping at the undeformed pitch theta + twist
            c0, s0 = c0_p[p], s0_p[p]
            evv, eww, evw = hs + hd * c0, hs - hd * c0, hd * s0
            load[p] = dvv * kv + dvw * kw + mu * (evv * kvd + evw * kwd)
            load[n_p + p] = dvw * kv + dww * kw + mu * (evw * kvd + eww * kwd)
            load[2 * n_p + p] = (hd * (-s2 * (kv ** 2 - kw ** 2) + 2.0 * c2 * kv * kw)
                                 + points[p, 1] * s2)
            load[3 * n_p + p] = gj_w[b, p] * (dph + mu * dphd)
        for i in range(n):
            q[i] = 0.0
        _rows_sub(pos_t[b], load, q)         # q = -op_pos^T load
        rot = rotation_t[b]
        fm = fore_mass_t[b]
        # gravity in blade axes (rotor.evaluate)
        gx = -g * sin_as * cb
        gy = g * sin_as * sb
        gz = -g * cos_as
        for j in range(n):
            ej = om ** 2 * eta[j]
            gj = gx * eta[j]
            for i in range(n):
                q[i] += rot[j, i] * ej - fm[j, i] * gj
        for i in range(n):
            q[i] += (-theta_dd * control_inertia[b, i] + gy * gravity_v[b, i]
                     + gz * gravity_w[b, i])
        # Coriolis flap-lag, quadratic
        _columns(coriolis[b], etad, cor_t)   # C(etad)[j, i] = sum_m C[i n + j, m] etad_m
        for j in range(n):
            s = 2.0 * om * eta[j]
            o = j * n
            for i in range(n):
                q[i] += cor_t[o + i] * s
        # --- aerodynamics at the sections (rotor.evaluate, aero.blade_loads) -------------
        _columns(sec_t[b], eta, fs)          # v, w, phi, v', w'
        _columns(sec_rate_t[b], etad, fsd)   # v., w., phi.
        for s in range(n_s):
            r = sections[s, 0]
            v_s, ph_s, dv_s, dw_s = fs[s], fs[2 * n_s + s], fs[3 * n_s + s], fs[4 * n_s + s]
            vd_s, wd_s, phd_s = fsd[s], fsd[n_s + s], fsd[2 * n_s + s]
            x0 = -cb * r + sb * v_s
            y0 = -sb * r - cb * v_s
            lam = lam_i * (1.0 - kx * x0 / radius - ky * y0 / radius)
            air_z = air_z0 - lam * par[P_TIP_SPEED]
            rx = -cb * air_x + om * v_s
            ry = sb * air_x - vd_s - om * r
            rz = air_z - wd_s
            inv_a = 1.0 / np.sqrt(1.0 + dv_s ** 2)
            inv_b = 1.0 / np.sqrt(1.0 + dw_s ** 2)
            ca, sa, cbt, sbt = inv_a, dv_s * inv_a, inv_b, dw_s * inv_b
            rel1 = -sa * rx + ca * ry
            rel2 = -ca * sbt * rx - sa * sbt * ry + cbt * rz
            theta_sec = theta + sections[s, 2] + ph_s
            u_t = -rel1
            u_p = -rel2
            speed = np.sqrt(u_t ** 2 + u_p ** 2)
            alpha = theta_sec - np.arctan2(u_p, u_t)
            cl = 0.5 * par[P_LIFT_SLOPE] * np.sin(2.0 * alpha)
            hq = 0.5 * par[P_RHO] * par[P_CHORD] * speed
            fl1 = hq * (-cl * u_p - par[P_CD0] * u_t)
            fl2 = hq * (cl * u_t - par[P_CD0] * u_p)
            msp = 0.0
            if par[P_PITCH_DAMPING] != 0.0:
                msp = -(np.pi / 8.0) * par[P_RHO] * par[P_CHORD] ** 3 * np.abs(u_t) * (theta_d + phd_s)
            fx = -sa * fl1 - ca * sbt * fl2
            fy = ca * fl1 - sa * sbt * fl2
            fz = cbt * fl2
            if has_w:
                fy += w[3 * b + 1]
                fz += w[3 * b]
                msp += w[3 * b + 2]
            f_sec[b, s, 0], f_sec[b, s, 1], f_sec[b, s, 2] = fx, fy, fz
            m_span[b, s] = msp
            ws = sections[s, 1]
            sload[s], sload[n_s + s], sload[2 * n_s + s] = ws * fy, ws * fz, ws * msp
        for i in range(n):
            sload_q[i] = 0.0
        _rows_sub(sec_rate_t[b], sload, sload_q)
        for i in range(n):
            q[i] -= sload_q[i]
        if snapshot:
            for r in range(5 * n_s):
                fs_keep[b, r] = fs[r]
        # --- modal accelerations ----------------------------------------------------------
        mi = mass_inv_t[b]
        for i in range(n):
            etadd[b, i] = 0.0
        for j in range(n):
            qj = q[j]
            for i in range(n):
                etadd[b, i] += mi[j, i] * qj
        for i in range(n):
            xdot[b * n + i] = etad[i]
            xdot[2 * n + b * n + i] = etadd[b, i]
    if not snapshot:
        return

    # --- snapshot (rotor._snapshot): force summation over the points, about the hub centre --
    for k in range(6):
        snap[k] = 0.0
    for b in range(2):
        eta = x[b * n:(b + 1) * n]
        etad = x[2 * n + b * n:2 * n + (b + 1) * n]
        cb, sb, theta, theta_d, theta_dd = _blade_pitch(om, t, b, ctrl)
        gx = -g * sin_as * cb
        gy = g * sin_as * sb
        gz = -g * cos_as
        _columns(vwphi_t[b], eta, pp)
        _columns(vwphi_t[b], etad, pv)
        _columns(vwphi_t[b], etadd[b], pa)
        _columns(fore_t[b], eta, a_eta)      # A_p eta, (n, P) flattened
        _columns(fore_t[b], etad, a_etad)
        # foreshortening u = -eta^T A_p eta / 2 and its rates, summed over i with the points inner
        for p in range(n_p):
            fore_u[p] = 0.0
            fore_ud[p] = 0.0
            fore_udd[p] = 0.0
        eb = etadd[b]
        for i in range(n):
            e_i, ed_i, edd_i = eta[i], etad[i], eb[i]
            o = i * n_p
            for p in range(n_p):
                a = a_eta[o + p]
                fore_u[p] += a * e_i
                fore_ud[p] += a * ed_i
                fore_udd[p] += a * edd_i + a_etad[o + p] * ed_i
        fx = fy = fz = 0.0
        mx = my = mz = 0.0
        for p in range(n_p):
            u, ud, udd = -0.5 * fore_u[p], -fore_ud[p], -fore_udd[p]
            v, wf = pp[p], pp[n_p + p]
            vd, phd = pv[p], pv[2 * n_p + p]
            vdd, wdd, phdd = pa[p], pa[n_p + p], pa[2 * n_p + p]
            px = points[p, 5] + u
            m = points[p, 4]
            lx = m * (gx - udd + 2.0 * om * vd + om ** 2 * px)
            ly = m * (gy - vdd - 2.0 * om * ud + om ** 2 * v)
            lz = m * (gz - wdd)
            th_d = theta_d + phd
            th_dd = theta_dd + phdd
            c2, s2 = c2_p[b, p], s2_p[b, p]
            diff, i_p = points[p, 6], points[p, 7]
            hx = i_p * th_dd - 0.5 * om ** 2 * diff * s2
            hy = om * th_d * (i_p + diff * c2)
            hz = om * th_d * diff * s2
            fx += lx
            fy += ly
            fz += lz
            mx += v * lz - wf * ly - hx
            my += wf * lx - px * lz - hy
            mz += px * ly - v * lx - hz
        ax = ay = az = 0.0
        bx = by = bz = 0.0
        for s in range(n_s):
            r, ws = sections[s, 0], sections[s, 1]
            v_s, w_s = fs_keep[b, s], fs_keep[b, n_s + s]
            sx, sy, sz = ws * f_sec[b, s, 0], ws * f_sec[b, s, 1], ws * f_sec[b, s, 2]
            ax += sx
            ay += sy
            az += sz
            bx += v_s * sz - w_s * sy + ws * m_span[b, s]
            by += w_s * sx - r * sz
            bz += r * sy - v_s * sx
        force = (fx + ax, fy + ay, fz + az)
        moment = (mx + bx, my + by, mz + bz)
        base = 6 + 6 * b
        # blade axes -> F0: e_x = (-cos, -sin, 0), e_y = (sin, -cos, 0), e_z
        snap[base + 0] = -cb * force[0] + sb * force[1]
        snap[base + 1] = -sb * force[0] - cb * force[1]
        snap[base + 2] = force[2]
        snap[base + 3] = -cb * moment[0] + sb * moment[1]
        snap[base + 4] = -sb * moment[0] - cb * moment[1]
        snap[base + 5] = moment[2]
        for k in range(6):
            snap[k] += snap[base + k]
        for k in range(3):
            snap[18 + 3 * b + k] = force[k]
            snap[24 + 3 * b + k] = moment[k]
        tv = tw = tphi = 0.0
        for i in range(n):
            tv += tip[b, 0, i] * eta[i]
            tw += tip[b, 1, i] * eta[i]
            tphi += tip[b, 2, i] * eta[i]
        snap[30 + b] = tw
        snap[32 + b] = -tv
        snap[34 + b] = theta + par[P_TWIST_TIP] + tphi
        snap[36 + b] = tphi


@njit(**_JIT)
def _fly_chunk(lo, hi, x0, t_s, dt_s, substeps, controls, lam_i, kx, ky, w, has_w, ops, keep,
               k_rec, snaps, accel, store_states, states, x_end):
    """Runs lo..hi-1 over the T = len(t_s) sample intervals (integrate.rk4_interval's RK4)."""
    n_x = x0.shape[1]
    n = n_x // 4
    n_t = t_s.shape[0]
    n_rec = n_t - k_rec
    points, sections = ops[_POINTS], ops[_SECTIONS]
    scratch = _scratch(n, points.shape[0], sections.shape[0])
    etadd = scratch[7]
    stages = np.empty((4, n_x))
    xst = np.empty(n_x)
    xc = np.empty(n_x)
    wk = np.zeros(6)
    dummy = np.empty(N_SNAP)
    for r in range(lo, hi):
        for j in range(n_x):
            xc[j] = x0[r, j]
            if store_states:
                states[r, 0, j] = xc[j]
        ctrl = controls[r]
        for k in range(n_t):
            if has_w:
                for j in range(6):
                    wk[j] = w[r, k, j]
            h = dt_s[k] / substeps
            half = 0.5 * h
            record = keep and k >= k_rec
            js = r * n_rec + (k - k_rec) if record else 0
            for sub in range(substeps):
                ti = t_s[k] + sub * h
                snap = sub == 0 and record
                _deriv(xc, ti, ctrl, lam_i[r], kx[r], ky[r], wk, has_w, ops, stages[0], snap,
                       snaps[js] if snap else dummy, scratch)
                if snap:
                    for j in range(etadd.shape[1]):
                        accel[js, 0, j] = etadd[0, j]
                        accel[js, 1, j] = etadd[1, j]
                for stage in range(1, 4):
                    step = half if stage < 3 else h
                    for j in range(n_x):
                        xst[j] = xc[j] + step * stages[stage - 1, j]
                    _deriv(xst, ti + step, ctrl, lam_i[r], kx[r], ky[r], wk, has_w, ops,
                           stages[stage], False, dummy, scratch)
                for j in range(n_x):
                    xc[j] = xc[j] + (h / 6.0) * (stages[0, j] + 2.0 * stages[1, j]
                                                 + 2.0 * stages[2, j] + stages[3, j])
            if store_states:
                for j in range(n_x):
                    states[r, k + 1, j] = xc[j]
        for j in range(n_x):
            x_end[r, j] = xc[j]


@njit(parallel=True, **_JIT)
def _fly_parallel(x0, t_s, dt_s, substeps, controls, lam_i, kx, ky, w, has_w, ops, keep, k_rec,
                  snaps, accel, store_states, states, x_end, n_chunks):
    nb = x0.shape[0]
    for c in prange(n_chunks):
        _fly_chunk(c * nb // n_chunks, (c + 1) * nb // n_chunks, x0, t_s, dt_s, substeps,
                   controls, lam_i, kx, ky, w, has_w, ops, keep, k_rec, snaps, accel,
                   store_states, states, x_end)


@njit(**_JIT)
def _evaluate_batch(x, t, controls, lam_i, kx, ky, w, has_w, ops, snapshot, xdot, snaps, accel):
    """One derivative (and snapshot) per row: the kernel's evaluate, for the tests."""
    n = x.shape[1] // 4
    points, sections = ops[_POINTS], ops[_SECTIONS]
    scratch = _scratch(n, points.shape[0], sections.shape[0])
    for r in range(x.shape[0]):
        _deriv(x[r], t[r], controls[r], lam_i[r], kx[r], ky[r], w[r], has_w, ops, xdot[r],
               snapshot, snaps[r], scratch)
        if snapshot:
            accel[r] = scratch[7]


def _snapshot_dict(snaps, accel):
    """The kernel's packed snapshot rows as rotor._snapshot's dictionary."""
    return {
        'hub_wrench': snaps[:, 0:6],
        'hub_wrench_blades': snaps[:, 6:18].reshape(-1, 2, 6),
        'root_force': snaps[:, 18:24].reshape(-1, 2, 3),
        'root_moment': snaps[:, 24:30].reshape(-1, 2, 3),
        'tip_flap_displacement': snaps[:, 30:32],
        'tip_lag_displacement': snaps[:, 32:34],
        'tip_pitch': snaps[:, 34:36],
        'elastic_tip_twist': snaps[:, 36:38],
        'modal_acceleration': accel,
    }


def _runs(rotor, controls, nb):
    controls = np.ascontiguousarray(np.broadcast_to(np.asarray(controls, float), (nb, 4)))
    lam_i, kx, ky = (np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), (nb,)))
                     for v in rotor._inflow(controls[:, 3]))
    return controls, lam_i, kx, ky


def evaluate(rotor, x, t, controls, w=None, snapshot=False):
    """rotor.evaluate computed by the kernel, row by row (for the tests; flights use fly)."""
    x = np.ascontiguousarray(x, float)
    nb = x.shape[0]
    ops = rotor.kernel_operators().arrays()
    t = np.ascontiguousarray(np.broadcast_to(np.asarray(t, float), (nb,)))
    controls, lam_i, kx, ky = _runs(rotor, controls, nb)
    has_w = w is not None
    w_arr = np.ascontiguousarray(w, float) if has_w else np.zeros((nb, 6))
    xdot = np.empty_like(x)
    snaps = np.empty((nb, N_SNAP))
    accel = np.empty((nb, 2, rotor.n))
    _evaluate_batch(x, t, controls, lam_i, kx, ky, w_arr, has_w, ops, bool(snapshot), xdot,
                    snaps, accel)
    return (xdot, _snapshot_dict(snaps, accel)) if snapshot else xdot


def flight_arrays(rotor, nb, n_t, n_x, noise, keep_from, store_states):
    """The flight kernels' noise input, checked, and output arrays (fly, deviation.fly):
    (w, has_w, keep, k_rec, snaps, accel, states, x_end)."""
    has_w = noise is not None
    w = np.ascontiguousarray(noise, float) if has_w else np.zeros((1, 1, 6))
    if has_w and w.shape != (nb, n_t, 6):
        raise ValueError(f'noise must be (B, T, 6) = {(nb, n_t, 6)}, got {w.shape}')
    keep = keep_from is not None
    k_rec = int(keep_from) if keep else 0
    ns = nb * (n_t - k_rec) if keep else 1
    states = np.empty((nb, n_t + 1, n_x) if store_states else (1, 1, n_x))
    return (w, has_w, keep, k_rec, np.empty((ns, N_SNAP)), np.empty((ns, 2, rotor.n)), states,
            np.empty((nb, n_x)))


def fly(rotor, x0, t_start, dt, controls, *, substeps, noise=None, blade=None, keep_from=None,
        store_states=True, parallel=None):
    """Integrate runs x0 (B, 4n) over T = len(t_start) sample intervals in one kernel call
    (the rigid fast_eom.fly's interface; `blade` must be None: the elastic rotor has no
    per-blade parameters). Returns (states (B, T + 1, 4n) or the final states, snapshot dict
    with leading axis B * (T - keep_from), or None)."""
    if blade is not None:
        raise ValueError('the elastic rotor has no per-blade parameters (blade must be None)')
    x0 = np.ascontiguousarray(x0, float)
    if x0.ndim != 2 or x0.shape[1] != rotor.n_x:
        raise ValueError(f'x0 must be (B, {rotor.n_x}), got {x0.shape}')
    nb, n_x = x0.shape
    t_s = np.ascontiguousarray(t_start, float)
    n_t = t_s.shape[0]
    dt_s = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, float), (n_t,)))
    controls, lam_i, kx, ky = _runs(rotor, controls, nb)
    w, has_w, keep, k_rec, snaps, accel, states, x_end = flight_arrays(
        rotor, nb, n_t, n_x, noise, keep_from, store_states)
    args = (x0, t_s, dt_s, int(substeps), controls, lam_i, kx, ky, w, has_w,
            rotor.kernel_operators().arrays(), keep, k_rec, snaps, accel, bool(store_states),
            states, x_end)
    fly_over_runs(_fly_chunk, _fly_parallel, nb, args, parallel)
    if not (np.all(np.isfinite(x_end))):
        raise FloatingPointError('elastic flight kernel: the state diverged (non-finite)')
    return (states if store_states else x_end), (_snapshot_dict(snaps, accel) if keep else None)
