"""Single-threaded BLAS for the elastic model's many small matrix products.

The rotor equations are thousands of products of (runs x n) by (n x q) matrices with n ~ 10-20:
OpenBLAS's threads cost more than they save there, and on a loaded machine they make a call
ten to fifty times slower. `single_blas_thread()` sets numpy's bundled OpenBLAS to one thread
for a block and restores the previous count; without that library it does nothing.
"""
from __future__ import annotations

import contextlib
import ctypes
import glob
import os

import numpy as np

_LIB = None
_FUNCS = None


def _functions():
    global _LIB, _FUNCS
    if _FUNCS is None:
        _FUNCS = ()
        try:
            pattern = os.path.join(os.path.dirname(np.__file__) + '.libs', '*openblas*')
            for path in glob.glob(pattern):
                lib = ctypes.CDLL(path)
                for setter, getter in (('scipy_openblas_set_num_threads64_', 'scipy_openblas_get_num_threads64_'),
                                       ('openblas_set_num_threads64_', 'openblas_get_num_threads64_'),
                                       ('openblas_set_num_threads', 'openblas_get_num_threads')):
                    if hasattr(lib, setter) and hasattr(lib, getter):
                        _LIB = lib
                        _FUNCS = (getattr(lib, setter), getattr(lib, getter))
                        break
                if _FUNCS:
                    break
        except OSError:   # pragma: no cover - unusual numpy build
            _FUNCS = ()
    return _FUNCS


@contextlib.contextmanager
def single_blas_thread():
    funcs = _functions()
    if not funcs:
        yield
        return
    setter, getter = funcs
    previous = int(getter())
    setter(ctypes.c_int(1))
    try:
        yield
    finally:
        setter(ctypes.c_int(previous))
