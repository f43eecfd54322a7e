"""The MMAE filter bank: J Kalman filters (one per hypothesis) and their probabilities
(E6-E9), vectorised over independent runs.

gains="periodic": every run uses the cached periodic steady state (riccati.py) of each model,
so a step is a few batched matmuls over (J, runs). A run leaves the cache when one of its
channels is missing (or its measurement is rejected); it then carries its own covariance,
propagated by the exact time-varying recursion for its reduced channel set, and rejoins the
cache once every hypothesis's covariance is back within ``rejoin_rtol`` of the cached one.
gains="riccati": every run always uses the time-varying recursion (the reference path).

Fast path (periodic gains): while every run is on the cache, a stretch of samples complete in
every run is filtered as one block: per phase a precomputed matrix maps [x^-, z - y0, 1] to
[w, x^- next] (whitened residual L^-1 (z - y0 - h x) and closed-loop prediction
(phi - K h) x + K (z - y0) + c), one matmul per sample over all hypotheses and runs into a
preallocated block; log-likelihoods for the whole block at once; then the E9 + floor
recursion over the block's samples, every run, in one compiled call (core/posterior.py). A block
stops before the first sample the general path would reject (non-finite likelihood, gate), and
samples with a missing channel, or while some run is off the cache, go sample by sample through
the general path, unchanged. Both give the same results to rounding (tests/core/
test_core_fast_path.py); ``step`` of several runs is the block path on one sample (``run``
bit for bit); ``step`` of one run (the live node's) is one compiled call, core/live_step.py
(``run`` to rounding, tests/core/test_core_live_step.py).

Hypotheses may have different state dimensions: states are zero-padded to the largest n;
padded states have zero dynamics, noise and covariance and do not influence anything.

Known inputs (E16): models with inputs u (the tacho-measured rotor-speed deviation and its
rate) take them with the data, ``run(z, u=...)`` / ``step(z_k, u=u_k)``; every hypothesis
adds its own b u to its state prediction and d u to its predicted output. The gains do not
depend on u, so the fast path's per-phase map simply gains p columns: it maps
[x^-, z - y0, u, 1] to [w, x^- next]. A non-finite input (the tacho lost) is taken as zero,
the design speed, and flagged in ``BankHistory.input_missing``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import special

from hums_mmae.core import live_step, posterior, riccati
from hums_mmae.core import switching as switching_module
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.model import DiscreteModel

LOG_2PI = float(np.log(2.0 * np.pi))



def chi2_tail(x, dof):
    """P(chi2 with ``dof`` degrees of freedom > x) of the innovation gate: the function
    scipy.stats.chi2.sf evaluates (special.chdtrc), without importing scipy.stats, which is
    ~1 s of every node's start-up; a quadratic form rounded below 0 is 0."""
    return special.chdtrc(dof, np.maximum(x, 0.0))


REJECT_NONFINITE = 1  # the likelihood of some hypothesis would be NaN/Inf
REJECT_GATE = 2  # every hypothesis finds the sample implausible (optional chi-square gate)
REJECT_REASONS = {REJECT_NONFINITE: "nonfinite_likelihood", REJECT_GATE: "outlier_gate"}

# Fast path (complete samples, every run on the periodic cache): scratch memory per chunk of
# samples.
_FAST_CHUNK_BYTES = 4 << 20


@dataclasses.dataclass
class StepResult:
    phase: int
    log_prob: np.ndarray  # (runs, J) posterior log-probabilities (E9, floored)
    prob: np.ndarray  # (runs, J)
    log_lik: np.ndarray  # (runs, J) log f_j used (E8); 0 for predict-only samples
    norm_residual: np.ndarray  # (runs, J, m) whitened residual L^-1 r (0 on missing channels)
    rejected: np.ndarray  # (runs,) uint8 reason code, 0 = accepted
    missing: np.ndarray  # (runs, m) bool, channels left out of this update
    # (runs, J) |w|^2 = r^T A^-1 r over the channels used (E8's quadratic form), when the
    # step computed it anyway (the single-run fast step); None: sum norm_residual**2
    residual_norm_sq: np.ndarray | None = None
    # (runs,) bool: the sample's known input (E16) was not finite and was taken as zero; None
    # for a bank without inputs
    input_missing: np.ndarray | None = None


@dataclasses.dataclass
class BankHistory:
    names: tuple
    phase: np.ndarray  # (samples,)
    log_prob: np.ndarray  # (runs, samples, J)
    prob: np.ndarray  # (runs, samples, J)
    log_lik: np.ndarray  # (runs, samples, J)
    norm_residual: np.ndarray | None  # (runs, samples, J, m), None if not stored
    rejected: np.ndarray  # (runs, samples) uint8 reason code
    missing: np.ndarray  # (runs, samples, m) bool
    # (runs, samples) bool: a known input (E16) was not finite and was taken as zero; None
    # for a bank without inputs
    input_missing: np.ndarray | None = None

    @property
    def rejected_counts(self) -> dict:
        """reason name -> (runs,) number of rejected samples."""
        return {name: (self.rejected == code).sum(axis=1) for code, name in REJECT_REASONS.items()}


def apply_floor(log_p: np.ndarray, p_min: float) -> np.ndarray:
    """Lower bound p_min on normalised probabilities (last axis), renormalised (see docs/mmae.md).

    Result: p'_j = max(p_min, lam * p_j), with the single lam > 0 making sum_j p'_j = 1; i.e.
    the hypotheses below the floor are set to p_min and the others share the remaining mass
    1 - (#floored) p_min in their previous proportions. Requires 0 <= p_min < 1/J; p_min = 0
    returns the input unchanged (the plain recursion, exactly).
    """
    if p_min == 0.0:
        return log_p
    n_hyp = log_p.shape[-1]
    ordered = -np.sort(-log_p, axis=-1)  # descending
    top_mass = np.logaddexp.accumulate(ordered, axis=-1)  # log sum of the t largest
    kept = np.arange(1, n_hyp + 1)
    log_lam = np.log1p(-(n_hyp - kept) * p_min) - top_mass
    log_floor = np.log(p_min)
    consistent = log_lam + ordered >= log_floor  # t = 1 always holds since p_min < 1/J
    last = n_hyp - 1 - np.argmax(consistent[..., ::-1], axis=-1)  # largest consistent t - 1
    lam = np.take_along_axis(log_lam, last[..., None], axis=-1)
    return np.maximum(log_floor, log_p + lam)


def normalise(log_p: np.ndarray) -> np.ndarray:
    """log_p - logsumexp(log_p) over the last axis (E9 denominator)."""
    top = log_p.max(axis=-1, keepdims=True)
    return log_p - (top + np.log(np.exp(log_p - top).sum(axis=-1, keepdims=True)))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class FilterBank:
    """Bank of J one-step-predictor Kalman filters and their hypothesis probabilities."""

    def fingerprint(self) -> str:
        """A short hash of everything that decides the bank's probabilities: every model's
        arrays (E2, E3), names, channels, p_min (E9), gains, start, gate and prior. Recorded in
        /hums/mmae/config, so `hums analyze` can name the bank that recorded a bag."""
        import hashlib

        h = hashlib.sha256()
        for m in self.models:
            h.update(repr((m.name, tuple(m.channels))).encode())
            if m.n_inputs:   # a bank without inputs keeps the fingerprint it always had
                h.update(repr(tuple(m.inputs)).encode())
            arrays = (m.phi, m.c, m.qd, m.h, m.y0, m.r, m.s, m.x0, m.p0)
            for a in arrays + ((m.b, m.d) if m.n_inputs else ()):
                a = np.ascontiguousarray(a, dtype=np.float64)
                h.update(repr(a.shape).encode())
                h.update(a.tobytes())
        h.update(repr((self.p_min, self.gains, self.start, self.gate,
                       None if self.log_prior is None else np.asarray(self.log_prior).tolist())
                      ).encode())
        if self.switching is not None:  # a bank without one keeps the fingerprint it had
            h.update(repr(sorted(self.switching.as_dict().items())).encode())
        return h.hexdigest()[:16]

    def __init__(self, models, p_min=5e-4, gains="periodic", log_prior=None, *, start=None,
                 gate=None, rejoin_rtol=1e-9, riccati_rtol=riccati.RICCATI_RTOL,
                 max_periods=riccati.MAX_PERIODS, switching=None):
        self.models = tuple(models)
        if not self.models or not all(isinstance(m, DiscreteModel) for m in self.models):
            raise ParameterError("models must be a non-empty sequence of DiscreteModel")
        first = self.models[0]
        for model in self.models[1:]:
            if model.channels != first.channels:
                raise DimensionError(f"models must observe the same channels: {first.name!r} has "
                                     f"{first.channels}, {model.name!r} has {model.channels}")
            if model.inputs != first.inputs:
                raise DimensionError(f"models must take the same known inputs: {first.name!r} "
                                     f"has {first.inputs}, {model.name!r} has {model.inputs}")
        n_hyp = len(self.models)
        self.p_min = float(p_min)
        if not 0.0 <= self.p_min < 1.0 / n_hyp:
            raise ParameterError(f"p_min must be in [0, 1/J) = [0, {1.0 / n_hyp:.6g}), got {p_min}")
        if gains not in ("periodic", "riccati"):
            raise ParameterError(f"gains must be 'periodic' or 'riccati', got {gains!r}")
        self.gains = gains
        self.start = start or ("steady" if gains == "periodic" else "p0")
        if self.start not in ("steady", "p0"):
            raise ParameterError(f"start must be 'steady' or 'p0', got {start!r}")
        if gate is not None and not 0.0 < gate < 1.0:
            raise ParameterError(f"gate (chi-square tail probability) must be in (0, 1), got {gate}")
        self.gate = gate
        if not rejoin_rtol > 0:
            raise ParameterError(f"rejoin_rtol must be > 0, got {rejoin_rtol}")
        self.rejoin_rtol = float(rejoin_rtol)
        self.log_prior = self._validated_prior(log_prior, n_hyp)
        # the transition model between hypotheses (E27, core/switching.py); None: none
        if switching is not None and not isinstance(switching, switching_module.Switching):
            raise ParameterError(f"switching must be a core.switching.Switching or None, got "
                                 f"{type(switching).__name__}")
        self.switching = switching
        if switching is not None:
            self._log_t = switching.log_matrix(n_hyp, first.n_phases)
            self._mix_at = switching.mixes_at(first.n_phases)
        self._m = len(first.channels)
        self._p = first.n_inputs
        self._single_x = None  # the state a single-run fast step left (see _fast_step_single)
        arr = riccati.pad_stack(self.models)  # also checks equal N and m
        phase_major = {key: np.ascontiguousarray(np.moveaxis(arr[key], 1, 0))
                       for key in ("phi", "qd", "h", "s", "c", "r", "y0")}
        self._phi, self._qd, self._h = phase_major["phi"], phase_major["qd"], phase_major["h"]
        self._s, self._c, self._r, self._y0 = (phase_major[k] for k in ("s", "c", "r", "y0"))
        self._phi_t, self._h_t = np.swapaxes(self._phi, -1, -2), np.swapaxes(self._h, -1, -2)
        # known inputs (E16), phase major and transposed: (N, J, p, n) and (N, J, p, m)
        n_max = self._phi.shape[-1]
        b = np.zeros((self.n_phases, n_hyp, n_max, self._p))
        for j, model in enumerate(self.models):
            b[:, j, :model.n_states] = model.b
        self._b_t = np.ascontiguousarray(np.swapaxes(b, -1, -2))
        self._d_t = np.ascontiguousarray(np.swapaxes(
            np.stack([model.d for model in self.models], axis=1), -1, -2))
        self._x0, self._p0 = arr["x0"], arr["p0"]
        self.solutions = None
        if gains == "periodic" or self.start == "steady":
            self.solutions = riccati.periodic_solutions(self.models, riccati_rtol, max_periods)
            self._stack_solutions()
        self.reset(1)

    # ------------------------------------------------------------------ properties
    @property
    def names(self) -> tuple:
        return tuple(m.name for m in self.models)

    @property
    def n_hypotheses(self) -> int:
        return len(self.models)

    @property
    def n_phases(self) -> int:
        return self.models[0].n_phases

    @property
    def channels(self) -> tuple:
        return self.models[0].channels

    @property
    def inputs(self) -> tuple:
        """Names of the known inputs every model takes (E16); () for none."""
        return self.models[0].inputs

    @property
    def phase(self) -> int:
        """Phase expected by the next ``step``."""
        return self._phase

    @property
    def off_cache(self) -> np.ndarray:
        """(runs,) bool: runs currently on their own time-varying covariance."""
        return self._off.copy()

    @property
    def log_prob(self) -> np.ndarray:
        return self._log_p.copy()

    def covariances(self) -> np.ndarray:
        """(J, runs, n_max, n_max) predicted covariance of every run for the next step."""
        shape = self._x.shape + self._x.shape[-1:]
        if self._p_run is None:
            return np.broadcast_to(self._p_ss[self._phase][:, None], shape).copy()
        p = self._p_run.copy()
        if self.solutions is not None:
            p[:, ~self._off] = self._p_ss[self._phase][:, None]
        return p

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _validated_prior(log_prior, n_hyp):
        if log_prior is None:
            return np.full(n_hyp, -np.log(n_hyp))
        log_prior = np.asarray(log_prior, dtype=float)
        if log_prior.shape != (n_hyp,):
            raise DimensionError(f"log_prior must have shape ({n_hyp},), got {log_prior.shape}")
        if np.isnan(log_prior).any() or np.isposinf(log_prior).any() or np.isneginf(log_prior).all():
            raise ParameterError(f"log_prior must be finite or -inf, not all -inf: {log_prior}")
        return normalise(log_prior)

    def _stack_solutions(self):
        n_phases, n_hyp = self.n_phases, self.n_hypotheses
        n, m = self._phi.shape[-1], self._h.shape[-2]
        self._p_ss = np.zeros((n_phases, n_hyp, n, n))
        gain = np.zeros((n_phases, n_hyp, n, m))
        for j, sol in enumerate(self.solutions):
            k = sol.p_pred.shape[-1]
            self._p_ss[:, j, :k, :k] = sol.p_pred
            gain[:, j, :k, :] = sol.gain
        self._gain_t = np.ascontiguousarray(np.swapaxes(gain, -1, -2))
        self._l_inv_t = np.ascontiguousarray(
            np.swapaxes(np.stack([s.a_chol_inv for s in self.solutions], axis=1), -1, -2))
        self._logdet = np.stack([s.logdet_a for s in self.solutions], axis=1)  # (N, J)
        self._p_ss_scale = np.abs(self._p_ss).max(axis=(-2, -1))  # (N, J)
        # Fast path, per phase: one matrix maps the column [x^-, z - y0, u, 1] of a complete
        # sample to [w, x^- of the next sample], w = L^-1 (z - y0 - d u - h x) (E6, whitened)
        # and x_next = phi x + c + b u + K (z - y0 - d u - h x)
        #            = (phi - K h) x + K (z - y0) + (b - K d) u + c      (E16's inputs u)
        l_inv = np.swapaxes(self._l_inv_t, -1, -2)  # (N, J, m, m)
        p = self._p
        d_in, b_in = np.swapaxes(self._d_t, -1, -2), np.swapaxes(self._b_t, -1, -2)
        fast = np.zeros((n_phases, n_hyp, m + n, n + m + p + 1))
        fast[:, :, :m, :n] = -(l_inv @ self._h)
        fast[:, :, :m, n:n + m] = l_inv
        fast[:, :, :m, n + m:n + m + p] = -(l_inv @ d_in)
        fast[:, :, m:, :n] = self._phi - gain @ self._h  # closed loop
        fast[:, :, m:, n:n + m] = gain
        fast[:, :, m:, n + m:n + m + p] = b_in - gain @ d_in
        fast[:, :, m:, n + m + p] = self._c
        self._fast_maps = list(fast)  # N x (J, m + n, n + m + p + 1), C-contiguous
        self._ll_const = m * LOG_2PI + self._logdet  # (N, J): log-likelihood = -(const + |w|^2)/2
        self._log_floor = float(np.log(self.p_min)) if self.p_min > 0 else -np.inf
        self._kept_mass_vec = posterior.kept_masses(n_hyp, self.p_min)  # posterior.py
        # the single-run fast step's constants (read-only: StepResults share them)
        self._live_maps = None  # built by prepare_live
        self._single_accepted = _read_only(np.zeros(1, dtype=np.uint8))
        self._single_missing = _read_only(np.zeros((1, m), dtype=bool))

    def reset(self, n_runs: int, phase: int = 0, x0=None) -> None:
        """Start n_runs independent runs at the given phase (prior probabilities, x0). x0
        (runs, J, n_max): each run's predicted state of every hypothesis before its first
        sample instead of the models' x0 (the warm start, E30: core/warm_start.py); the
        covariances start as without it."""
        n_runs, phase = int(n_runs), int(phase)
        if n_runs < 1:
            raise ParameterError(f"n_runs must be >= 1, got {n_runs}")
        if not 0 <= phase < self.n_phases:
            raise ParameterError(f"phase must be in [0, {self.n_phases}), got {phase}")
        self._phase = phase
        self._x = np.repeat(self._x0[:, None, :], n_runs, axis=1)  # (J, runs, n)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (n_runs,) + self._x.shape[::2]:
                raise DimensionError(f"x0 must have shape (runs, J, n) = "
                                     f"{(n_runs,) + self._x.shape[::2]}, got {x0.shape}")
            if not np.isfinite(x0).all():
                raise ParameterError("x0 has values that are not finite")
            self._x = np.ascontiguousarray(np.swapaxes(x0, 0, 1))
        self._log_p = np.repeat(apply_floor(self.log_prior, self.p_min)[None], n_runs, axis=0)
        off_from_start = self.gains == "riccati" or self.start == "p0"
        self._off = np.full(n_runs, off_from_start)
        self._p_run = None
        if off_from_start:
            start = self._p_ss[phase] if self.start == "steady" else self._p0
            self._p_run = np.repeat(start[:, None], n_runs, axis=1)

    # ------------------------------------------------------------------ filtering
    def _known_inputs(self, u, shape):
        """u of ``shape`` + (p,) as floats, non-finite entries zero (the design speed), and
        where that happened (shape, bool); (None, None) for a bank without inputs (E16)."""
        if self._p == 0:
            if u is not None and np.size(u):
                raise DimensionError(f"this bank's models take no known inputs, got u of shape "
                                     f"{np.shape(u)}")
            return None, None
        if u is None:
            raise ParameterError(f"this bank's models take the known inputs {self.inputs}: "
                                 f"pass u of shape {shape + (self._p,)}")
        u = np.asarray(u, dtype=float)
        if u.shape != shape + (self._p,):
            raise DimensionError(f"u must have shape {shape + (self._p,)} (inputs "
                                 f"{self.inputs}), got {u.shape}")
        finite = np.isfinite(u)
        if finite.all():
            return u, np.zeros(shape, dtype=bool)
        return np.where(finite, u, 0.0), ~finite.all(axis=-1)

    def step(self, z, phase=None, u=None) -> StepResult:
        """Process one sample z (runs, m) at ``phase`` (default: the expected phase); u (runs, p)
        the known inputs of that sample (E16) for a bank whose models take them."""
        z = np.asarray(z, dtype=float)
        n_runs = self._x.shape[1]
        if z.shape != (n_runs, self._m):
            raise DimensionError(f"z must have shape (runs, m) = {(n_runs, self._m)}, "
                                 f"got {z.shape}")
        if phase is not None and int(phase) != self._phase:
            raise ParameterError(f"expected phase {self._phase}, got {phase}: feed every sample "
                                 f"(missing samples as NaN) or reset()")
        u, lost = self._known_inputs(u, (n_runs,))
        result = self._step(z, u)
        result.input_missing = lost
        return result

    def _step(self, z, u):
        """``step`` of a checked sample: the single-run compiled step, the block path of
        several runs, or the general path."""
        n_runs = self._x.shape[1]
        if self._x is self._single_x:  # the last step was a single-run fast step: still on the
            fast = self._fast_step_single(z, u)  # cache; a non-finite z is rejected there (None)
            if fast is not None:
                return fast
        elif self._fast_ready() and np.isfinite(z).all():
            fast = self._fast_step_single(z, u) if n_runs == 1 else self._fast_step(z, u)
            if fast is not None:
                return fast
        out = self._advance(z, u)
        return StepResult(phase=out[0], log_prob=self._log_p.copy(), prob=np.exp(self._log_p),
                          log_lik=out[1], norm_residual=np.swapaxes(out[2], 0, 1),
                          rejected=out[3], missing=out[4])

    def run(self, z, phase0: int = 0, store_residuals: bool = True, u=None,
            x0=None, u_history=None) -> BankHistory:
        """Filter z (runs, samples, m) from a reset at phase0; NaN/Inf = missing channel.
        u (runs, samples, p): the known inputs of every sample (E16), for a bank whose models
        take them. x0 (runs, J, n_max): each run's predicted state of every hypothesis before its
        first sample (e.g. the warm start of core/warm_start.py, E30), instead of the models'
        x0; the covariances start as without it. u_history (runs, H N, p): the known inputs of
        the H revolutions before each run, whose forced response (E30) is that x0 instead."""
        z = np.asarray(z, dtype=float)
        if z.ndim != 3 or z.shape[2] != len(self.channels):
            raise DimensionError(f"z must have shape (runs, samples, m={len(self.channels)}), "
                                 f"got {z.shape}")
        n_runs, n_samples, m = z.shape
        u, input_missing = self._known_inputs(u, (n_runs, n_samples))
        n_hyp = self.n_hypotheses
        if u_history is not None:
            if x0 is not None:
                raise ParameterError("x0 or u_history, not both")
            from hums_mmae.core.warm_start import input_response
            x0 = input_response(self.models, u_history)
        self.reset(n_runs, phase0, x0)
        log_prob = np.empty((n_runs, n_samples, n_hyp))
        log_lik = np.empty_like(log_prob)
        norm_res = np.empty((n_runs, n_samples, n_hyp, m)) if store_residuals else None
        rejected = np.zeros((n_runs, n_samples), dtype=np.uint8)
        missing = np.zeros((n_runs, n_samples, m), dtype=bool)
        phases = np.empty(n_samples, dtype=np.int64)
        # Samples complete in every run go through the fast path while every run is on the
        # periodic cache; the rest (and a sample the fast path finds to be rejected) sample by
        # sample through the general path.
        complete = np.isfinite(z).all(axis=(0, 2)) if self.gains == "periodic" else None
        if complete is not None:
            incomplete = np.append(np.flatnonzero(~complete), n_samples)
            row_bytes = 8 * n_hyp * n_runs * (2 * m + self._x.shape[-1] + self._p + 1)
            chunk = max(1, _FAST_CHUNK_BYTES // row_bytes)
        out = (phases, log_prob, log_lik, norm_res)
        i = 0
        while i < n_samples:
            if complete is not None and complete[i] and self._fast_ready():
                stop = min(int(incomplete[np.searchsorted(incomplete, i)]), i + chunk)
                i += self._run_fast(z, i, stop, out, u)
                if i == stop:
                    continue
                # the fast path stopped before a rejected sample: that one goes the general way
            phases[i], log_lik[:, i], w, rejected[:, i], missing[:, i] = self._advance(
                z[:, i], None if u is None else u[:, i])
            log_prob[:, i] = self._log_p
            if store_residuals:
                norm_res[:, i] = np.swapaxes(w, 0, 1)
            i += 1
        return BankHistory(names=self.names, phase=phases, log_prob=log_prob,
                           prob=np.exp(log_prob), log_lik=log_lik, norm_residual=norm_res,
                           rejected=rejected, missing=missing, input_missing=input_missing)

    # ------------------------------------------------------------------ fast path
    def _fast_ready(self) -> bool:
        """Every run is on the periodic cache (so the fast path applies to complete samples)."""
        return self.solutions is not None and self.gains == "periodic" and not self._off.any()

    def _fast_evaluate(self, z_cols, phases, buf, u_cols=None):
        """Whitened residuals and log-likelihoods of a block of T complete samples on the cache.

        buf (T + 1, J, 2m + n + p + 1, runs) scratch with buf[0, :, m:m + n] = x^- of the first
        sample (runs last: long inner loops, one matmul over all runs per hypothesis); column
        t becomes [w_(t-1), x_t^-, z_t - y0, u_t, 1] and one matmul per sample maps
        [x, z - y0, u, 1] to [w, x_next] (see _stack_solutions). z_cols (T, m, runs), u_cols
        (T, p, runs) the known inputs (None without).
        Returns w (T, J, m, runs) (a view of buf), quad = |w|^2 and log f, both (T, J, runs).
        Every operation acts per sample (no reduction over samples), so any block split of a
        run, including the single samples of ``step``, gives the same numbers bit for bit."""
        m, p = z_cols.shape[1], self._p
        n = buf.shape[2] - 2 * m - p - 1
        n_t = len(phases)
        np.subtract(z_cols[:, None], self._y0[phases][..., None], out=buf[:n_t, :, m + n:2 * m + n])
        if p:
            buf[:n_t, :, 2 * m + n:-1] = u_cols[:, None]
        buf[:n_t, :, -1] = 1.0
        maps, matmul = self._fast_maps, np.matmul
        for k, src, dst in zip(phases.tolist(), buf[:-1, :, m:], buf[1:, :, :m + n]):
            matmul(maps[k], src, dst)  # [w, x_next] of sample t into column t + 1
        w = buf[1:, :, :m]
        quad = np.einsum("tjmr,tjmr->tjr", w, w)  # r^T A^-1 r
        log_lik = -0.5 * (quad + self._ll_const[phases][..., None])  # E8
        return w, quad, log_lik

    def _fast_accepted(self, quad, log_lik, m):
        """Number of leading samples of the block that the general path would not reject."""
        finite = np.isfinite(log_lik)
        if self.gate is None and finite.all():
            return len(log_lik)
        bad = ~finite.all(axis=1)  # (T, runs)
        if self.gate is not None:
            tail = chi2_tail(np.nan_to_num(quad.min(axis=1), nan=np.inf), m)
            bad |= tail < self.gate
        bad = bad.any(axis=1)
        return int(np.argmax(bad)) if bad.any() else len(log_lik)

    def _fast_block(self, z_cols, u_cols=None):
        """Filter T complete samples z_cols (T, m, runs) (known inputs u_cols (T, p, runs))
        with every run on the cache, stopping
        before the first sample that the general path would reject. Updates the state over the
        samples done; returns done and, over those samples, the whitened residuals
        (runs, done, J, m), log-likelihoods and log-probabilities (runs, done, J) (views)."""
        n_hyp, n_runs, n = self._x.shape
        n_t, m = len(z_cols), z_cols.shape[1]
        k0 = self._phase
        phases = (k0 + np.arange(n_t)) % self.n_phases
        buf = np.empty((n_t + 1, n_hyp, 2 * m + n + self._p + 1, n_runs))
        buf[0, :, m:m + n] = np.swapaxes(self._x, 1, 2)
        with np.errstate(over="ignore", invalid="ignore"):  # huge z: caught as rejections
            w, quad, log_lik = self._fast_evaluate(z_cols, phases, buf, u_cols)
            done = self._fast_accepted(quad, log_lik, m)
        if done == 0:
            return 0, None, None, None
        log_lik = log_lik[:done].transpose(2, 0, 1)  # (runs, done, J)
        log_post = np.empty((n_runs, done, n_hyp))
        if self.switching is None:
            posterior.posterior_block(self._log_p, log_lik, self._kept_mass_vec, self.p_min,
                                      self._log_floor, log_post)  # E9 with the floor, compiled
        else:  # E27 before the flagged phases' samples, then E9 with the floor
            switching_module.posterior_block(
                self._log_p, log_lik, self._mix_at[phases[:done]], self._log_t,
                self._kept_mass_vec, self.p_min, self._log_floor, log_post)
        self._x = np.swapaxes(buf[done, :, m:m + n], 1, 2).copy()
        self._log_p = log_post[:, -1].copy()
        self._phase = (k0 + done) % self.n_phases
        return done, w[:done].transpose(3, 0, 1, 2), log_lik, log_post

    def _run_fast(self, z, start, stop, out, u=None):
        """Samples start..stop-1 of run(); returns the number done (see _fast_block)."""
        phases_out, log_prob, log_lik_out, norm_res = out
        k0 = self._phase
        u_cols = None if u is None else np.moveaxis(u[:, start:stop], 0, -1)
        done, w, log_lik, log_post = self._fast_block(np.moveaxis(z[:, start:stop], 0, -1), u_cols)
        if done:
            phases_out[start:start + done] = (k0 + np.arange(done)) % self.n_phases
            log_prob[:, start:start + done] = log_post
            log_lik_out[:, start:start + done] = log_lik
            if norm_res is not None:
                norm_res[:, start:start + done] = w
        return done

    def _fast_step(self, z, u=None):
        """``step`` of a complete sample with every run on the cache; None if it is rejected
        (the general path then does it)."""
        k = self._phase
        done, w, log_lik, log_post = self._fast_block(z.T[None], None if u is None else u.T[None])
        if not done:
            return None
        n_runs, m = z.shape
        return StepResult(phase=k, log_prob=log_post[:, 0].copy(), prob=np.exp(log_post[:, 0]),
                          log_lik=log_lik[:, 0], norm_residual=w[:, 0],
                          rejected=np.zeros(n_runs, dtype=np.uint8),
                          missing=np.zeros((n_runs, m), dtype=bool))

    def prepare_live(self) -> None:
        """Ready the single-run step (core/live_step.py): its per-phase maps transposed
        (N x (J, n + m + 1, m + n), 9 MB on the every-sensor bank; only a live bank holds
        them) and its kernel compiled or loaded from numba's cache, so the first live sample
        does not wait for it. The MMAE node calls it at start-up; the first single-run step
        otherwise. No-op without the periodic cache."""
        if self._live_maps is not None or self.solutions is None:
            return
        self._live_maps = list(np.ascontiguousarray(np.swapaxes(np.stack(self._fast_maps), -1, -2)))
        n_hyp, n, m = self.n_hypotheses, self._x0.shape[-1], self._m
        scratch = np.empty((n_hyp, n + m + 4))
        prior = np.ascontiguousarray(apply_floor(self.log_prior, self.p_min))
        self._no_inputs = _read_only(np.zeros(self._p))
        for x in (np.ascontiguousarray(self._x0), scratch[:, :n]):  # both layouts the step sees
            live_step.single_step(self._live_maps[0], self._y0[0], self._ll_const[0],
                                  self._y0[0, 0].copy(), self._no_inputs, x, prior,
                                  self._kept_mass_vec, self.p_min, self._log_floor, scratch)

    def _fast_step_single(self, z, u=None):
        """``_fast_step`` of one run (the live node's case), None if the sample is rejected
        (the general path then does it; the bank's state is untouched here).

        One compiled call (live_step.single_step: E5-E9 of the sample, its arithmetic the
        batch's to rounding) into an array that is new every step: the next state, the
        result's arrays and the probabilities are views of it, never written again, so
        nothing is copied. Live cost on the every-sensor bank: see `hums bench --node`."""
        k, m = self._phase, self._m
        if self._live_maps is None:
            self.prepare_live()
        n = self._x.shape[-1]
        out = np.empty((self.n_hypotheses, n + m + 4))
        u_k = self._no_inputs if u is None else u[0]
        log_p = self._log_p[0]
        if self.switching is not None and self._mix_at[k]:  # E27 before the sample
            log_p = np.empty(self.n_hypotheses)
            switching_module.mix(self._log_p[0], self._log_t, log_p)
        if live_step.single_step(self._live_maps[k], self._y0[k], self._ll_const[k], z[0], u_k,
                                 self._x[:, 0], log_p, self._kept_mass_vec, self.p_min,
                                 self._log_floor, out) != live_step.ACCEPTED:
            return None  # a non-finite likelihood
        if self.gate is not None and chi2_tail(out[:, n + m].min(), m) < self.gate:
            return None  # every hypothesis finds it implausible: the general path's outlier
        self._x = self._single_x = out[:, None, :n]
        self._log_p = log_p = _read_only(out[None, :, n + m + 2])  # (1, J)
        self._phase = (k + 1) % self.n_phases
        return StepResult(phase=k, log_prob=log_p, prob=out[None, :, n + m + 3],
                          log_lik=out[None, :, n + m + 1], norm_residual=out[None, :, n:n + m],
                          rejected=self._single_accepted, missing=self._single_missing,
                          residual_norm_sq=out[None, :, n + m])

    # ------------------------------------------------------------------ general path
    def _advance(self, z, u=None):
        k = self._phase
        present = np.isfinite(z)
        z = np.where(present, z, 0.0)  # never used: missing entries are masked out below
        self._leave_cache(~present.all(axis=1), k)
        # the known inputs' parts of the predicted output (d u) and state (b u), (J, runs, .)
        inputs = None if u is None else (u @ self._d_t[k], u @ self._b_t[k])
        with np.errstate(over="ignore", invalid="ignore"):  # huge z: caught as rejections
            ev = self._evaluate(k, z, present, inputs)
        rejected = self._rejections(ev["log_lik"], ev["quad"], present)
        if rejected.any():  # redo the affected runs as predict-only (all channels left out)
            present[rejected > 0] = False
            self._leave_cache(rejected > 0, k)
            ev = self._evaluate(k, z, present, inputs)
        self._update_states(k, ev, inputs)
        prior = self._log_p
        if self.switching is not None and self._mix_at[k]:  # E27 before the sample
            prior = switching_module.mix_runs(prior, self._log_t)
        log_post = normalise(prior + ev["log_lik"])  # E9 in the log domain
        measured = present.any(axis=1)[:, None]  # predict-only runs keep their probabilities
        if prior is not self._log_p:  # (with E27: the mixed ones, floored)
            prior = apply_floor(prior, self.p_min)
        self._log_p = np.where(measured, apply_floor(log_post, self.p_min), prior)
        self._phase = (k + 1) % self.n_phases
        self._rejoin_cache(self._phase)
        return k, ev["log_lik"], ev["w"], rejected, ~present

    def _leave_cache(self, leaving, k):
        if self.solutions is None:
            return
        leaving = leaving & ~self._off
        if not leaving.any():
            return
        if self._p_run is None:
            self._p_run = np.zeros(self._x.shape + self._x.shape[-1:])
        self._p_run[:, leaving] = self._p_ss[k][:, None]
        self._off |= leaving

    def _evaluate(self, k, z, present, inputs=None):
        """Residuals (E6), whitened residuals, log-likelihoods (E8) of every run and hypothesis;
        inputs: (d u, b u) of the known inputs (E16), or None."""
        n_hyp, n_runs = self._x.shape[:2]
        m = z.shape[1]
        ev = {"log_lik": np.empty((n_runs, n_hyp)), "quad": np.empty((n_runs, n_hyp)),
              "w": np.empty((n_hyp, n_runs, m)), "resid": np.empty((n_hyp, n_runs, m)),
              "on": ~self._off, "cov": None}
        on, off = ev["on"], self._off
        if on.any():  # cached periodic solution: A, L^-1, log|A| shared by all runs
            x = self._x if on.all() else self._x[:, on]
            resid = z[on][None] - x @ self._h_t[k] - self._y0[k][:, None]  # E6
            if inputs is not None:
                resid -= inputs[0] if on.all() else inputs[0][:, on]
            w = resid @ self._l_inv_t[k]
            quad = (w * w).sum(axis=-1)  # r^T A^-1 r
            ev["resid"][:, on], ev["w"][:, on], ev["quad"][on] = resid, w, quad.T
            ev["log_lik"][on] = -0.5 * (m * LOG_2PI + self._logdet[k] + quad.T)  # E8
        if off.any():  # own covariance: exact time-varying recursion on the present channels
            pres = present[off]
            cov = riccati.riccati_step(
                self._p_run[:, off], self._phi[k][:, None], self._h[k][:, None],
                self._qd[k][:, None], self._r[k][:, None], self._s[k][:, None], present=pres)
            pred = self._x[:, off] @ self._h_t[k] + self._y0[k][:, None]
            if inputs is not None:
                pred += inputs[0][:, off]
            resid = np.where(pres, z[off][None] - pred, 0.0)  # E6 on present channels
            w = np.linalg.solve(cov.a_chol, resid[..., None])[..., 0]
            quad = (w * w).sum(axis=-1)
            n_present = pres.sum(axis=1)
            ev["resid"][:, off], ev["w"][:, off], ev["quad"][off] = resid, w, quad.T
            ev["log_lik"][off] = -0.5 * (n_present[:, None] * LOG_2PI + cov.logdet_a.T + quad.T)
            ev["cov"] = cov
        return ev

    def _rejections(self, log_lik, quad, present):
        """Reason code per run: non-finite likelihood, or (optional) outside the gate for all j."""
        rejected = np.zeros(len(present), dtype=np.uint8)
        measured = present.any(axis=1)
        rejected[measured & ~np.isfinite(log_lik).all(axis=1)] = REJECT_NONFINITE
        if self.gate is not None:
            n_present = np.maximum(present.sum(axis=1), 1)
            tail = chi2_tail(np.nan_to_num(quad.min(axis=1), nan=np.inf), n_present)
            rejected[measured & (rejected == 0) & (tail < self.gate)] = REJECT_GATE
        return rejected

    def _update_states(self, k, ev, inputs=None):
        on, off = ev["on"], self._off
        x_next = np.empty_like(self._x)
        if inputs is not None:   # the known inputs' b u, added to every run's prediction
            x_next[:] = inputs[1]
        if on.any():
            x = self._x if on.all() else self._x[:, on]
            resid = ev["resid"] if on.all() else ev["resid"][:, on]
            pred = x @ self._phi_t[k] + self._c[k][:, None] + resid @ self._gain_t[k]
            x_next[:, on] = pred if inputs is None else x_next[:, on] + pred
        if off.any():
            cov = ev["cov"]
            x = self._x[:, off]
            innovation = (cov.gain @ ev["resid"][:, off][..., None])[..., 0]
            pred = x @ self._phi_t[k] + self._c[k][:, None] + innovation
            x_next[:, off] = pred if inputs is None else x_next[:, off] + pred
            self._p_run[:, off] = cov.p_next
        self._x = x_next

    def _rejoin_cache(self, k_next):
        """Runs whose own covariance is back within rejoin_rtol of the cached one rejoin it."""
        if self.gains != "periodic" or not self._off.any():
            return
        idx = np.nonzero(self._off)[0]
        diff = np.abs(self._p_run[:, idx] - self._p_ss[k_next][:, None]).max(axis=(-2, -1))
        close = (diff <= self.rejoin_rtol * self._p_ss_scale[k_next][:, None]).all(axis=0)
        self._off[idx[close]] = False
