"""The bank's view of one hypothesis: a discrete, N-periodic linear Gaussian model.

Per phase k = (sample index) mod N (E3, E2 of docs/method.md, with E16's known inputs):

    x_{k+1} = phi[k] x_k + c[k] + b[k] u_k + w_k        cov(w_k) = qd[k]
    z_k     = h[k] x_k + y0[k] + d[k] u_k + v_k          cov(v_k) = r[k],  cov(w_k, v_k) = s[k]

``x0``/``p0`` are the predicted state mean/covariance before the first measurement.
The last ``augmented_states`` of x are not the rotor's deviation but states augmented to it
(E18's gust shaping states); they are named so a user of the estimate can tell them apart.
``u_k`` (p,) are known inputs measured with the data (the tacho's rotor-speed deviation and
its rate, E16), named by ``inputs``; ``b`` (N, n, p) and ``d`` (N, m, p) are their input and
feed-through matrices. A model without inputs has p = 0 (``b``, ``d`` of zero width); the
gains and covariances never depend on known inputs, so the periodic Riccati solution
(``fingerprint``) does not either.
Arrays are validated once in ``__post_init__``, converted to read-only float64 copies and
symmetrised, so a model object never changes after construction. Equality and hashing are
by identity (``eq=False``); ``fingerprint`` is a content hash of the arrays that determine
the covariances (used to share the periodic Riccati solution, see riccati.py).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence

import numpy as np

from hums_mmae.core.errors import DimensionError, NotPositiveDefiniteError, ParameterError

# Relative tolerances of the validation (w.r.t. the largest magnitude of the matrix).
SYMMETRY_RTOL = 1e-9
PSD_RTOL = 1e-10


@dataclasses.dataclass(frozen=True, eq=False)
class DiscreteModel:
    name: str
    channels: tuple
    phi: np.ndarray  # (N, n, n)
    c: np.ndarray  # (N, n)
    qd: np.ndarray  # (N, n, n)
    h: np.ndarray  # (N, m, n)
    y0: np.ndarray  # (N, m)
    r: np.ndarray  # (N, m, m)
    s: np.ndarray  # (N, n, m)
    x0: np.ndarray  # (n,)
    p0: np.ndarray  # (n, n)
    inputs: tuple = ()  # names of the p known inputs u (E16)
    b: np.ndarray | None = None  # (N, n, p) known-input matrix of the state; None: p = 0
    d: np.ndarray | None = None  # (N, m, p) known-input feed-through of the output
    # names of the trailing states that are not the rotor's (the gust shaping states of E18):
    # x = [rotor deviation (n - a), augmented (a)]
    augmented_states: tuple = ()

    # ------------------------------------------------------------------ validation
    def __post_init__(self):
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a str, got {type(self.name).__name__}")
        arrays = {f: _as_float_array(f, getattr(self, f)) for f in _ARRAY_FIELDS}
        inputs = _validate_names("inputs", self.inputs)
        augmented = _validate_names("augmented_states", self.augmented_states)
        phi, h = arrays["phi"], arrays["h"]
        if phi.ndim != 3 or phi.shape[1] != phi.shape[2] or phi.shape[0] < 1 or phi.shape[1] < 1:
            raise DimensionError(f"phi must have shape (N, n, n) with N, n >= 1, got {phi.shape}")
        n_phases, n = phi.shape[:2]
        if h.ndim != 3 or h.shape[0] != n_phases or h.shape[2] != n or h.shape[1] < 1:
            raise DimensionError(
                f"h must have shape (N, m, n) = ({n_phases}, m, {n}) with m >= 1, got {h.shape}")
        m = h.shape[1]
        p = len(inputs)
        for field, rows in (("b", n), ("d", m)):
            value = getattr(self, field)
            arrays[field] = (np.zeros((n_phases, rows, 0)) if value is None and p == 0
                             else _as_float_array(field, value) if value is not None else None)
            if arrays[field] is None:
                raise DimensionError(f"{field} is missing: the model has {p} known input(s) "
                                     f"{inputs}, so {field} must have shape ({n_phases}, {rows}, {p})")
        expected = {"c": (n_phases, n), "qd": (n_phases, n, n), "y0": (n_phases, m),
                    "r": (n_phases, m, m), "s": (n_phases, n, m), "x0": (n,), "p0": (n, n),
                    "b": (n_phases, n, p), "d": (n_phases, m, p)}
        for field, shape in expected.items():
            if arrays[field].shape != shape:
                raise DimensionError(
                    f"{field} must have shape {shape} (N={n_phases}, n={n}, m={m}, p={p} "
                    f"known inputs), got {arrays[field].shape}")
        if len(augmented) >= n:
            raise DimensionError(f"augmented_states names {len(augmented)} states {augmented}, the "
                                 f"model has n={n}: at least one state must be the rotor's")
        channels = _validate_channels(self.channels, m)
        for field in ("qd", "r", "p0"):
            arrays[field] = _symmetrised(field, arrays[field])
        _check_positive_definite("r", arrays["r"])
        _check_psd("qd", arrays["qd"])
        _check_psd("p0", arrays["p0"][None])
        # The joint noise covariance [[qd, s], [s^T, r]] must be PSD: qd - s r^-1 s^T >= 0.
        schur = arrays["qd"] - arrays["s"] @ np.linalg.solve(arrays["r"], np.swapaxes(arrays["s"], 1, 2))
        _check_psd("joint noise covariance [[qd, s], [s^T, r]] (qd - s r^-1 s^T)",
                   0.5 * (schur + np.swapaxes(schur, 1, 2)), scale=arrays["qd"])
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "augmented_states", augmented)
        for field, value in arrays.items():
            value.flags.writeable = False
            object.__setattr__(self, field, value)

    # ------------------------------------------------------------------ sizes
    @property
    def n_phases(self) -> int:
        """N, the number of samples per period (revolution)."""
        return self.phi.shape[0]

    @property
    def n_states(self) -> int:
        return self.phi.shape[1]

    @property
    def n_channels(self) -> int:
        return self.h.shape[1]

    @property
    def n_inputs(self) -> int:
        """p, the number of known inputs (E16); 0 for a model without."""
        return len(self.inputs)

    @property
    def n_augmented(self) -> int:
        """The number of augmented (non-rotor) trailing states, e.g. E18's gust states."""
        return len(self.augmented_states)

    @property
    def fingerprint(self) -> str:
        """Content hash of everything the covariance recursion depends on (phi, qd, h, r, s, p0)."""
        cached = self.__dict__.get("_fingerprint")
        if cached is None:
            digest = hashlib.blake2b(digest_size=16)
            for field in ("phi", "qd", "h", "r", "s", "p0"):
                value = getattr(self, field)
                digest.update(repr(value.shape).encode())
                digest.update(np.ascontiguousarray(value).tobytes())
            cached = digest.hexdigest()
            object.__setattr__(self, "_fingerprint", cached)
        return cached

    # ------------------------------------------------------------------ derived models
    def select_channels(self, indices: Sequence) -> DiscreteModel:
        """The same model observed only on a channel subset (indices or channel names, in order)."""
        idx = []
        for item in indices:
            if isinstance(item, str):
                if item not in self.channels:
                    raise ParameterError(f"unknown channel {item!r}; channels are {self.channels}")
                idx.append(self.channels.index(item))
            else:
                i = int(item)
                if not 0 <= i < self.n_channels:
                    raise DimensionError(f"channel index {i} out of range for m={self.n_channels}")
                idx.append(i)
        if not idx or len(set(idx)) != len(idx):
            raise ParameterError(f"channel selection must be non-empty and unique, got {list(indices)}")
        idx = np.asarray(idx)
        return dataclasses.replace(
            self, channels=tuple(self.channels[i] for i in idx), h=self.h[:, idx, :],
            y0=self.y0[:, idx], r=self.r[:, idx][:, :, idx], s=self.s[:, :, idx],
            d=self.d[:, idx, :])

    def without_inputs(self) -> DiscreteModel:
        """The same model blind to its known inputs (p = 0): the filter that assumes them zero."""
        return dataclasses.replace(self, inputs=(), b=None, d=None)

    @classmethod
    def create(cls, phi, h, qd, r, *, name="model", channels=None, c=None, y0=None, s=None,
               x0=None, p0=None, n_phases=None, inputs=(), b=None, d=None) -> DiscreteModel:
        """Convenience constructor: 2-D (time-invariant) arrays are repeated over the N phases,
        omitted c, y0, s, x0 are zero, omitted p0 is the identity, channels default to z0, z1...;
        with known inputs, an omitted b or d is zero."""
        phi, h, qd, r = (np.asarray(a, dtype=float) for a in (phi, h, qd, r))
        if n_phases is None:
            n_phases = next((a.shape[0] for a in (phi, h, qd, r) if a.ndim == 3), 1)

        def per_phase(a, ndim_const):
            a = np.asarray(a, dtype=float)
            return np.broadcast_to(a, (n_phases,) + a.shape).copy() if a.ndim == ndim_const else a

        phi, h, qd, r = (per_phase(a, 2) for a in (phi, h, qd, r))
        n, m = phi.shape[-1], h.shape[-2]
        c = np.zeros((n_phases, n)) if c is None else per_phase(c, 1)
        y0 = np.zeros((n_phases, m)) if y0 is None else per_phase(y0, 1)
        s = np.zeros((n_phases, n, m)) if s is None else per_phase(s, 2)
        x0 = np.zeros(n) if x0 is None else x0
        p0 = np.eye(n) if p0 is None else p0
        channels = tuple(f"z{i}" for i in range(m)) if channels is None else channels
        p = len(inputs)
        if p:
            b = np.zeros((n_phases, n, p)) if b is None else per_phase(b, 2)
            d = np.zeros((n_phases, m, p)) if d is None else per_phase(d, 2)
        return cls(name=name, channels=channels, phi=phi, c=c, qd=qd, h=h, y0=y0, r=r, s=s,
                   x0=x0, p0=p0, inputs=tuple(inputs), b=b, d=d)


_ARRAY_FIELDS = ("phi", "c", "qd", "h", "y0", "r", "s", "x0", "p0")


def _as_float_array(field, value):
    try:
        array = np.array(value, dtype=float)  # always a private copy
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{field} is not convertible to a float array: {exc}") from None
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{field} (shape {array.shape}) contains NaN or Inf")
    return array


def _validate_names(field, names):
    if isinstance(names, str) or not all(isinstance(name, str) for name in names):
        raise ParameterError(f"{field} must be a sequence of str, got {names!r}")
    names = tuple(names)
    if len(set(names)) != len(names):
        raise ParameterError(f"{field} names must be unique, got {names}")
    return names


def _validate_channels(channels, m):
    channels = _validate_names("channels", channels)
    if len(channels) != m:
        raise DimensionError(f"channels has {len(channels)} names but h has m={m} rows")
    return channels


def _symmetrised(field, a):
    asym = np.abs(a - np.swapaxes(a, -1, -2)).max(axis=(-2, -1))
    scale = np.abs(a).max(axis=(-2, -1))
    bad = np.nonzero(np.atleast_1d(asym > SYMMETRY_RTOL * scale))[0]
    if bad.size:
        where = f" at phase {bad[0]}" if a.ndim == 3 else ""
        raise NotPositiveDefiniteError(f"{field} (shape {a.shape}) is not symmetric{where}: "
                                       f"max |{field} - {field}^T| = {np.atleast_1d(asym)[bad[0]]:.3g}")
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _check_positive_definite(field, a):
    try:  # every phase in one call; the phase by phase search only to name a failure
        np.linalg.cholesky(a)
        return
    except np.linalg.LinAlgError:
        pass
    for k in range(a.shape[0]):
        try:
            np.linalg.cholesky(a[k])
        except np.linalg.LinAlgError:
            raise NotPositiveDefiniteError(
                f"{field} (shape {a.shape}) is not positive definite at phase {k}: "
                f"eigenvalues {np.linalg.eigvalsh(a[k])}") from None


def _check_psd(field, a, scale=None):
    """a (N, n, n) symmetric is PSD to PSD_RTOL of its scale: its largest diagonal entry (or
    scale's, the matrices it is a part of), per phase. The test is a Cholesky factorisation of
    a + PSD_RTOL * scale * I, which succeeds exactly when the smallest eigenvalue is above
    -PSD_RTOL * scale (a fifth of an eigenvalue decomposition's cost: a study builds a bank per
    cell); the eigenvalues are computed only to name a failure."""
    diag = np.diagonal(a if scale is None else scale, axis1=-2, axis2=-1)
    tol = PSD_RTOL * np.maximum(np.abs(diag).max(axis=-1), 1e-300)  # (N,)
    try:
        np.linalg.cholesky(a + tol[:, None, None] * np.eye(a.shape[-1]))
        return
    except np.linalg.LinAlgError:
        pass
    eig = np.linalg.eigvalsh(a)
    bad = np.nonzero(eig[:, 0] < -tol)[0]
    k = int(bad[0]) if bad.size else int(np.argmin(eig[:, 0] / tol))
    raise NotPositiveDefiniteError(
        f"{field} (shape {a.shape}) is not positive semidefinite at phase {k}: "
        f"smallest eigenvalue {eig[k, 0]:.3g}")
