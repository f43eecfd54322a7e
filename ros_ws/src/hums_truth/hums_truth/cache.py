"""The on-disk model cache shared by both rotors' hypotheses (rigid/, elastic/).

Trims and linear models cost seconds to build while the filters reuse them for every run, so
they are cached in memory and as .npz in HUMS_CACHE_DIR (default ~/.cache/hums) under a key
that hashes everything they depend on: the caller's parts (parameters, fault or crack, samples
per revolution, sensors, discretization, ...) and the source of every model file it names
(`source_hash`, which always adds hums_sensors/sensors.py), so a model change invalidates it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from .linearize import LinearRotorModel

_MEMORY: dict = {}


def cache_dir() -> Path:
    path = Path(os.environ.get('HUMS_CACHE_DIR', Path.home() / '.cache' / 'hums'))
    path.mkdir(parents=True, exist_ok=True)
    return path


def source_hash(sources) -> str:
    """Hash of the model source files `sources` (paths, in order) and hums_sensors/sensors.py."""
    digest = hashlib.sha256()
    for path in sources:
        digest.update(Path(path).read_bytes())
    sensors = Path(__import__('hums_sensors.sensors', fromlist=['x']).__file__)
    digest.update(sensors.read_bytes())
    return digest.hexdigest()[:12]


def cache_key(source_digest: str, *parts) -> str:
    """Cache key of a model: its sources' hash (`source_hash`) and the JSON-able parts."""
    text = json.dumps([source_digest, *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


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
