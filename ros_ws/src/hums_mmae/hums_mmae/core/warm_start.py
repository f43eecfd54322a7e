"""The filters' warm start from the measured rotor-speed history (E30, docs/method.md 2.1).

A filter that starts a run at x = 0 assumes the rotor on its trimmed orbit. A rotor whose
speed varies is not: its lightly damped lag mode (0.28/rev, its transient decaying by about
0.7 per revolution) is in its forced response to the governor's oscillation, through the speed
dependence of the loads and the Euler moment of the shaft's acceleration on the lag hinges
(E16's b u). With the periodic gains, which trust x = 0 as much as a state the filter has
tracked for ever, the filter takes ~7 revolutions to learn that response: on the
rotor-speed-only truth hub_mz's innovations had NIS 2.1 and lag-1 autocorrelation 0.35 in the
first revolution of a run, 1.2 / 0.1 in the third, 1.0 / 0.0 from the eighth (aircraft 81,
20 runs, tacho or exact speed alike). A single run of 5 revolutions is all transient.

A HUMS measures the rotor speed before the run as well (the tacho pulses it aligns on), and each
hypothesis's model says how the rotor responds to it. The warm start is that response: each
hypothesis's response to the known inputs u of the H revolutions before the run, propagated
without measurements from rest, added to the model's own prior mean x_j,0,

    xi_j(t_0 - H T) = 0,   xi_j(k + 1) = Phi_j,k xi_j(k) + b_j,k u_k   (k over the history)
    x_j(t_0^-) = x_j,0 + xi_j(t_0)                                                         (E30)

and the run starts from x_j(t_0^-) with its usual covariance (the filter is linear: the
input's part of the state adds to the rest). It is the deterministic part of
the filter's own prediction (E3, E16): nothing of the truth. The gust's shaping states (E18)
have no deterministic response and stay at zero. H: WARM_START_REVS (the response forgets its
start by 0.7^H: 1e-3 after 20 revolutions).

u over the history comes from the pulses alone: the sample times of the history are the tacho's
azimuth, a cubic spline of the pulse times over the revolution count, read at N per revolution
(a HUMS that samples continuously has those stamps itself), and then core/tacho.py's estimate,
as for the run's own samples.

A live flight (the MMAE node, and `hums calibrate` on its recordings) has the pulses the HUMS saw
since the flight's start, not a record's pre-run history: before its first run none, before run
r the flight's earlier runs. ``flight_history_inputs`` takes the latest FLIGHT_HISTORY_PULSES
pulses up to the run's start pulse (the record's TACHO_HISTORY_REVS: the regime speed, a 10 s
average, forgets what came before) and, with fewer than H revolutions, the h there are: the
inputs of the H - h revolutions before them zero, which is the response from rest h
revolutions before the run (E30 is linear from rest: zero input keeps xi at zero). The flight's
first run (h = 0) starts from x_j,0, the paper's start; the node says so on /diagnostics.
"""
from __future__ import annotations

import numpy as np

from hums_mmae.core import tacho
from hums_mmae.core.errors import DimensionError, ParameterError

WARM_START_REVS = 20
# pulses before a run a live flight's warm start reads (hums_truth.record.TACHO_HISTORY_REVS,
# written out: the record's pre-run history, ~30 s at the design speed, 3 regime time constants)
FLIGHT_HISTORY_PULSES = 160


def history_sample_times(pulses_s, revs: int, samples_per_rev: int) -> np.ndarray:
    """(revs N,) the sample times of the `revs` revolutions before a run [s, run start 0]: the
    pulse times (P,) (increasing, one of them the run's first sample at 0) as a cubic spline over
    the revolution count, read at N per revolution (module docstring)."""
    from scipy.interpolate import CubicSpline
    pulses = np.asarray(pulses_s, dtype=float)
    start = int(np.argmin(np.abs(pulses)))
    if abs(pulses[start]) > 1e-9 or start < revs:
        raise ParameterError(f'the tacho history holds {start} revolutions before the run: the '
                             f'warm start needs {revs} and a pulse at the run start')
    lo = max(0, start - revs - 3)
    hi = min(pulses.size, start + 4)
    spline = CubicSpline(np.arange(lo, hi) - start, pulses[lo:hi])
    return spline(-revs + np.arange(revs * samples_per_rev) / samples_per_rev)


def history_inputs(pulses_s, revs: int, samples_per_rev: int, design_speed: float,
                   regime_time_constant_s, speed_source: str) -> np.ndarray:
    """(revs N, 2) the known inputs (E16) of the revolutions before a run, from the pulses
    before it (history_sample_times, core/tacho.tacho_inputs on them)."""
    pulses = np.asarray(pulses_s, dtype=float)
    before = pulses[pulses <= 0.0]
    t = history_sample_times(before, revs, samples_per_rev)
    u = tacho.tacho_inputs(np.round(before * 1e9).astype(np.int64),
                           np.round(t * 1e9).astype(np.int64), design_speed,
                           regime_time_constant_s, speed_source, samples_per_rev)
    return np.where(np.isfinite(u), u, 0.0)


def flight_history_inputs(pulses_ns, run_start_ns: int, revs: int, samples_per_rev: int,
                          design_speed: float, regime_time_constant_s,
                          speed_source: str) -> tuple[np.ndarray, int]:
    """(u (revs N, 2), h): the known inputs of the `revs` revolutions before a run of a live
    flight from the flight's tacho pulses (P,) integer ns (every pulse seen, any after the run
    start ignored), the run starting at its pulse run_start_ns; h the revolutions of history
    the flight had (< revs: the earlier inputs zero, module docstring). ParameterError when
    no pulse is at the run start."""
    pulses = np.asarray(pulses_ns, dtype=np.int64).ravel()
    start = int(run_start_ns)
    before = pulses[pulses <= start][-(FLIGHT_HISTORY_PULSES + 1):]
    if before.size == 0 or before[-1] != start:
        raise ParameterError(f'no tacho pulse at the run start ({start} ns): the warm start '
                             '(E30) reads the history from the run\'s first pulse back')
    if np.any(np.diff(before) <= 0):
        raise ParameterError('the tacho pulses before the run are not strictly increasing')
    revs, n = int(revs), int(samples_per_rev)
    have = min(revs, before.size - 1)
    u = np.zeros((revs * n, 2))
    if have:
        u[(revs - have) * n:] = history_inputs((before - start) * 1e-9, have, n, design_speed,
                                               regime_time_constant_s, speed_source)
    return u, have


def revolution_maps(models) -> list:
    """Per model (Psi, M): the revolution's state map Psi = Phi_N-1 ... Phi_0 and its input
    gains M_k = Phi_N-1 ... Phi_k+1 b_k (N, n, p), what input_response sums a revolution at a
    time with (computed once per bank: the MMAE node's WarmStart keeps them)."""
    maps = []
    for m in models:
        carry = np.eye(m.n_states)
        gain = np.empty((m.n_phases, m.n_states, m.n_inputs))
        for k in range(m.n_phases - 1, -1, -1):
            gain[k] = carry @ m.b[k]
            carry = carry @ m.phi[k]
        maps.append((carry, gain))
    return maps


def input_response(models, u_history, maps=None) -> np.ndarray:
    """E30: (runs, J, n_max) every model's x0 plus its response to the history u_history
    (runs, H N, p) from rest at phase 0 (a whole number of revolutions: the run then starts at
    phase 0); maps: revolution_maps(models), if kept;
    models of fewer states than the largest are padded with zeros (as the bank pads them)."""
    models = list(models)
    u = np.asarray(u_history, dtype=float)
    n_ph = models[0].n_phases
    p = models[0].n_inputs
    if p == 0:
        raise ParameterError('the warm start needs models that take known inputs (E16)')
    if u.ndim != 3 or u.shape[2] != p or u.shape[1] % n_ph:
        raise DimensionError(f'u_history must have shape (runs, whole revolutions x {n_ph}, {p}), '
                             f'got {u.shape}')
    n_max = max(m.n_states for m in models)
    out = np.zeros((u.shape[0], len(models), n_max))
    u_revs = u.reshape(u.shape[0], -1, n_ph, p)          # (runs, H, N, p)
    # a revolution at a time (the MMAE node computes this at every run's start, within its
    # sample budget): xi(r + 1) = Psi xi(r) + sum_k M_k u_r,k (revolution_maps), the same sum
    # as sample by sample
    for j, (m, (carry, gain)) in enumerate(zip(models, maps or revolution_maps(models))):
        x = np.zeros((u.shape[0], m.n_states))
        for r in range(u_revs.shape[1]):
            x = x @ carry.T + np.tensordot(u_revs[:, r], gain, axes=([1, 2], [0, 2]))
        out[:, j, :m.n_states] = m.x0 + x
    return out
