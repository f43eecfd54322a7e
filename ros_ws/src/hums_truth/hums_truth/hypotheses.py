"""Hypotheses of the articulated-rotor bank: build, trim and linearize once, cache on disk.

A hypothesis is the rotor parameters plus at most one fault. Trimming (Newton shooting) and
linearizing cost seconds, while the filters reuse the result for every run, so each
(parameters, fault, samples/rev) trim and each (..., sensors, discretization) linear model is
cached in memory and in HUMS_CACHE_DIR (default ~/.cache/hums) as .npz keyed by a hash of
everything it depends on, including this package's model source files.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from .articulated import ArticulatedRotor
from .faults import FAULT_NAMES, Fault
from .linearize import LinearRotorModel, linearize
from .params import RotorParams
from .trim import Trim, solve_trim

_MEMORY: dict = {}
_SOURCES = ('articulated.py', 'fast_eom.py', 'aero.py', 'kinematics.py', 'trim.py', 'integrate.py',
            'linearize.py', 'faults.py')


def cache_dir() -> Path:
    path = Path(os.environ.get('HUMS_CACHE_DIR', Path.home() / '.cache' / 'hums'))
    path.mkdir(parents=True, exist_ok=True)
    return path


def _source_hash() -> str:
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for name in _SOURCES:
        digest.update((here / name).read_bytes())
    sensors = Path(__import__('hums_sensors.sensors', fromlist=['x']).__file__)
    digest.update(sensors.read_bytes())
    return digest.hexdigest()[:12]


def _key(*parts) -> str:
    text = json.dumps([_source_hash(), *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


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


def cached_linear_model(prefix: str, key: str, build) -> LinearRotorModel:
    """A LinearRotorModel from memory, else from <cache>/<prefix>-<key>.npz, else build() and
    store it (atomically); shared by the articulated and the elastic rotor."""
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / f'{prefix}-{key}.npz'
    fields = [f.name for f in dataclasses.fields(LinearRotorModel)]
    scalars = ('name', 'channels', 'dt', 'discretization')
    if path.exists():
        data = np.load(path, allow_pickle=False)
        lin = LinearRotorModel(name=str(data['name']), channels=tuple(data['channels'].tolist()),
                               dt=float(data['dt']), discretization=str(data['discretization']),
                               **{k: data[k] for k in fields if k not in scalars})
    else:
        lin = build()
        tmp = path.with_suffix('.tmp.npz')
        np.savez(tmp, **{k: (np.array(getattr(lin, k)) if k != 'channels'
                             else np.array(lin.channels)) for k in fields})
        tmp.replace(path)
    _MEMORY[key] = lin
    return lin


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
