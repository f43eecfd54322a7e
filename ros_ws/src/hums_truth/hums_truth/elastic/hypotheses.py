"""Hypotheses of the crack bank and the truths: build, trim and linearize once, cache on disk.

A hypothesis is (elastic parameters, crack or None, number of modes per blade). Trims and
linear models are cached in memory and as .npz in HUMS_CACHE_DIR (default ~/.cache/hums, the
rigid rotor's cache directory), keyed by a hash of everything they depend on: all parameters of
data/elastic.yaml (or the edited copy), the crack, the mode count, samples/rev, the sensor set
and discretization (linear models), and the source of every model file (`_SOURCES`: this
subpackage's, the truth's flight kernel fast_rotor.py included, the shared aero.py,
integrate.py, linearize.py and params.py (RotorParams carries the aerodynamic data to aero.py),
and sensors.py). The cache itself: hums_truth/cache.py.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..cache import cache_dir, cache_key, cached_linear_model, source_hash
from ..linearize import LinearRotorModel
from .linear import linearize
from .params import Crack, ElasticParams, check_location, crack_name
from .rotor import ElasticRotor
from .threads import single_blas_thread
from .trim import ElasticTrim, solve_trim

_MEMORY: dict = {}
_HERE = Path(__file__).parent
_SOURCES = [_HERE / f for f in ('params.py', 'beam.py', 'blade.py', 'fracture.py', 'rotor.py',
                                'fast_rotor.py', 'trim.py', 'linear.py', 'hypotheses.py')] + \
    [_HERE.parent / f for f in ('aero.py', 'integrate.py', 'linearize.py', 'params.py')]


def _source_hash() -> str:
    return source_hash(_SOURCES)


def _key(*parts) -> str:
    return cache_key(_source_hash(), *parts)


def _crack_key(crack: Crack | None):
    """The crack's fields; the source's crack keeps its key of before the physical crack."""
    if crack is None:
        return None
    key = dataclasses.asdict(crack)
    if key['depth_ratio'] is None:
        del key['depth_ratio']
    return key


def role_modes(ep: ElasticParams, role: str) -> int:
    if role == 'filter':
        return ep.filter
    if role == 'truth':
        return ep.truth
    raise ValueError(f"role = {role!r}: 'filter' or 'truth'")


def make_rotor(ep: ElasticParams, crack: Crack | None, n_modes: int,
               structural: str = 'second_order') -> ElasticRotor:
    """The hypothesis's rotor equations (FE assembly, modes, projections), kept in memory."""
    key = ('rotor', json.dumps([ep.as_dict(), _crack_key(crack), int(n_modes), structural],
                               sort_keys=True, default=str))
    if key not in _MEMORY:
        with single_blas_thread():
            _MEMORY[key] = ElasticRotor(ep, crack, n_modes, structural=structural)
    return _MEMORY[key]


def truth_structure(ep: ElasticParams) -> str:
    """The truth's structural form (data/elastic.yaml modes.truth_structure)."""
    return ep.truth_structure


def trimmed_rotor(ep: ElasticParams, crack: Crack | None, n_modes: int, samples_per_rev: int = 128,
                  structural: str = 'second_order'):
    """(ElasticRotor, ElasticTrim) of a hypothesis, cached."""
    key = _key('elastic-trim', ep.as_dict(), _crack_key(crack), int(n_modes), int(samples_per_rev),
               structural)
    rotor = make_rotor(ep, crack, n_modes, structural)
    if key in _MEMORY:
        return rotor, _MEMORY[key]
    path = cache_dir() / f'elastic-trim-{key}.npz'
    if path.exists():
        data = np.load(path)
        trim = ElasticTrim(data['controls'], data['orbit'], data['mean_wrench'], float(data['residual']),
                           float(data['periodicity']), int(data['samples_per_rev']),
                           int(data['iterations']))
    else:
        guess = None
        if crack is not None:    # warm start from the undamaged rotor's trim (2 Newton steps)
            guess = trimmed_rotor(ep, None, n_modes, samples_per_rev, structural)[1]
            guess = (guess.controls, guess.orbit[0])
        with single_blas_thread():
            trim = solve_trim(rotor, samples_per_rev, guess=guess)
        tmp = path.with_suffix('.tmp.npz')
        np.savez(tmp, controls=trim.controls, orbit=trim.orbit, mean_wrench=trim.mean_wrench,
                 residual=trim.residual, periodicity=trim.periodicity,
                 samples_per_rev=trim.samples_per_rev, iterations=trim.iterations)
        tmp.replace(path)
    _MEMORY[key] = trim
    return rotor, trim


PERIODIC = ('reference', 'reduced')


def reference_output(ep: ElasticParams, crack: Crack | None, sensors, samples_per_rev: int = 128,
                     n_modes: int | None = None, structural: str | None = None) -> np.ndarray:
    """Noise-free sensor channels (N, m) along the hypothesis's own trimmed orbit, computed by
    default with the truth's model (modes.truth modes, modes.truth_structure)."""
    from ..integrate import sample_interval
    n_modes = int(n_modes or ep.truth)
    structural = structural or ep.truth_structure
    rotor, trim = trimmed_rotor(ep, crack, n_modes, samples_per_rev, structural)
    t = np.arange(samples_per_rev) * sample_interval(rotor, samples_per_rev)
    _, snap = rotor.evaluate(trim.orbit[:samples_per_rev], t, trim.controls, snapshot=True)
    return sensors.measure(snap)


def linear_model(ep: ElasticParams, crack: Crack | None, sensors, samples_per_rev: int = 128,
                 discretization: str = 'zoh', n_modes: int | None = None,
                 periodic: str = 'reference') -> LinearRotorModel:
    """The hypothesis's discrete periodic filter model.

    Deviation dynamics (phi, gamma, h, d): the linearization of the reduced rotor (n_modes per
    blade, default the filters' modes.filter) about its own trim. Known periodic output y_trim:
    periodic = 'reference' (default): the hypothesis's own trimmed hub loads computed with the
    truth's model (modes.truth modes, modes.truth_structure): the periodic response is computed
    once, offline, with the
    best model of that hypothesis, while the online filter carries only the low-order dynamics
    of the deviations; 'reduced': the reduced model's own trimmed output (its modal truncation
    then biases every hypothesis alike, by ~100 N in the 2/rev vertical force; docs/elastic.md).
    """
    if periodic not in PERIODIC:
        raise ValueError(f'periodic = {periodic!r}: one of {PERIODIC}')
    n_modes = int(n_modes or ep.filter)
    key = _key('elastic-lin', ep.as_dict(), _crack_key(crack), n_modes, int(samples_per_rev),
               sensors.names, discretization, periodic)

    def build():
        with single_blas_thread():
            rotor, trim = trimmed_rotor(ep, crack, n_modes, samples_per_rev)
            lin = linearize(rotor, trim, sensors, discretization)
            if periodic == 'reference':
                lin = dataclasses.replace(lin, y_trim=reference_output(ep, crack, sensors,
                                                                       samples_per_rev))
        return lin

    lin = cached_linear_model('elastic-lin', key, build)
    return dataclasses.replace(lin, sensor_sigma=sensors.sigma.copy())


def check_hypothesis_mesh(ep: ElasticParams, extra=()) -> dict:
    """Every crack location of the spec (filters and truths, plus `extra`) strictly inside its own
    element of the parameter file's mesh; returns {location: element}, else MeshError.
    A physical crack (crack_definition: depth) needs no such mesh: {} after the range check."""
    from .beam import Mesh
    if ep.crack_definition == 'depth':
        for x in sorted(set(ep.filter_locations) | set(ep.truth_locations) | set(float(x) for x in extra)):
            check_location(x, 'crack locations (filters and truths)')
        return {}
    mesh = Mesh.uniform(ep.root_offset, ep.radius, ep.elements)
    locations = sorted(set(ep.filter_locations) | set(ep.truth_locations) | set(float(x) for x in extra))
    return mesh.host(locations, 'crack locations (filters and truths)')


def bank_hypotheses(ep: ElasticParams):
    """The J = 5 hypotheses of the bank: undamaged, then a crack at each filter location."""
    check_hypothesis_mesh(ep)
    return [None] + [ep.default_crack(x) for x in ep.filter_locations]


def hypothesis_names(ep: ElasticParams) -> tuple:
    return tuple(crack_name(c) for c in bank_hypotheses(ep))
