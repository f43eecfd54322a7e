"""Shared helpers of the core tests: random stable periodic models and data simulated from them."""

import numpy as np
import pytest

from hums_mmae.core import riccati
from hums_mmae.core.model import DiscreteModel


def random_model(rng, n_phases=4, n=3, m=2, name="model", correlated=True, stability=0.9,
                 noise_scale=1.0, r_scale=1.0, channels=None):
    """A random N-periodic model with stable phase maps (spectral norm <= stability)."""
    phi = np.empty((n_phases, n, n))
    for k in range(n_phases):
        q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        phi[k] = q * rng.uniform(0.3, stability, n)
    g = rng.standard_normal((n_phases, n + m, n + m)) * 0.3
    joint = g @ np.swapaxes(g, 1, 2)
    qd = noise_scale * (joint[:, :n, :n] + 0.05 * np.eye(n))
    s = noise_scale * joint[:, :n, n:] if correlated else np.zeros((n_phases, n, m))
    r = noise_scale * joint[:, n:, n:] + r_scale * 0.1 * np.eye(m)
    return DiscreteModel.create(
        phi=phi, h=rng.standard_normal((n_phases, m, n)), qd=qd, r=r, s=s,
        c=0.1 * rng.standard_normal((n_phases, n)), y0=rng.standard_normal((n_phases, m)),
        x0=0.1 * rng.standard_normal(n), p0=np.eye(n) * 0.5, name=name, channels=channels)


def offset_models(offsets, r=1.0, n_phases=16, phi=0.5, qd=0.01):
    """Scalar-state models that differ only in their periodic output y0 (the fault signature):
    one per offset d, y0 = d (cos, sin) of the phase on two channels."""
    phase = np.arange(n_phases) * 2 * np.pi / n_phases
    return [DiscreteModel.create(
        phi=[[phi]], h=[[1.0], [0.5]], qd=[[qd]], r=r * np.eye(2), n_phases=n_phases,
        y0=np.stack([d * np.cos(phase), d * np.sin(phase)], axis=1), name=f"y0_{d:g}",
        channels=("a", "b")) for d in offsets]


def psd_sqrt(cov):
    """S with S S^T = cov for a symmetric PSD cov (eigen-decomposition, no jitter)."""
    eig, vec = np.linalg.eigh(cov)
    return vec * np.sqrt(np.clip(eig, 0.0, None))


def simulate(model, n_runs, n_samples, rng, phase0=0):
    """Data from the model itself (x0 ~ N(x0, p0)), correlated w/v drawn jointly."""
    n, m = model.n_states, model.n_channels
    x = model.x0 + rng.standard_normal((n_runs, n)) @ psd_sqrt(model.p0).T
    z = np.empty((n_runs, n_samples, m))
    for i in range(n_samples):
        k = (phase0 + i) % model.n_phases
        joint = np.block([[model.qd[k], model.s[k]], [model.s[k].T, model.r[k]]])
        wv = rng.standard_normal((n_runs, n + m)) @ psd_sqrt(joint).T
        z[:, i] = x @ model.h[k].T + model.y0[k] + wv[:, n:]
        x = x @ model.phi[k].T + model.c[k] + wv[:, :n]
    return z


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def _fresh_riccati_cache():
    riccati.clear_cache()
    yield


@pytest.fixture(name="random_model")
def _random_model_fixture():
    return random_model


@pytest.fixture(name="simulate")
def _simulate_fixture():
    return simulate


@pytest.fixture(name="offset_models")
def _offset_models_fixture():
    return offset_models
