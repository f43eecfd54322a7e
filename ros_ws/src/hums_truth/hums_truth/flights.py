"""Truth flights shared between sensor sets: the noise-free channels of every sensor group, cached.

A truth flight (the integration of the rotor and its effects) does not depend on the sensors:
they only read its snapshot. Study cells that differ only in the sensors or in the filters fly
the same runs (common random numbers, hums_mmae.study.cells), so the first of them integrates
once and measures every sensor group (ALL_GROUPS), and the others take their channels from a
FlightCache. What stays per sensor set is drawn as before: the sensor noise and, with the
`sensors` effect, the installed sensors' errors. A record from the cache is therefore bit for
bit the uncached call's (tests/truth/test_flight_cache.py): the channels of a group are the same
functions of the same snapshot whichever other groups are measured beside it.
"""
from __future__ import annotations

import collections
import hashlib
import json

import numpy as np

from hums_sensors import SENSOR_NAMES, SensorSet

ALL_GROUPS = SensorSet.from_names(list(SENSOR_NAMES))


def channel_index(sensors) -> np.ndarray:
    """Positions of `sensors`' channels among ALL_GROUPS' channels."""
    where = {name: i for i, name in enumerate(ALL_GROUPS.channels)}
    return np.array([where[name] for name in sensors.channels], dtype=int)


class FlightCache:
    """Least-recently-used store of flights (noise-free channels of ALL_GROUPS and sample times),
    bounded in bytes; one per study task (a group of cells on one truth), not process-wide."""

    def __init__(self, max_bytes: int = 512 * 2 ** 20):
        if not (isinstance(max_bytes, int) and max_bytes >= 0):
            raise ValueError(f'max_bytes = {max_bytes!r}: must be a non-negative integer')
        self.max_bytes = max_bytes
        self._items: collections.OrderedDict = collections.OrderedDict()
        self.bytes = 0
        self.hits = 0
        self.misses = 0

    @staticmethod
    def key(*parts) -> str:
        """A key from JSON-able parts (the inputs the flight depends on)."""
        text = json.dumps(parts, sort_keys=True, default=_jsonable)
        return hashlib.sha256(text.encode()).hexdigest()

    def get(self, key: str):
        item = self._items.get(key)
        if item is None:
            self.misses += 1
            return None
        self._items.move_to_end(key)
        self.hits += 1
        return item

    def put(self, key: str, clean_all: np.ndarray, t_run: np.ndarray) -> None:
        size = clean_all.nbytes + t_run.nbytes
        if size > self.max_bytes:
            return
        if key in self._items:
            old = self._items.pop(key)
            self.bytes -= old[0].nbytes + old[1].nbytes
        while self._items and self.bytes + size > self.max_bytes:
            _, old = self._items.popitem(last=False)
            self.bytes -= old[0].nbytes + old[1].nbytes
        clean_all.setflags(write=False)
        t_run.setflags(write=False)
        self._items[key] = (clean_all, t_run)
        self.bytes += size

    def __len__(self) -> int:
        return len(self._items)


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f'cannot key a flight on {type(value).__name__}')
