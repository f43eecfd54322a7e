"""Harmonic amplitudes of a one-revolution signal (fault and crack signatures, model checks)."""
from __future__ import annotations

import numpy as np


def harmonic_amplitudes(signal: np.ndarray, n_harmonics: int = 4) -> np.ndarray:
    """Amplitudes of the 0..n /rev harmonics of a (N, m) one-revolution signal."""
    spectrum = np.fft.rfft(signal, axis=0) / signal.shape[0]
    amp = np.abs(spectrum[:n_harmonics + 1])
    amp[1:] *= 2.0
    return amp
