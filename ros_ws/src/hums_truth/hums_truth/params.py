"""Rotor, aerodynamic, flight and fuselage parameters (data/articulated.yaml), validated on load."""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml


class ParameterError(ValueError):
    """A model parameter is missing, of the wrong kind or outside its documented range."""


# Documented validity ranges of the scalars both rotors share (the rigid rotor of
# data/articulated.yaml and the elastic blade of data/elastic.yaml): (section, key) -> (low, high).
SHARED_RANGES = {
    ('rotor', 'blades'): (2, 2),
    ('rotor', 'radius'): (1.0, 20.0),
    ('rotor', 'chord'): (0.05, 2.0),
    ('rotor', 'twist'): (-0.5, 0.2),
    ('rotor', 'root_cutout'): (0.0, 3.0),
    ('aerodynamics', 'air_density'): (0.0, 1.5),
    ('aerodynamics', 'lift_curve_slope'): (0.0, 7.0),
    ('aerodynamics', 'profile_drag'): (0.0, 0.1),
    ('flight', 'advance_ratio'): (0.0, 0.45),
    ('flight', 'fuselage_mass'): (100.0, 50000.0),
    ('flight', 'fuselage_flat_plate_area'): (0.0, 20.0),
    ('flight', 'gravity'): (0.0, 20.0),
}

# Documented validity range of every scalar parameter of the rigid rotor: (section, key) ->
# (low, high). The model is built and tested over these ranges (property tests); outside them it
# refuses.
_RANGES = {
    **SHARED_RANGES,
    ('rotor', 'rotor_speed'): (5.0, 100.0),
    ('rotor', 'mass_per_length'): (1.0, 100.0),
    ('rotor', 'hinge_offset'): (0.0, 1.5),
    ('rotor', 'pitch_inertia'): (0.05, 50.0),
    ('rotor', 'pitch_horn_arm'): (0.02, 1.0),
    ('rotor', 'pitch_link_stiffness'): (1.0e3, 1.0e8),
    ('rotor', 'lag_damping'): (0.0, 1.0e5),
    ('rotor', 'pitch_damping'): (0.0, 1.0e4),
    ('fuselage', 'hold_frequency'): (0.01, 2.0),
    ('fuselage', 'hold_frequency_position'): (0.01, 2.0),
    ('fuselage', 'hold_damping_ratio'): (0.0, 2.0),
    ('process_noise', 'flap_moment'): (0.0, 1.0e5),
    ('process_noise', 'lag_moment'): (0.0, 1.0e5),
    ('process_noise', 'pitch_moment'): (0.0, 1.0e4),
    ('process_noise', 'fuselage_force'): (0.0, 1.0e5),
    ('process_noise', 'fuselage_moment'): (0.0, 1.0e5),
}


def check_scalar(section: str, key: str, value, low, high, error=None, integer: bool = False):
    """One YAML scalar against its documented range [low, high]; returns it as a number (a
    string parsed, an integer parameter as int), else raises ``error`` (default ParameterError)
    naming ``section.key``."""
    error = error or ParameterError
    if isinstance(value, str):   # PyYAML reads 1.0e6 (no exponent sign) as a string
        try:
            value = float(value)
        except ValueError:
            raise error(f'{section}.{key} = {value!r} is not a number') from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f'{section}.{key} = {value!r} is not a number')
    if integer:
        if float(value) != int(value):
            raise error(f'{section}.{key} = {value!r} must be an integer')
        value = int(value)
    if not np.isfinite(value) or not (low <= value <= high):
        raise error(f'{section}.{key} = {value!r} is outside its documented range [{low}, {high}]')
    return value


# The rate the pitch-bearing damper resists (rotor.pitch_damper_rate): 'total' = the bearing's
# rotation rate, swashplate command + elastic (the physical bearing, the default); 'elastic' =
# the elastic rate only (a damper that sees the pitch-link deflection alone).
PITCH_DAMPER_RATES = ('total', 'elastic')


@dataclass(frozen=True)
class RotorParams:
    """All model data; attribute names follow the YAML keys (see data/articulated.yaml)."""

    blades: int
    radius: float
    chord: float
    twist: float
    rotor_speed: float
    mass_per_length: float
    hinge_offset: float
    root_cutout: float
    pitch_inertia: float
    pitch_horn_arm: float
    pitch_link_stiffness: float
    lag_damping: float
    pitch_damping: float
    air_density: float
    lift_curve_slope: float
    profile_drag: float
    inflow: str
    pitch_aero_damping: bool
    advance_ratio: float
    fuselage_mass: float
    fuselage_flat_plate_area: float
    gravity: float
    fuselage_inertia: tuple = field(default=(5000.0, 18000.0, 15000.0))
    hub_position: tuple = field(default=(0.0, 0.0, 1.9))
    pitch_damper_rate: str = 'total'
    hold_frequency: float = 0.5            # attitude loop (roll, pitch) [Hz]
    hold_frequency_position: float = 0.1   # position (x, y, z) and heading (yaw) loop [Hz]
    hold_damping_ratio: float = 0.7
    flap_moment: float = 0.0
    lag_moment: float = 0.0
    pitch_moment: float = 0.0
    fuselage_force: float = 0.0
    fuselage_moment: float = 0.0

    def __post_init__(self):
        for (section, key), (low, high) in _RANGES.items():
            value = getattr(self, key)
            checked = check_scalar(section, key, value, low, high)
            if isinstance(value, str):  # only a parsed string is replaced (types kept otherwise)
                object.__setattr__(self, key, checked)
        if self.pitch_damper_rate not in PITCH_DAMPER_RATES:
            raise ParameterError(f'rotor.pitch_damper_rate = {self.pitch_damper_rate!r}: use one of '
                                 f'{PITCH_DAMPER_RATES}')
        if self.inflow not in ('uniform', 'drees'):
            raise ParameterError(f"aerodynamics.inflow = {self.inflow!r}: use 'uniform' or 'drees'")
        if not self.hinge_offset < self.root_cutout < self.radius:
            raise ParameterError('need hinge_offset < root_cutout < radius '
                                 f'({self.hinge_offset}, {self.root_cutout}, {self.radius})')
        inertia = np.asarray(self.fuselage_inertia, float)
        if inertia.shape != (3,) or np.any(inertia <= 0) or not np.all(np.isfinite(inertia)):
            raise ParameterError(f'fuselage.inertia must be 3 positive numbers, got {self.fuselage_inertia!r}')
        if np.asarray(self.hub_position, float).shape != (3,):
            raise ParameterError(f'fuselage.hub_position must be 3 numbers, got {self.hub_position!r}')

    # Derived quantities used across the model ------------------------------------------
    @property
    def blade_length(self) -> float:
        """Hinge to tip [m]."""
        return self.radius - self.hinge_offset

    @property
    def tip_speed(self) -> float:
        return self.rotor_speed * self.radius

    @property
    def flight_speed(self) -> float:
        return self.advance_ratio * self.tip_speed

    @property
    def pitch_stiffness(self) -> float:
        """Torsional stiffness of the control system about the feathering axis [N m/rad]."""
        return self.pitch_link_stiffness * self.pitch_horn_arm ** 2

    @property
    def lock_number(self) -> float:
        length = self.blade_length
        return (self.air_density * self.lift_curve_slope * self.chord * self.radius ** 4
                / (self.mass_per_length * length ** 3 / 3.0))

    def replace(self, **changes) -> RotorParams:
        return dataclasses.replace(self, **changes)

    @classmethod
    def load(cls, path: str | Path | None = None) -> RotorParams:
        """Load the YAML (default: the packaged data/articulated.yaml) and validate it.

        The file is read every time; its parse is kept per content (`_from_text`): a study
        builds a bank per cell, and the YAML parse was a third of a bank's build. A
        RotorParams is frozen, so the callers share it."""
        if path is None:
            text = resources.files('hums_truth').joinpath('data/articulated.yaml').read_text()
        else:
            text = Path(path).read_text()
        return cls._from_text(text, str(path) if path is not None else None)

    @classmethod
    @functools.lru_cache(maxsize=32)
    def _from_text(cls, text: str, path: str | None) -> RotorParams:
        doc = yaml.safe_load(text)
        try:
            flat = {}
            for section in ('rotor', 'aerodynamics', 'flight', 'process_noise'):
                flat.update(doc[section])
            fus = doc['fuselage']
            flat['fuselage_inertia'] = tuple(float(v) for v in fus['inertia'])
            flat['hub_position'] = tuple(float(v) for v in fus['hub_position'])
            flat['hold_frequency'] = fus['hold_frequency']
            flat['hold_frequency_position'] = fus['hold_frequency_position']
            flat['hold_damping_ratio'] = fus['hold_damping_ratio']
        except (KeyError, TypeError) as exc:
            raise ParameterError(f'parameter file {path or "articulated.yaml"}: missing {exc}') from exc
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(flat) - known
        if unknown:
            raise ParameterError(f'unknown parameters: {sorted(unknown)}')
        return cls(**flat)
