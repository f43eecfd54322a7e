"""HUMS sensor models (docs/method.md 7.2): channels, units, noise and measurement functions.

A `SensorSet` is any mix of the groups below. `measure(snapshot)` maps the rotor model's
snapshot (hums_truth.rigid.rotor, leading batch axis) to the noise-free channels; the filters
linearize the same function, so truth and filters share one measurement model. Hub loads and
accelerations depend on accelerations, so the snapshot is evaluated with the equations of motion
(and the held process noise): the linear model gets the matching direct feed-through terms.

Groups and channels (SI units):
    tip   tip_flap_b{1,2} [m]   tip displacement normal to the hub plane, (R - e) sin(beta) cos(zeta)
          tip_lag_b{1,2}  [m]   in-plane tip displacement, lag positive, (R - e) sin(zeta)
          (flap hinge first, then the lag hinge on the flapped blade)
          tip_pitch_b{1,2} [rad] geometric pitch at the tip (control + elastic + twist)
    hub   hub_fx, hub_fy, hub_fz [N], hub_mx, hub_my, hub_mz [N m]: loads of the rotor on the
          airframe at the hub centre, non-rotating body axes (x fwd, y left, z up), summed over blades
    accel pilot_seat_z, pilot_seat_y, wing_tip_z, wing_tip_x, hub_y, hub_x [m/s^2]: AC-coupled
          accelerometers (the static 1 g removed), body axes
The tacho is not a channel: it is the once-per-revolution event at azimuth 0 of blade 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STANDARD_GRAVITY = 9.80665


class SensorError(ValueError):
    """Unknown sensor group or channel, or a bad noise setting."""


# Accelerometer positions in body axes relative to the fuselage CG [m] (x fwd, y left, z up);
# the fuselage is the UH-1H class airframe of hums_truth/data/articulated.yaml.
ACCELEROMETER_POSITIONS = {
    'pilot_seat': (2.3, -0.6, -0.5),    # right-hand seat, floor level
    'wing_tip': (0.3, 1.7, -0.6),       # left stub-wing tip
    'hub': (0.0, 0.0, 1.9),             # top of the mast (the hub centre)
}
_AXIS = {'x': 0, 'y': 1, 'z': 2}
ACCEL_CHANNELS = (('pilot_seat', 'z'), ('pilot_seat', 'y'), ('wing_tip', 'z'), ('wing_tip', 'x'),
                  ('hub', 'y'), ('hub', 'x'))

GROUPS = {
    'tip': {
        'channels': ('tip_flap_b1', 'tip_lag_b1', 'tip_pitch_b1',
                     'tip_flap_b2', 'tip_lag_b2', 'tip_pitch_b2'),
        'units': ('m', 'm', 'rad', 'm', 'm', 'rad'),
        'sigma': 1e-3,      # study range 1e-4 .. 1e-2 (m and rad alike)
    },
    'hub': {
        'channels': ('hub_fx', 'hub_fy', 'hub_fz', 'hub_mx', 'hub_my', 'hub_mz'),
        'units': ('N', 'N', 'N', 'N m', 'N m', 'N m'),
        'sigma': 1000.0,    # 1 kN and 1 kN m
    },
    'accel': {
        'channels': tuple(f'{point}_{axis}' for point, axis in ACCEL_CHANNELS),
        'units': ('m/s^2',) * 6,
        'sigma': 0.007 * STANDARD_GRAVITY,   # 0.007 g
    },
}
SENSOR_NAMES = tuple(GROUPS)


def _tip(snap):
    return np.stack([snap['tip_flap_displacement'][:, 0], snap['tip_lag_displacement'][:, 0],
                     snap['tip_pitch'][:, 0], snap['tip_flap_displacement'][:, 1],
                     snap['tip_lag_displacement'][:, 1], snap['tip_pitch'][:, 1]], axis=1)


def _hub(snap):
    return snap['hub_wrench']


def _accel(snap):
    rot = snap['fuselage_rotation']
    omega = snap['fuselage_angular_velocity']
    alpha = snap['fuselage_angular_acceleration']
    acc = snap['fuselage_acceleration']
    out = []
    for point, axis in ACCEL_CHANNELS:
        r = np.einsum('bij,j->bi', rot, np.asarray(ACCELEROMETER_POSITIONS[point]))
        a_point = acc + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
        out.append(np.einsum('bji,bj->bi', rot, a_point)[:, _AXIS[axis]])   # body axes
    return np.stack(out, axis=1)


_MEASURE = {'tip': _tip, 'hub': _hub, 'accel': _accel}


@dataclass(frozen=True)
class SensorSet:
    """An ordered set of sensor groups with per-group noise standard deviations."""

    names: tuple
    noise: dict = field(default_factory=dict)

    def __post_init__(self):
        names = tuple(self.names)
        if not names:
            raise SensorError('a sensor set needs at least one group (tip, hub, accel)')
        for name in names:
            if name not in GROUPS:
                raise SensorError(f'unknown sensor {name!r}; known: {", ".join(SENSOR_NAMES)}')
        if len(set(names)) != len(names):
            raise SensorError(f'sensor groups repeated in {names}')
        noise = {}
        for name in names:
            sigma = float(self.noise.get(name, GROUPS[name]['sigma']))
            if not np.isfinite(sigma) or sigma <= 0.0:
                raise SensorError(f'noise for {name!r} must be a positive number, got {sigma!r}')
            noise[name] = sigma
        extra = set(self.noise) - set(names)
        if extra:
            raise SensorError(f'noise given for sensors not in the set: {sorted(extra)}')
        object.__setattr__(self, 'names', names)
        object.__setattr__(self, 'noise', noise)

    @classmethod
    def from_names(cls, names, noise=None) -> SensorSet:
        if isinstance(names, str):
            names = [n for n in names.replace('+', ',').split(',') if n]
        return cls(tuple(names), dict(noise or {}))

    @property
    def channels(self) -> tuple:
        return tuple(c for n in self.names for c in GROUPS[n]['channels'])

    @property
    def units(self) -> tuple:
        return tuple(u for n in self.names for u in GROUPS[n]['units'])

    @property
    def sigma(self) -> np.ndarray:
        return np.concatenate([np.full(6, self.noise[n]) for n in self.names])

    @property
    def groups(self) -> dict:
        """Sensor group -> slice of its channels in the measurement vector."""
        out, start = {}, 0
        for n in self.names:
            out[n] = slice(start, start + len(GROUPS[n]['channels']))
            start += len(GROUPS[n]['channels'])
        return out

    @property
    def label(self) -> str:
        return '+'.join(self.names)

    def measure(self, snapshot) -> np.ndarray:
        """Noise-free channels (B, m) from a rotor snapshot."""
        return np.concatenate([_MEASURE[n](snapshot) for n in self.names], axis=1)

    def add_noise(self, clean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return clean + rng.standard_normal(clean.shape) * self.sigma


def sensor_set_from_params(p):
    """The SensorSet of a node's parameters: sensors, tip_sigma [m, rad], hub_sigma [N, N m],
    accel_sigma_g [g] (the truth and MMAE nodes share these names)."""
    noise = {"tip": p["tip_sigma"], "hub": p["hub_sigma"],
             "accel": p["accel_sigma_g"] * STANDARD_GRAVITY}
    names = list(dict.fromkeys(p["sensors"]))
    if not names:
        raise SensorError("parameter 'sensors' must name at least one of tip, hub, accel")
    return SensorSet.from_names(names, noise={n: noise[n] for n in names})
