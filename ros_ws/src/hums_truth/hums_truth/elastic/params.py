"""Parameters of the hingeless elastic rotor (data/elastic.yaml), the crack, and the input errors.

Errors are ValueError subclasses whose message names the offending parameter:
    ElasticParameterError   a YAML value missing, not a number or outside its documented range
    CrackLocationError      a crack location x/R not strictly inside (0, 1)
    StiffnessReductionError a stiffness reduction not strictly inside (0, 1)
    CrackDepthError         a crack depth ratio a/h not inside (0, 0.6] (fracture.py's range)
    MeshError               a mesh that cannot host the requested crack locations (a location on
                            an element boundary, or two locations in one element)
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from ..params import SHARED_RANGES, RotorParams, check_scalar
from .fracture import MAX_DEPTH_RATIO


class ElasticParameterError(ValueError):
    """A parameter of data/elastic.yaml is missing, of the wrong kind or outside its range."""


class CrackLocationError(ValueError):
    """Crack location x/R outside the open interval (0, 1)."""


class StiffnessReductionError(ValueError):
    """Stiffness reduction outside the open interval (0, 1)."""


class CrackDepthError(ValueError):
    """Crack depth ratio a/h outside (0, MAX_DEPTH_RATIO]."""


class MeshError(ValueError):
    """The beam mesh cannot host the requested crack locations in distinct elements."""


# (section, key) -> (low, high): the documented validity range of each scalar (those the
# rigid rotor shares, with the same ranges, from ..params).
_RANGES = {
    **SHARED_RANGES,
    ('rotor', 'rotor_speed'): (0.0, 100.0),
    ('rotor', 'root_offset'): (0.0, 1.5),
    ('structure', 'mass_per_length'): (1.0, 100.0),
    ('structure', 'ei_flap'): (1.0e2, 1.0e8),
    ('structure', 'ei_chord'): (1.0e2, 1.0e9),
    ('structure', 'gj'): (1.0e2, 1.0e8),
    ('structure', 'radius_of_gyration_chordwise'): (0.001, 1.0),
    ('structure', 'radius_of_gyration_flapwise'): (0.0, 1.0),
    ('structure', 'structural_damping'): (0.0, 0.05),
    ('structure', 'section_thickness'): (0.005, 0.5),
    ('structure', 'poisson_ratio'): (0.0, 0.5),
    ('mesh', 'elements'): (2, 200),
    ('mesh', 'gauss_points'): (3, 8),
    ('mesh', 'aero_sections'): (4, 64),
    ('modes', 'filter'): (1, 40),
    ('modes', 'truth'): (1, 60),
    ('modes', 'reference_collective'): (-0.3, 0.5),
    ('process_noise', 'flap_load'): (0.0, 1.0e4),
    ('process_noise', 'lag_load'): (0.0, 1.0e4),
    ('process_noise', 'torsion_load'): (0.0, 1.0e3),
    ('crack', 'reduction'): (0.0, 1.0),
    ('crack', 'blade'): (1, 2),
    ('crack', 'depth_ratio'): (0.0, MAX_DEPTH_RATIO),
}
# The crack definitions of the crack section: 'element_fraction' = the source's (the stiffnesses
# of the element containing the crack x (1 - reduction): a crack whose size scales with the
# element length), 'depth' = a physical edge crack of depth ratio a/h (fracture.py).
CRACK_DEFINITIONS = ('element_fraction', 'depth')
_INTEGER = {'blades', 'elements', 'gauss_points', 'aero_sections', 'filter', 'truth', 'blade'}
_SECTIONS = ('rotor', 'structure', 'mesh', 'modes', 'aerodynamics', 'flight', 'process_noise',
             'crack')


def check_location(location, name: str = 'crack location') -> float:
    """x/R as a float strictly inside (0, 1), else CrackLocationError naming `name`."""
    try:
        value = float(location)
    except (TypeError, ValueError):
        raise CrackLocationError(f'{name} = {location!r} is not a number (x/R in (0, 1))') from None
    if not (np.isfinite(value) and 0.0 < value < 1.0):
        raise CrackLocationError(f'{name} = {location!r}: must be x/R strictly inside (0, 1)')
    return value


def check_reduction(reduction, name: str = 'stiffness reduction') -> float:
    try:
        value = float(reduction)
    except (TypeError, ValueError):
        raise StiffnessReductionError(f'{name} = {reduction!r} is not a number (in (0, 1))') from None
    if not (np.isfinite(value) and 0.0 < value < 1.0):
        raise StiffnessReductionError(f'{name} = {reduction!r}: must be a fraction strictly '
                                      'inside (0, 1) (0.05 = 5 % softer)')
    return value


def check_depth_ratio(depth_ratio, name: str = 'crack depth ratio a/h') -> float:
    try:
        value = float(depth_ratio)
    except (TypeError, ValueError):
        raise CrackDepthError(f'{name} = {depth_ratio!r} is not a number') from None
    if not (np.isfinite(value) and 0.0 < value <= MAX_DEPTH_RATIO):
        raise CrackDepthError(f'{name} = {depth_ratio!r}: must be inside (0, {MAX_DEPTH_RATIO:g}] '
                              '(the validity range of the stress-intensity factors)')
    return value


@dataclass(frozen=True)
class Crack:
    """A local crack at x/R = `location` in blade `blade` (0-based), by one of two definitions:

    depth_ratio None  the source's ('element_fraction'): all three stiffnesses (EI flap, EI chord,
                      GJ) of the element containing the location x (1 - `reduction`)
    depth_ratio a/h   a physical open edge crack of depth a in the section thickness h: a local
                      flap, chord and torsion compliance (fracture.py), independent of the mesh
    """

    location: float
    reduction: float = 0.05
    blade: int = 0
    depth_ratio: float | None = None

    def __post_init__(self):
        object.__setattr__(self, 'location', check_location(self.location))
        object.__setattr__(self, 'reduction', check_reduction(self.reduction))
        if self.blade not in (0, 1):
            raise ElasticParameterError(f'crack blade = {self.blade!r}: 0 or 1 (blade 1 or 2)')
        if self.depth_ratio is not None:
            object.__setattr__(self, 'depth_ratio', check_depth_ratio(self.depth_ratio))

    @property
    def physical(self) -> bool:
        return self.depth_ratio is not None

    @property
    def name(self) -> str:
        return f'crack_{self.location:.2f}'

    def label(self) -> str:
        size = (f'a/h={self.depth_ratio:g}' if self.physical
                else f'-{100 * self.reduction:g}% of one element')
        return f'crack x/R={self.location:.2f} {size} (blade {self.blade + 1})'


def crack_name(crack: Crack | None) -> str:
    return 'undamaged' if crack is None else crack.name


@dataclass(frozen=True)
class ElasticParams:
    """All data of the elastic rotor; attribute names are the YAML keys (see data/elastic.yaml)."""

    blades: int
    radius: float
    chord: float
    twist: float
    rotor_speed: float
    root_offset: float
    root_cutout: float
    mass_per_length: float
    ei_flap: float
    ei_chord: float
    gj: float
    radius_of_gyration_chordwise: float
    radius_of_gyration_flapwise: float
    structural_damping: float
    section_thickness: float
    poisson_ratio: float
    elements: int
    gauss_points: int
    aero_sections: int
    filter: int
    truth: int
    reference_collective: float
    truth_structure: str
    air_density: float
    lift_curve_slope: float
    profile_drag: float
    inflow: str
    pitch_aero_damping: bool
    advance_ratio: float
    fuselage_mass: float
    fuselage_flat_plate_area: float
    gravity: float
    flap_load: float
    lag_load: float
    torsion_load: float
    reduction: float
    blade: int
    crack_definition: str
    depth_ratio: float
    filter_locations: tuple
    truth_locations: tuple

    def __post_init__(self):
        for (section, key), (low, high) in _RANGES.items():
            value = check_scalar(section, key, getattr(self, key), low, high,
                                 ElasticParameterError, integer=key in _INTEGER)
            if key not in _INTEGER:
                value = float(value)
            object.__setattr__(self, key, value)
        if self.truth_structure not in ('exact', 'second_order'):
            raise ElasticParameterError(f"modes.truth_structure = {self.truth_structure!r}: "
                                        "'exact' or 'second_order'")
        if self.inflow not in ('uniform', 'drees'):
            raise ElasticParameterError(f"aerodynamics.inflow = {self.inflow!r}: 'uniform' or 'drees'")
        if not self.root_offset < self.root_cutout < self.radius:
            raise ElasticParameterError('need root_offset < root_cutout < radius '
                                        f'({self.root_offset}, {self.root_cutout}, {self.radius})')
        if not 0.0 < self.reduction < 1.0:
            check_reduction(self.reduction, 'crack.reduction')
        if self.crack_definition not in CRACK_DEFINITIONS:
            raise ElasticParameterError(f'crack.crack_definition = {self.crack_definition!r}: '
                                        + ' or '.join(repr(d) for d in CRACK_DEFINITIONS))
        if not 0.0 < self.depth_ratio:
            check_depth_ratio(self.depth_ratio, 'crack.depth_ratio')
        for key in ('filter_locations', 'truth_locations'):
            values = getattr(self, key)
            if isinstance(values, (str, bytes)) or not hasattr(values, '__iter__'):
                raise ElasticParameterError(f'crack.{key} must be a list of x/R values')
            locs = tuple(check_location(v, f'crack.{key}') for v in values)
            if not locs:
                raise ElasticParameterError(f'crack.{key} is empty')
            object.__setattr__(self, key, locs)
        if self.filter > self.truth:
            raise ElasticParameterError(f'modes.filter = {self.filter} > modes.truth = {self.truth}: '
                                        'the truth keeps at least the filters\' modes')

    # ------------------------------------------------------------------------------------
    @property
    def blade_length(self) -> float:
        return self.radius - self.root_offset

    @property
    def polar_inertia(self) -> float:
        """I_p per unit length about the elastic axis [kg m]."""
        return self.mass_per_length * (self.radius_of_gyration_chordwise ** 2
                                       + self.radius_of_gyration_flapwise ** 2)

    @property
    def propeller_inertia(self) -> float:
        """(I_zz - I_yy) per unit length [kg m]: chordwise minus flapwise second moment."""
        return self.mass_per_length * (self.radius_of_gyration_chordwise ** 2
                                       - self.radius_of_gyration_flapwise ** 2)

    @property
    def tip_speed(self) -> float:
        return self.rotor_speed * self.radius

    @property
    def flight_speed(self) -> float:
        return self.advance_ratio * self.tip_speed

    @property
    def noise_sigma(self) -> np.ndarray:
        """(6,) process-noise standard deviations: flap, lag, torsion of blade 1, then blade 2."""
        return np.array([self.flap_load, self.lag_load, self.torsion_load] * 2, float)

    def aero_params(self) -> RotorParams:
        """The rigid rotor's parameter object carrying the aerodynamic data, for aero.py.

        Only radius, chord, twist, rotor speed, root cutout (with hinge_offset = root_offset),
        the aerodynamic and flight fields are used; the rigid-rotor-only fields get neutral
        values inside their ranges (no pitch link, no dampers: they do not exist here)."""
        return RotorParams(
            blades=2, radius=self.radius, chord=self.chord, twist=self.twist,
            rotor_speed=max(self.rotor_speed, 5.0), mass_per_length=self.mass_per_length,
            hinge_offset=self.root_offset, root_cutout=self.root_cutout,
            pitch_inertia=min(max(self.polar_inertia * self.blade_length, 0.05), 50.0),
            pitch_horn_arm=0.25, pitch_link_stiffness=1.0e6, lag_damping=0.0, pitch_damping=0.0,
            air_density=self.air_density, lift_curve_slope=self.lift_curve_slope,
            profile_drag=self.profile_drag, inflow=self.inflow,
            pitch_aero_damping=bool(self.pitch_aero_damping), advance_ratio=self.advance_ratio,
            fuselage_mass=self.fuselage_mass,
            fuselage_flat_plate_area=self.fuselage_flat_plate_area, gravity=self.gravity)

    def replace(self, **changes) -> ElasticParams:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def load(cls, path: str | Path | None = None) -> ElasticParams:
        """Load the YAML (default: the packaged data/elastic.yaml) and validate it."""
        if path is None:
            text = resources.files('hums_truth').joinpath('data/elastic.yaml').read_text()
        else:
            text = Path(path).read_text()
        doc = yaml.safe_load(text)
        if not isinstance(doc, dict):
            raise ElasticParameterError(f'parameter file {path or "elastic.yaml"} is not a mapping')
        flat = {}
        for section in _SECTIONS:
            part = doc.get(section)
            if not isinstance(part, dict):
                raise ElasticParameterError(f'parameter file {path or "elastic.yaml"}: missing '
                                            f'section {section!r}')
            overlap = set(flat) & set(part)
            if overlap:
                raise ElasticParameterError(f'parameters repeated across sections: {sorted(overlap)}')
            flat.update(part)
        unknown = set(flat) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ElasticParameterError(f'unknown parameters: {sorted(unknown)}')
        missing = {f.name for f in dataclasses.fields(cls)} - set(flat)
        if missing:
            raise ElasticParameterError(f'missing parameters: {sorted(missing)}')
        return cls(**flat)

    def default_crack(self, location: float) -> Crack:
        """The crack of this file's crack_definition (its reduction or depth ratio, its blade)
        at x/R = location."""
        if self.crack_definition == 'depth':
            return Crack(location, self.reduction, int(self.blade) - 1, self.depth_ratio)
        return Crack(location, self.reduction, int(self.blade) - 1)

    def physical_crack(self, location: float, depth_ratio: float) -> Crack:
        """A physical crack of depth ratio a/h at x/R = location in this file's cracked blade."""
        return Crack(location, self.reduction, int(self.blade) - 1, depth_ratio)
