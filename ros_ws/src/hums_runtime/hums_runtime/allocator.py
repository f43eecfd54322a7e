"""glibc malloc's thresholds for a process of numpy work (mallopt(3)): freed memory is kept for
the next temporaries instead of going back to the kernel after every array.

glibc serves an allocation above M_MMAP_THRESHOLD with a mapping of its own and unmaps it when
it is freed: the next array of that size is mapped again and each of its pages faults in,
zeroed by the kernel (system time). Left alone the threshold is dynamic: it rises to the size
of the largest mapped block freed (up to 32 MiB on 64-bit), so a loop's temporaries soon come
from the heap. Setting M_TRIM_THRESHOLD or M_MMAP_THRESHOLD, by mallopt or in the environment
(MALLOC_TRIM_THRESHOLD_, MALLOC_MMAP_THRESHOLD_), turns that rise off. Dask's nanny starts
its workers with MALLOC_TRIM_THRESHOLD_=65536 (its config distributed.nanny.pre-spawn-environ,
so that a worker returns memory to the kernel early): their mmap threshold stays at 128 KiB and
every numpy temporary above it is mapped, faulted and unmapped. On study case 10's workers
(docs/method.md, case 10's cost) that was a quarter of their CPU time, in the kernel.
The variables of the environment act only when a process starts (glibc reads them once), and
a Dask worker started by someone else's nanny has them already: hence mallopt, in the process,
at run time.
"""
from __future__ import annotations

import ctypes
import ctypes.util

# glibc's malloc.h
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
# the largest mmap threshold glibc takes on 64-bit (its DEFAULT_MMAP_THRESHOLD_MAX), and a
# trim threshold of twice that, as glibc's own dynamic rule pairs them
MMAP_THRESHOLD_BYTES = 32 * 2 ** 20
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Set this process's mmap and trim thresholds (above), once; a Dask worker callback.
    False where there is no glibc mallopt (nothing set)."""
    global _applied
    if _applied is None:
        _applied = False
        try:
            mallopt = ctypes.CDLL(ctypes.util.find_library('c')).mallopt
        except (OSError, AttributeError, TypeError):
            return False
        mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
        _applied = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
            bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
