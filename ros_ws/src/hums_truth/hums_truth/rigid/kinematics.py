"""Rotation and rigid-body helpers for batched (leading axes ...) arrays.

The rotor equations are assembled numerically with Kane's method: each body carries its
partial velocities V = d v_O / d qdot and partial angular velocities W = d omega / d qdot
(shape (..., 3, n_q)), the velocity-dependent accelerations a0 and alpha0 (what remains of
the accelerations when qddot = 0) and its angular velocity. Chains of hinges add one axis each.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([one, zero, zero], -1),
                     np.stack([zero, c, -s], -1),
                     np.stack([zero, s, c], -1)], -2)


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, zero, s], -1),
                     np.stack([zero, one, zero], -1),
                     np.stack([-s, zero, c], -1)], -2)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, zero], -1),
                     np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def skew(v):
    """Cross-product matrix [v]x, so that skew(v) @ u = v x u."""
    zero = np.zeros_like(v[..., 0])
    return np.stack([np.stack([zero, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], zero, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], zero], -1)], -2)


def cross(a, b):
    """a x b over the last axis (numpy.cross is several times slower on small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def matvec(a, v):
    return np.einsum('...ij,...j->...i', a, v)


@dataclass
class Motion:
    """Velocity state of a reference point O and the frame attached to it."""

    rot: np.ndarray      # (..., 3, 3) frame-to-inertial rotation
    pos: np.ndarray      # (..., 3) position of O
    vel: np.ndarray      # (..., 3) velocity of O
    omega: np.ndarray    # (..., 3) angular velocity
    v_part: np.ndarray   # (..., 3, n_q) partial velocities of O
    w_part: np.ndarray   # (..., 3, n_q) partial angular velocities
    acc0: np.ndarray     # (..., 3) acceleration of O at qddot = 0
    alpha0: np.ndarray   # (..., 3) angular acceleration at qddot = 0

    def offset(self, d: np.ndarray) -> Motion:
        """The same frame seen from a point O' = O + d (d in inertial axes)."""
        w_cross_d = cross(self.omega, d)
        return Motion(self.rot, self.pos + d, self.vel + w_cross_d, self.omega,
                      self.v_part - skew(d) @ self.w_part, self.w_part,
                      self.acc0 + cross(self.alpha0, d) + cross(self.omega, w_cross_d),
                      self.alpha0)

    def hinge(self, axis: np.ndarray, rot_local: np.ndarray, rate, coordinate: int | None,
              accel_prescribed=0.0) -> Motion:
        """Add a rotation about `axis` (inertial, unit) at `rate`; `coordinate` is its generalized
        coordinate index, or None for a prescribed (rheonomic) rotation with known acceleration."""
        omega = self.omega + rate[..., None] * axis
        w_part = self.w_part
        if coordinate is not None:
            w_part = w_part.copy()
            w_part[..., :, coordinate] += axis
        alpha0 = (self.alpha0 + rate[..., None] * cross(self.omega, axis)
                  + np.asarray(accel_prescribed)[..., None] * axis)
        return Motion(self.rot @ rot_local, self.pos, self.vel, omega, self.v_part, w_part,
                      self.acc0, alpha0)


def body_inertia_terms(m: Motion, mass, first_moment, inertia):
    """Kane's generalized inertia of one rigid body about its reference point O.

    first_moment s = mass * (CM - O) and inertia J about O, both in inertial axes.
    Returns the mass-matrix contribution M (..., n, n) and the velocity terms b (..., n) with
    generalized inertia force = M qddot + b.
    """
    vt = np.swapaxes(m.v_part, -1, -2)
    wt = np.swapaxes(m.w_part, -1, -2)
    s_x = skew(first_moment)
    mass = np.asarray(mass)[..., None, None]
    mm = (mass * vt @ m.v_part + wt @ inertia @ m.w_part
          + wt @ s_x @ m.v_part - vt @ s_x @ m.w_part)
    w_s = cross(m.omega, first_moment)
    lin = mass[..., 0] * m.acc0 + cross(m.alpha0, first_moment) + cross(m.omega, w_s)
    ang = (matvec(inertia, m.alpha0) + cross(m.omega, matvec(inertia, m.omega))
           + cross(first_moment, m.acc0))
    b = matvec(vt, lin) + matvec(wt, ang)
    return mm, b
