"""Gusts as coloured noise: shaping states that augment every filter (E18 of docs/method.md).

The filters' held loads are white; turbulence is not. A vertical gust w_g carried over the disk
at the flight speed V has the Dryden spectrum (MIL-F-8785C), the output of

    w_g = (1 + sqrt(3) T s) / (1 + T s)^2  sigma_w sqrt(T / pi) eta,      T = L_w / V,

eta unit-intensity white, whose state-space form is xi' = A xi + b sigma_w eta, w_g = c xi. The
rotor feels it as the disk's linear fit of the field (E17): a mean inflow ratio
lambda_0 = -w_g / (Omega R) and a fore-aft slope lambda_c, which follows the local gradient
w_g' R / V for gusts long against the disk and averages out the short ones (8 J2(a) / a against a,
a = omega R / V). Two first-order lags of time constant T_d = R / (sqrt(12) V) on w_g' have the
same roll-off to second order in a ((1 - a^2 / 12)^2 = 1 - a^2 / 6 + ... = 1 - 2 (omega T_d)^2),
so two more states

    zeta_1' = (w_g' - zeta_1) / T_d,   zeta_2' = (zeta_1 - zeta_2) / T_d,
    w_g' = c A xi + c b sigma_w eta,   lambda_c = zeta_2 R / (V Omega R)

complete a 4-state linear shaping filter of the gust inputs. Below 1/rev, where 97 % of the
disk's slope variance lies, its power is the disk's to 0-16 %; above, where the disk's slope
all but vanishes, it keeps more (its rms over all frequencies is 18 % above the disk's at 100 ft,
15 % at 1000 ft). One lag (T_d = R / (sqrt(6) V)) kept 25 % too much below 1/rev and 44 % in
rms. It is discretized exactly at the sample interval (Van Loan 1978) and started from its
stationary covariance. Augmenting a hypothesis's periodic model (E3, E2) with the gust state
g = [xi, zeta_1, zeta_2] and the hypothesis's own
inflow input matrices (b_g, d_g) of E17 (hums_truth linearize.inflow_inputs):

    [x; g]_{k+1} = [[Phi_k, b_g,k M], [0, Phi_g]] [x; g]_k + ...,   cov = blockdiag(qd_k, Q_g)
    z_k          = [H_k, d_g,k M] [x; g]_k + ...

with M the map g -> (lambda_0, lambda_c). The intensity sigma_w and scale L_w are learnt by the
calibration from healthy flights (core/calibration.py), never read from a truth.

ROS-free: numpy and scipy only; the caller passes the rotor's constants (bank_setup.py).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.model import DiscreteModel

GUST_STATES = ('gust_dryden_position', 'gust_dryden_rate', 'gust_disk_slope_lag',
               'gust_disk_slope')
GUST_MODELS = ('none', 'dryden')
# the ranges a calibration searches and a user may set: MIL-F-8785C's light to severe
# turbulence at 20 ft to 1000 ft (sigma_w 0.1 W20 of W20 = 15-45 kt, L_w = h)
SIGMA_RANGE_M_S = (1e-3, 5.0)
LENGTH_RANGE_M = (3.0, 600.0)


@dataclasses.dataclass(frozen=True)
class GustModel:
    """The filters' gust: its vertical intensity sigma_w [m/s] and Dryden scale L_w [m]."""

    sigma_w: float
    length_m: float

    def __post_init__(self):
        for name, value, (low, high) in (('sigma_w', self.sigma_w, SIGMA_RANGE_M_S),
                                         ('length_m', self.length_m, LENGTH_RANGE_M)):
            if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value)
                    and low <= value <= high):
                raise ParameterError(f'gust {name} = {value!r}: a number in [{low}, {high}]')

    def to_dict(self) -> dict:
        return {'model': 'dryden', 'sigma_w_m_s': float(self.sigma_w),
                'length_m': float(self.length_m)}

    @classmethod
    def from_dict(cls, doc: dict) -> GustModel:
        return cls(float(doc['sigma_w_m_s']), float(doc['length_m']))


@dataclasses.dataclass(frozen=True)
class GustShaping:
    """The discrete shaping filter of one gust at one sample interval (module docstring)."""

    phi: np.ndarray      # (4, 4) one-sample transition of g = [xi, zeta_1, zeta_2]
    qd: np.ndarray       # (4, 4) its process noise covariance over a sample
    p_stationary: np.ndarray  # (4, 4) the stationary covariance of g
    to_inflow: np.ndarray  # (2, 4) M: g -> (lambda_0, lambda_c)


def shaping(gust: GustModel, flight_speed: float, radius: float, tip_speed: float,
            dt: float) -> GustShaping:
    """The gust's discrete 4-state shaping filter (E18) at sample interval dt."""
    for name, value in (('flight_speed', flight_speed), ('radius', radius),
                        ('tip_speed', tip_speed), ('dt', dt)):
        if not (np.isfinite(value) and value > 0):
            raise ParameterError(f'{name} must be > 0, got {value!r}')
    tau = gust.length_m / flight_speed
    t_disk = radius / (np.sqrt(12.0) * flight_speed)
    a_dryden = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
    b_dryden = np.array([0.0, 1.0])
    c_dryden = np.array([1.0 / tau ** 2, np.sqrt(3.0) / tau])
    # the unit-intensity filter's output variance c P c^T sets the input's scale to sigma_w
    p_unit = solve_continuous_lyapunov(a_dryden, -np.outer(b_dryden, b_dryden))
    gain = gust.sigma_w / np.sqrt(c_dryden @ p_unit @ c_dryden)
    g = len(GUST_STATES)
    a = np.zeros((g, g))
    a[:2, :2] = a_dryden
    a[2, :2] = c_dryden @ a_dryden / t_disk        # zeta_1' = (w_g' - zeta_1) / T_d
    a[2, 2] = -1.0 / t_disk
    a[3, 2], a[3, 3] = 1.0 / t_disk, -1.0 / t_disk  # zeta_2' = (zeta_1 - zeta_2) / T_d
    b = gain * np.array([0.0, 1.0, c_dryden @ b_dryden / t_disk, 0.0])
    # Van Loan: exp([[-A, B B^T], [0, A^T]] dt) gives Phi and the sample's noise covariance
    van_loan = np.zeros((2 * g, 2 * g))
    van_loan[:g, :g] = -a
    van_loan[:g, g:] = np.outer(b, b)
    van_loan[g:, g:] = a.T
    e = expm(van_loan * dt)
    phi = e[g:, g:].T
    qd = phi @ e[:g, g:]
    p_stationary = solve_continuous_lyapunov(a, -np.outer(b, b))
    to_inflow = np.zeros((2, g))
    to_inflow[0, :2] = -c_dryden / tip_speed
    to_inflow[1, 3] = radius / (flight_speed * tip_speed)
    sym = lambda m: 0.5 * (m + m.T)  # noqa: E731
    return GustShaping(phi, sym(qd), sym(p_stationary), to_inflow)


def augment(model: DiscreteModel, inflow_b: np.ndarray, inflow_d: np.ndarray,
            gust: GustShaping) -> DiscreteModel:
    """The model augmented with the gust's shaping states (E18), driven through the
    hypothesis's inflow input matrices inflow_b (N, n, 2), inflow_d (N, m, 2) (E17)."""
    n_ph, n, m = model.n_phases, model.n_states, model.n_channels
    inflow_b, inflow_d = np.asarray(inflow_b, float), np.asarray(inflow_d, float)
    if inflow_b.shape != (n_ph, n, 2) or inflow_d.shape != (n_ph, m, 2):
        raise DimensionError(f'gust inflow matrices must be ({n_ph}, {n}, 2) and ({n_ph}, {m}, 2) '
                             f'for model {model.name!r}, got {inflow_b.shape} and {inflow_d.shape}')
    if set(model.augmented_states) & set(GUST_STATES):
        raise ParameterError(f'model {model.name!r} already has the gust states')
    g = len(GUST_STATES)
    phi = np.zeros((n_ph, n + g, n + g))
    phi[:, :n, :n] = model.phi
    phi[:, :n, n:] = inflow_b @ gust.to_inflow
    phi[:, n:, n:] = gust.phi
    qd = np.zeros((n_ph, n + g, n + g))
    qd[:, :n, :n] = model.qd
    qd[:, n:, n:] = gust.qd
    p0 = np.zeros((n + g, n + g))
    p0[:n, :n] = model.p0
    p0[n:, n:] = gust.p_stationary
    pad = lambda a: np.concatenate([a, np.zeros(a.shape[:1] + (g,) + a.shape[2:])], axis=1)  # noqa: E731
    return dataclasses.replace(
        model, phi=phi, qd=qd, p0=p0, h=np.concatenate([model.h, inflow_d @ gust.to_inflow], axis=2),
        c=pad(model.c), s=pad(model.s), b=pad(model.b), x0=np.concatenate([model.x0, np.zeros(g)]),
        augmented_states=tuple(model.augmented_states) + GUST_STATES)


# ---------------------------------------------------------------------------------- learning
# the calibration's grid (E18): the light-to-severe intensities and the low-altitude scales of
# MIL-F-8785C span it; a first pass on this grid, a second on the best point's neighbours at
# half the step (in log)
SIGMA_GRID_M_S = (0.1, 0.2, 0.4, 0.8, 1.6, 3.2)
LENGTH_GRID_M = (10.0, 30.0, 100.0, 300.0)


def on_search_edge(gust: GustModel) -> bool:
    """Whether a learnt gust lies on or beyond the edge of the first pass's grid: the
    likelihood would go on past the light-to-severe turbulence the grid spans, so the gust
    states are absorbing a model error that is not turbulence (measured on the tip sensors,
    whose realistic model error is 10-50 sigma: sigma_w 4.5 m/s, L_w 5.8 m)."""
    return (gust.sigma_w >= max(SIGMA_GRID_M_S) or gust.sigma_w <= min(SIGMA_GRID_M_S)
            or gust.length_m >= max(LENGTH_GRID_M) or gust.length_m <= min(LENGTH_GRID_M))


def fit_gust(model_for_gust, z: np.ndarray, skip_samples: int, u=None,
             riccati_rtol: float = 1e-6, u_history=None):
    """The gust (sigma_w, L_w) of the largest healthy log-likelihood (E8 summed over the runs'
    samples after skip_samples) of the filter model_for_gust(GustModel) on healthy runs z (known
    inputs u; u_history: their history before each run, for the warm start E30). The
    candidates of each pass are solved as one bank; a candidate whose filter
    does not converge is skipped and named. Returns (GustModel, search): search lists every
    candidate's mean log-likelihood per sample, or its reason for being skipped."""
    from hums_mmae.core.bank import FilterBank
    from hums_mmae.core.errors import ConvergenceError
    search, scores = [], {}

    def evaluate(candidates):
        fresh = [c for c in candidates if c not in scores]
        models = {}
        for c in fresh:
            try:
                models[c] = model_for_gust(GustModel(*c))
            except (ConvergenceError, ParameterError) as exc:
                search.append({'sigma_w_m_s': c[0], 'length_m': c[1], 'skipped': str(exc)})
        groups = [list(models)] if models else []
        while groups:
            group = groups.pop()
            try:
                hist = FilterBank([models[c] for c in group], p_min=0.0,
                                  riccati_rtol=riccati_rtol).run(z, u=u, u_history=u_history)
            except ConvergenceError as exc:
                if len(group) == 1:
                    search.append({'sigma_w_m_s': group[0][0], 'length_m': group[0][1],
                                   'skipped': str(exc)})
                else:                       # tell which one: halves until it is alone
                    groups += [group[:len(group) // 2], group[len(group) // 2:]]
                continue
            ll = hist.log_lik[:, skip_samples:].mean(axis=(0, 1))
            for c, value in zip(group, ll):
                scores[c] = float(value)
                search.append({'sigma_w_m_s': c[0], 'length_m': c[1],
                               'mean_log_likelihood': float(value)})

    evaluate([(s, ln) for s in SIGMA_GRID_M_S for ln in LENGTH_GRID_M])
    if not scores:
        raise ConvergenceError('gust search: no candidate gives a filter that converges')
    best = max(scores, key=scores.get)
    s_ratio = np.sqrt(SIGMA_GRID_M_S[1] / SIGMA_GRID_M_S[0])
    l_ratio = np.sqrt(LENGTH_GRID_M[1] / LENGTH_GRID_M[0])
    refine = [(float(np.clip(best[0] * a, *SIGMA_RANGE_M_S)), float(np.clip(best[1] * b,
                                                                           *LENGTH_RANGE_M)))
              for a in (1 / s_ratio, 1.0, s_ratio) for b in (1 / l_ratio, 1.0, l_ratio)]
    evaluate(refine)
    best = max(scores, key=scores.get)
    return GustModel(*best), search
