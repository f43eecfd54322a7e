"""Hypotheses of the articulated-rotor bank: build, trim and linearize once, cache on disk.

A hypothesis is the rotor parameters plus at most one fault. Trimming (Newton shooting) and
linearizing cost seconds, while the filters reuse the result for every run, so each
(parameters, fault, samples/rev) trim and each (..., sensors, discretization) linear model is
cached in memory and in HUMS_CACHE_DIR (default ~/.cache/hums; hums_truth/cache.py) as .npz
keyed by a hash of everything it depends on, including the source of every model file they are
computed from (`_SOURCES`: this subpackage's rotor, numba backend, kinematics, trim and faults,
the shared aero.py, integrate.py, linearize.py and params.py).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..cache import cache_dir, cache_key, cached_linear_model, source_hash
from ..linearize import LinearRotorModel, inflow_inputs, linearize, rotor_speed_inputs
from ..orbit_deviation import OrbitDeviationMaps, cached_maps, maps_source_hash
from ..params import RotorParams
from . import deviation
from .faults import FAULT_NAMES, Fault
from .rotor import LAG_MOMENT_INPUTS, ArticulatedRotor, lag_euler_inertia
from .trim import Trim, solve_trim

_MEMORY: dict = {}
_HERE = Path(__file__).parent
_SOURCES = [_HERE / f for f in ('rotor.py', 'fast_eom.py', 'kinematics.py', 'trim.py', 'faults.py')] + \
    [_HERE.parent / f for f in ('aero.py', 'integrate.py', 'linearize.py', 'params.py')]


def _source_hash() -> str:
    return source_hash(_SOURCES)


def _key(*parts) -> str:
    return cache_key(_source_hash(), *parts)


def _params_dict(params: RotorParams) -> dict:
    return dataclasses.asdict(params)


def make_rotor(params: RotorParams, fault: Fault | None) -> ArticulatedRotor:
    return ArticulatedRotor(params, fault)


def trimmed_rotor(params: RotorParams, fault: Fault | None, samples_per_rev: int):
    """(rotor with its trim loads set, Trim), cached."""
    fault_key = None if fault is None else dataclasses.asdict(fault)
    key = _key('trim', _params_dict(params), fault_key, samples_per_rev)
    rotor = make_rotor(params, fault)
    if key in _MEMORY:
        trim = _MEMORY[key]
    else:
        path = cache_dir() / f'trim-{key}.npz'
        if path.exists():
            data = np.load(path)
            trim = Trim(data['controls'], data['orbit'], data['mean_wrench'], float(data['residual']),
                        float(data['periodicity']), int(data['samples_per_rev']), data['trim_load'])
        else:
            trim = solve_trim(rotor, samples_per_rev)
            tmp = path.with_suffix('.tmp.npz')
            np.savez(tmp, controls=trim.controls, orbit=trim.orbit, mean_wrench=trim.mean_wrench,
                     residual=trim.residual, periodicity=trim.periodicity,
                     samples_per_rev=trim.samples_per_rev, trim_load=trim.trim_load)
            tmp.replace(path)
        _MEMORY[key] = trim
    rotor.trim_load = trim.trim_load.copy()
    return rotor, trim


def deviation_maps(params: RotorParams, fault: Fault | None, samples_per_rev: int) -> OrbitDeviationMaps:
    """The maps of the truth's deviation step about the hypothesis's trim (deviation.py), cached
    as <HUMS_CACHE_DIR>/deviation-<key>.npz, keyed by the trim's key and the step's sources."""
    fault_key = None if fault is None else dataclasses.asdict(fault)
    key = _key('deviation', _params_dict(params), fault_key, samples_per_rev,
               maps_source_hash(deviation.__file__))
    return cached_maps('deviation', key,
                       lambda: deviation.deviation_maps_of(*trimmed_rotor(params, fault,
                                                                          samples_per_rev)))


def linear_model(params: RotorParams, fault: Fault | None, sensors, samples_per_rev: int,
                 discretization: str = 'zoh') -> LinearRotorModel:
    """The hypothesis's discrete periodic model for a sensor set (noise-independent), cached."""
    fault_key = None if fault is None else dataclasses.asdict(fault)
    key = _key('lin', _params_dict(params), fault_key, samples_per_rev, sensors.names, discretization)

    def build():
        rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
        return linearize(rotor, trim, sensors, discretization)

    lin = cached_linear_model('lin', key, build)
    # the noise level of a sensor set is not part of the cache key: apply the caller's
    return dataclasses.replace(lin, sensor_sigma=sensors.sigma.copy())


def _cached_input_matrices(tag: str, key: str, build):
    """(b, d) input matrices of a hypothesis, from memory, the disk cache (<tag>-<key>.npz,
    written atomically) or build()."""
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / f'{tag}-{key}.npz'
    if path.exists():
        data = np.load(path, allow_pickle=False)
        out = (data['b'], data['d'])
    else:
        out = build()
        tmp = path.with_suffix('.tmp.npz')
        np.savez(tmp, b=out[0], d=out[1])
        tmp.replace(path)
    _MEMORY[key] = out
    return out


def rotor_speed_input_matrices(params: RotorParams, fault: Fault | None, sensors,
                               samples_per_rev: int, discretization: str = 'zoh'):
    """(b (N, n, 2), d (N, m, 2)) of the hypothesis's rotor-speed inputs (E16,
    linearize.rotor_speed_inputs), cached like its linear model."""
    fault_key = None if fault is None else dataclasses.asdict(fault)
    key = _key('speed', _params_dict(params), fault_key, samples_per_rev, sensors.names,
               discretization)

    def build():
        rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
        lin = linear_model(params, fault, sensors, samples_per_rev, discretization)
        euler = np.zeros(len(rotor.noise_sigma))
        euler[list(LAG_MOMENT_INPUTS)] = lag_euler_inertia(params, rotor.blade['mass_per_length'])
        return rotor_speed_inputs(rotor, trim, sensors, lin, euler)

    return _cached_input_matrices('speed', key, build)


def inflow_input_matrices(params: RotorParams, fault: Fault | None, sensors,
                          samples_per_rev: int):
    """(b (N, n, 2), d (N, m, 2)) of the hypothesis's gust inflow inputs (E17,
    linearize.inflow_inputs), cached like its linear model."""
    fault_key = None if fault is None else dataclasses.asdict(fault)
    key = _key('inflow', _params_dict(params), fault_key, samples_per_rev, sensors.names)

    def build():
        rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
        return inflow_inputs(rotor, trim, sensors)

    return _cached_input_matrices('inflow', key, build)


def bank_hypotheses(level: int | None = 3, severities: dict | None = None):
    """The J = 5 hypotheses: baseline + the four faults at bank damage level k (or severities)."""
    out = [None]
    for name in FAULT_NAMES:
        if severities is not None:
            out.append(Fault(name, severity=severities[name]))
        else:
            out.append(Fault(name, level=level))
    return out


def hypothesis_name(fault: Fault | None) -> str:
    return 'baseline' if fault is None else fault.name
