"""DiscreteModel validation, named errors and channel selection."""

import dataclasses

import numpy as np
import pytest

from hums_mmae.core.errors import (
    DimensionError,
    MMAEError,
    NotPositiveDefiniteError,
    ParameterError,
)
from hums_mmae.core.model import DiscreteModel


def _fields(model):
    return {f.name: getattr(model, f.name) for f in dataclasses.fields(model)}


def _with(model, **changes):
    fields = _fields(model)
    fields.update(changes)
    return DiscreteModel(**fields)


def test_valid_model_sizes_and_immutability(random_model, rng):
    model = random_model(rng, n_phases=5, n=3, m=2)
    assert (model.n_phases, model.n_states, model.n_channels) == (5, 3, 2)
    assert model.channels == ("z0", "z1")
    with pytest.raises(ValueError):
        model.phi[0, 0, 0] = 1.0  # arrays are read-only
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.name = "other"


def test_inputs_are_copied(random_model, rng):
    model = random_model(rng)
    phi = np.array(model.phi)
    copy = _with(model, phi=phi)
    phi[:] = 0.0
    assert np.abs(copy.phi).max() > 0


@pytest.mark.parametrize("field, value, words", [
    ("phi", np.zeros((4, 3)), ["phi", "(4, 3)"]),
    ("h", np.zeros((4, 2, 2)), ["h", "(4, 2, 2)"]),
    ("c", np.zeros((4, 2)), ["c", "(4, 3)", "(4, 2)"]),
    ("qd", np.zeros((3, 3, 3)), ["qd", "(4, 3, 3)", "(3, 3, 3)"]),
    ("y0", np.zeros(2), ["y0", "(4, 2)", "(2,)"]),
    ("r", np.zeros((4, 3, 3)), ["r", "(4, 2, 2)"]),
    ("s", np.zeros((4, 2, 3)), ["s", "(4, 3, 2)"]),
    ("x0", np.zeros(2), ["x0", "(3,)"]),
    ("p0", np.eye(2), ["p0", "(3, 3)"]),
    ("channels", ("a", "b", "c"), ["channels", "m=2"]),
])
def test_dimension_errors_name_field_and_shapes(random_model, rng, field, value, words):
    model = random_model(rng, n_phases=4, n=3, m=2)
    with pytest.raises(DimensionError) as info:
        _with(model, **{field: value})
    assert isinstance(info.value, ValueError) and isinstance(info.value, MMAEError)
    for word in words:
        assert word in str(info.value)


def test_covariance_errors(random_model, rng):
    model = random_model(rng, n_phases=4, n=3, m=2)
    r = np.array(model.r)
    r[2] = np.diag([1.0, -1.0])
    with pytest.raises(NotPositiveDefiniteError, match="r .*phase 2"):
        _with(model, r=r)
    qd = np.array(model.qd)
    qd[1] = -np.eye(3)
    with pytest.raises(NotPositiveDefiniteError, match="qd .*phase 1"):
        _with(model, qd=qd)
    p0 = np.array(model.p0)
    p0[0, 1] += 0.5
    with pytest.raises(NotPositiveDefiniteError, match="p0 .*not symmetric"):
        _with(model, p0=p0)
    # cross-covariance too large for the joint noise covariance to be PSD
    with pytest.raises(NotPositiveDefiniteError, match="joint noise"):
        _with(model, s=np.array(model.s) + 10.0)


def test_semidefinite_qd_and_p0_are_allowed(random_model, rng):
    model = random_model(rng, n_phases=4, n=3, m=2, correlated=False)
    singular = _with(model, qd=np.zeros((4, 3, 3)), p0=np.zeros((3, 3)))
    assert np.all(singular.qd == 0)


@pytest.mark.parametrize("changes, pattern", [
    ({"phi": np.full((4, 3, 3), np.nan)}, "phi .*NaN"),
    ({"name": 3}, "name"),
    ({"channels": ("a", "a")}, "unique"),
    ({"channels": "ab"}, "channels"),
])
def test_parameter_errors(random_model, rng, changes, pattern):
    model = random_model(rng, n_phases=4, n=3, m=2)
    with pytest.raises(ParameterError, match=pattern):
        _with(model, **changes)


def test_select_channels_by_index_and_name(random_model, rng):
    model = random_model(rng, n_phases=3, n=2, m=3, channels=("a", "b", "c"))
    sub = model.select_channels([2, 0])
    assert sub.channels == ("c", "a")
    np.testing.assert_array_equal(sub.h, model.h[:, [2, 0]])
    np.testing.assert_array_equal(sub.y0, model.y0[:, [2, 0]])
    np.testing.assert_array_equal(sub.r, model.r[:, [2, 0]][:, :, [2, 0]])
    np.testing.assert_array_equal(sub.s, model.s[:, :, [2, 0]])
    np.testing.assert_array_equal(sub.phi, model.phi)
    assert model.select_channels(["c", "a"]).channels == ("c", "a")
    with pytest.raises(DimensionError):
        model.select_channels([3])
    with pytest.raises(ParameterError):
        model.select_channels(["x"])
    with pytest.raises(ParameterError):
        model.select_channels([0, 0])


def test_fingerprint_depends_on_covariance_inputs_only(random_model, rng):
    model = random_model(rng)
    same = _with(model, y0=np.array(model.y0) + 1.0, name="other")
    assert same.fingerprint == model.fingerprint
    assert _with(model, r=np.array(model.r) * 2.0).fingerprint != model.fingerprint


def test_create_broadcasts_time_invariant_arrays():
    model = DiscreteModel.create(phi=[[0.5]], h=[[1.0]], qd=[[0.1]], r=[[1.0]], n_phases=7)
    assert model.phi.shape == (7, 1, 1) and model.s.shape == (7, 1, 1)
    assert model.x0.shape == (1,) and model.p0[0, 0] == 1.0
