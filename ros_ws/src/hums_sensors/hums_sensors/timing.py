"""Per-sample wall-clock timing record (ROS-free), for the latency audit of the pipeline.

The truth node stamps each sample ``t0_ns + i dt`` and notes the wall time (``time.time_ns()``,
CLOCK_REALTIME, common to every process on the machine) at which the sample's last sensor
message left its publisher; the MMAE node notes when the sample was complete on its side and
when its probabilities were published. Joining the records on the stamp splits the
sample-to-probability latency into its legs (``hums bench --ros`` does it):

    truth pacing (scheduled -> published) | transport + alignment | bank + publish

The record is a bounded ring (the most recent ``capacity`` samples) so a long flight cannot
grow it without limit; it is saved as a ``.npy`` of int64 columns ``(stamp_ns, *walls)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


class SampleTimes:
    """Ring of int64 rows ``(stamp_ns, wall_1_ns, ..., wall_k_ns)``."""

    def __init__(self, columns: tuple, capacity: int = 400_000):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.columns = ("stamp_ns", *columns)
        self.buf = np.zeros((int(capacity), len(self.columns)), dtype=np.int64)
        self.n = 0

    def add(self, stamp_ns: int, *walls_ns: int) -> None:
        row = self.buf[self.n % len(self.buf)]
        row[0] = stamp_ns
        row[1:] = walls_ns
        self.n += 1

    def rows(self) -> np.ndarray:
        """The recorded rows in arrival order (the most recent ``capacity``)."""
        k = len(self.buf)
        if self.n <= k:
            return self.buf[: self.n].copy()
        i = self.n % k
        return np.concatenate([self.buf[i:], self.buf[:i]])

    def save(self, path) -> Path:
        """Atomically write the rows as .npy (column names in ``<path>.columns``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.save(f, self.rows())
        os.replace(tmp, path)
        path.with_name(path.name + ".columns").write_text(" ".join(self.columns) + "\n")
        return path


def load(path) -> dict:
    """{column name: int64 array} of a saved record."""
    path = Path(path)
    a = np.load(path)
    names = path.with_name(path.name + ".columns").read_text().split()
    if a.ndim != 2 or a.shape[1] != len(names):
        raise ValueError(f"{path}: shape {a.shape} does not match columns {names}")
    return {n: a[:, i] for i, n in enumerate(names)}
