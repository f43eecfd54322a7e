"""The rigid truth with the fidelity effects of hums_truth/fidelity.py (truth side only).

The equations of motion are rotor.py's, unchanged (the filters' model cache stays warm); the
effects enter through what evaluate() already takes, per run:
  blade      per-blade parameters (tolerances, damper temperature, severity spread);
  w          the held loads: a pitch-link length offset is the link's preload moment
             k_link arm^2 d_theta on the feathering axis (its ~30 N m reaction on the swashplate
             is left out); a rotor-speed change Omega' loads each lag hinge with the Euler moment
             Omega' (e S + I) of the blade (the in-plane hinge force of the Euler load, ~8 % of
             the hub torque it causes, is left out);
  inflow     the per-run inflow (lambda_0, lambda_1c, lambda_1s) the kernel reads, set per sample:
             the trim's Drees inflow + the Pitt-Peters perturbation states + the gust;
  time       samples are phase-locked to the tacho: sample k at azimuth 2 pi k / N; with a
             varying rotor speed the sample interval is 2 pi / (N Omega_k) (Omega held over it).
Flight conditions (gross weight, advance ratio, rotor-speed droop) are trims of their own
(cached); runs are assigned to `flights` of an aircraft in turn and each flight is integrated as
one batch; with a varying rotor speed each run has its own phase of the governor's oscillation
(its own moment of the flight) and is integrated alone. The record keeps the tacho pulses a HUMS
saw before each run (TruthRecord.tacho_before_s): the filters' measured rotor speed (E16).
"""
from __future__ import annotations

import collections
import copy
import dataclasses

import numpy as np
from scipy.linalg import expm

from .. import aero
from ..fidelity import (
    Fidelity,
    aircraft_generator,
    aircraft_run_seed,
    apply_sensor_effects,
    disk_inflow_weights,
    dryden_low_altitude,
    dryden_vertical_gust,
    run_effect_generators,
)
from ..flight_state import measured_flight_states
from ..flights import ALL_GROUPS, channel_index
from ..integrate import INTEGRATION_METHODS, default_substeps, rk4_interval
from ..record import TACHO_HISTORY_REVS, TruthRecord, run_generators
from .faults import change_factor, fault_change
from .hypotheses import trimmed_rotor
from .rotor import LAG_MOMENT_INPUTS, lag_euler_inertia

# Pitt-Peters apparent mass of (lambda_0, lambda_s, lambda_c) (Pitt & Peters 1981).
PITT_PETERS_MASS = np.diag([128.0 / (75.0 * np.pi), 16.0 / (45.0 * np.pi), 16.0 / (45.0 * np.pi)])
# stream numbers of the per-run and per-aircraft draws (fidelity.py)
# (the sensors' streams, per aircraft 2 and per run 4, 5: fidelity.apply_sensor_effects)
_RUN_TEMPERATURE, _RUN_SEVERITY, _RUN_GUST = 1, 2, 3
_AC_TOLERANCE, _AC_FLIGHT = 1, 100


def pitt_peters_matrices(mu: float, lam_total: float, lam_induced: float):
    """(M, L) of Pitt-Peters (Peters & HaQuang 1988) at a flight condition: states
    (lambda_0, lambda_s, lambda_c), loads (C_T, C_adv, C_aft) = thrust and the moments of lift
    on the advancing and the rear side, each over rho pi R^2 (Omega R)^2 (R). In azimuth time
    psi = Omega t:  M dlam/dpsi + L^-1 lam = C."""
    v_t = np.hypot(mu, lam_total)
    v_m = (mu ** 2 + lam_total * (lam_total + lam_induced)) / v_t
    chi = np.arctan2(mu, lam_total)
    x = np.tan(chi / 2.0)
    # the wake-skew coupling: thrust raises the inflow at the rear (lambda_c > 0, as Drees'
    # kx), lift at the rear lowers the mean inflow: the antisymmetric pair of Peters & HaQuang
    l_bar = np.array([[0.5, 0.0, -15.0 * np.pi / 64.0 * x],
                      [0.0, 2.0 * (1.0 + x ** 2), 0.0],
                      [15.0 * np.pi / 64.0 * x, 0.0, 2.0 * (1.0 - x ** 2)]])
    return PITT_PETERS_MASS, l_bar @ np.diag([1.0 / v_t, 1.0 / v_m, 1.0 / v_m])


def inflow_step(mass, gain_l, d_psi):
    """Exact one-step map of M lam' + L^-1 lam = C with C held: lam+ = E lam + (I - E) L C."""
    a = -np.linalg.solve(mass, np.linalg.inv(gain_l))
    e = expm(a * d_psi)
    return e, (np.eye(3) - e) @ gain_l


def inflow_time_constant(params, mu: float, lam_total: float, lam_induced: float) -> float:
    """Time constant of the uniform inflow state [s]: M_11 L_11 / Omega (L_11 = 1 / (2 V_T))."""
    mass, gain_l = pitt_peters_matrices(mu, lam_total, lam_induced)
    return float(mass[0, 0] * gain_l[0, 0] / params.rotor_speed)


def _uniform(gen, half_width, size):
    return half_width * gen.uniform(-1.0, 1.0, size)


def governor_speed(omega_f: float, rotor_speed_effect: dict, t_s, phase_rad: float):
    """The flight's rotor speed at times t_s from the flight's start [rad/s]: its (trimmed)
    speed with the governor's oscillation (docs/method.md 2.1, the speed E16's tacho measures).
    omega_f, phase_rad: one run's floats or (runs,) arrays, as t_s."""
    rs = rotor_speed_effect
    return omega_f * (1.0 + rs['oscillation'] * np.sin(2 * np.pi * rs['oscillation_hz'] * t_s
                                                        + phase_rad))


# The governed rotor's azimuth in time, forward over a flight's samples and back over its
# history, written once: one run's floats (a flight's integration, a single run's pulses) and a
# call's runs as (runs,) arrays (governed_pre_run_pulses) step through the same operations. One
# run's t and speeds stay numpy scalars, so its loop costs what a scalar loop does ((1,) arrays
# cost ~6x: each step's array overhead).

def governed_sample_times(omega_f, rotor_speed_effect: dict, phase_rad, total: int, n: int):
    """(Omega_k, dt_k, t_k) of a flight's first `total` samples from its start, each (total,)
    for one run's floats or (runs, total) for (runs,) arrays: the samples are phase-locked to
    the tacho, a fixed azimuth step 2 pi / N, so sample interval k is dt_k = 2 pi / (N Omega_k),
    Omega_k the governor's speed at the interval's start, held over it (E16's sample clock)."""
    d_psi = 2.0 * np.pi / n
    omega_k = np.empty((total,) + np.shape(omega_f))   # sample-major: a step's store is [k]
    t = np.zeros(np.shape(omega_f))[()]                # one run: a numpy scalar
    for k in range(total):
        omega_k[k] = governor_speed(omega_f, rotor_speed_effect, t, phase_rad)
        t = t + d_psi / omega_k[k]
    dt_k = d_psi / omega_k
    # the loop's t at each sample's start: cumsum adds the intervals in the loop's order
    t_k = np.concatenate([np.zeros((1,) + np.shape(omega_f)), np.cumsum(dt_k, axis=0)[:-1]])
    return omega_k.T, dt_k.T, t_k.T


def governed_tacho_history(omega_f, rotor_speed_effect: dict, phase_rad, n: int,
                           revs: int) -> np.ndarray:
    """The `revs` tacho pulse times before the flight's start t = 0 (a pulse), increasing,
    negative [s], (revs,) for one run's floats or (runs, revs) for (runs,) arrays: the azimuth
    integrated back in time at the governor's speed, N steps a revolution, each step's speed at
    its start (found by one fixed-point iteration from the speed at its end)."""
    d_psi = 2.0 * np.pi / n
    pulses = np.empty(np.shape(omega_f) + (revs,))
    t = np.zeros(np.shape(omega_f))[()]
    for r in range(revs):
        for _ in range(n):
            guess = t - d_psi / governor_speed(omega_f, rotor_speed_effect, t, phase_rad)
            t = t - d_psi / governor_speed(omega_f, rotor_speed_effect, guess, phase_rad)
        pulses[..., revs - 1 - r] = t
    return pulses


def tacho_history(omega_f: float, fidelity: Fidelity, phase_rad: float, n: int,
                  revs: int = TACHO_HISTORY_REVS) -> np.ndarray:
    """The `revs` tacho pulse times before a flight's start t = 0 (a pulse), increasing,
    negative [s], of one run: governed_tacho_history's with the governor on."""
    if not fidelity.on('rotor_speed'):
        return -(2.0 * np.pi / omega_f) * np.arange(revs, 0, -1)
    return governed_tacho_history(float(omega_f), fidelity['rotor_speed'], float(phase_rad),
                                  int(n), int(revs))


def _speed_over_flight(omega_f, fidelity, phase_rad, total, n):
    """(Omega_k, dt_k, t_start_k) of a flight's samples from its start: Omega_k held over
    sample interval k, dt_k = 2 pi / (N Omega_k), t_start_k the sample times (one run:
    governed_sample_times' with the governor on)."""
    d_psi = 2.0 * np.pi / n
    if not fidelity.on('rotor_speed'):
        dt = d_psi / omega_f
        return np.full(total, omega_f), np.full(total, dt), np.arange(total) * dt   # as integrate()
    return governed_sample_times(float(omega_f), fidelity['rotor_speed'], float(phase_rad),
                                 int(total), int(n))


def governor_phase(run_seed, run) -> float:
    """The phase of the governor's oscillation at a run's start [rad], the run's own: a single
    run is one acquisition, at its own moment of the flight, so runs of one flight condition
    do not share a rotor-speed profile (a shared one made every flight's runs alike: a
    calibration's 30 healthy runs saw 3 speed profiles)."""
    return 2 * np.pi * np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        [int(run_seed), int(run), 0x13C3]))).uniform()


def pre_run_pulses(omega_f, fidelity, phase_rad, n_settle, n) -> np.ndarray:
    """The tacho pulses before one run, relative to its first sample [s], increasing: the
    rotor's history before the flight (tacho_history) and the settle revolutions'."""
    _, _, t_start = _speed_over_flight(omega_f, fidelity, phase_rad, n_settle + 1, n)
    return _relative_to_run(tacho_history(omega_f, fidelity, phase_rad, n), t_start, n_settle, n)


def _relative_to_run(history, t_start, n_settle, n):
    """The pulses before a run (or runs) from the flight's history pulses (..., revs) and its
    first sample times t_start (..., n_settle + 1): the history, then a pulse every N settle
    samples, all relative to the run's first sample, t_start[..., n_settle]."""
    return (np.concatenate([history, t_start[..., :n_settle:n]], axis=-1)
            - t_start[..., n_settle, None])


def flight_params(params, fidelity: Fidelity, aircraft: int, flight: int):
    """The parameters of flight `flight` of an aircraft (flight condition and rotor-speed droop);
    the base parameters when neither effect is on."""
    gen = aircraft_generator(aircraft, _AC_FLIGHT + flight)
    u = gen.uniform(-1.0, 1.0, 3)
    changes = {}
    speed = params.flight_speed
    if fidelity.on('flight_condition'):
        fc = fidelity['flight_condition']
        changes['fuselage_mass'] = params.fuselage_mass * (1.0 + fc['gross_weight'] * u[0])
        speed = speed * (1.0 + fc['advance_ratio'] * u[1])
    omega = params.rotor_speed
    if fidelity.on('rotor_speed'):
        omega = omega * (1.0 + fidelity['rotor_speed']['droop'] * u[2])
        changes['rotor_speed'] = omega
    if changes or speed != params.flight_speed:
        changes['advance_ratio'] = speed / (omega * params.radius)   # the pilot holds airspeed
    return params.replace(**changes) if changes else params


def aircraft_blades(params, fidelity: Fidelity, aircraft: int):
    """Per-blade factors (dict name -> (2,)) and the track pitch offsets (2,) [rad] of the as-built
    rotor of an aircraft: the same aircraft seed gives the same draw."""
    tol = fidelity['tolerances']
    gen = aircraft_generator(aircraft, _AC_TOLERANCE)
    factors = {name: 1.0 + _uniform(gen, tol[key], 2) for name, key in
               (('mass_per_length', 'mass'), ('pitch_link_stiffness', 'pitch_link_stiffness'),
                ('lag_damping', 'lag_damping'), ('pitch_damping', 'pitch_damping'))}
    track = _uniform(gen, tol['track_tip_mm'] * 1e-3, 2)
    # collective-to-coning: d beta_0 = (gamma / 8) d theta (Johnson, Helicopter Theory 5.4),
    # tip track = L d beta_0
    d_theta = 8.0 * track / (params.lock_number * params.blade_length)
    return factors, d_theta


def _fly_flight(params_f, fault, sensors, fidelity, blade, w, gust, n_settle, n_samples, n,
                phase_rad, method=None, segments=None):
    """Integrate one flight's runs (B): returns clean (B, n_samples, m), t (n_samples,).

    method: 'kernel' (fast_eom.fly: every run flown to its end in one numba call, the effects'
    per-sample inputs prepared here as arrays) or 'loop' (the Python loop over samples, the
    reference); both compute the same, the kernel to rounding (bit for bit with the effects
    off or without dynamic inflow). None: the kernel where the rotor has one.
    segments: a fault that starts during the run (rigid/onset.py): [(first run sample, the
    segment's Fault or None, its blade dict)], flown one after the other by the kernel, each
    with its own trim's controls and inflow from where the last one ended (the dynamic-inflow
    perturbation restarts from 0 at a segment's start: the kernel does not carry it over)."""
    rotor, trim = trimmed_rotor(params_f, fault, n)
    rotor = copy.copy(rotor)
    nb = w.shape[0]
    x = np.repeat(trim.orbit[:1], nb, axis=0)
    controls = np.repeat(trim.controls[None], nb, axis=0)
    alpha_s = controls[:, 3].copy()
    omega_f = params_f.rotor_speed
    d_psi = 2.0 * np.pi / n
    substeps = default_substeps(n)
    total = n_settle + n_samples
    # rotor speed over the flight: Omega_k, held over sample interval k
    omega_k, dt_k, t_start = _speed_over_flight(omega_f, fidelity, phase_rad, total, n)
    if fidelity.on('rotor_speed'):
        omega_dot = np.gradient(omega_k, np.cumsum(dt_k) - dt_k)
        euler = lag_euler_inertia(params_f, blade['mass_per_length'])  # (B, 2): per Omega'
    varying_speed = fidelity.on('rotor_speed')
    inject = fidelity.on('dynamic_inflow') or fidelity.on('turbulence') or varying_speed
    if inject:
        lam0, kx, ky = (np.broadcast_to(v, (nb,)).astype(float)
                        for v in aero.momentum_inflow(params_f, rotor.thrust_coefficient, alpha_s))
        base = np.stack([lam0, lam0 * ky, lam0 * kx], axis=1)   # (lambda_0, lambda_s, lambda_c)
        d_lam = np.zeros((nb, 3))
        if fidelity.on('dynamic_inflow'):
            mu = params_f.advance_ratio * float(np.cos(trim.controls[3]))
            lam_i = float(lam0[0])
            lam_total = params_f.advance_ratio * float(np.sin(trim.controls[3])) + lam_i
            e_step, g_step = inflow_step(*pitt_peters_matrices(mu, lam_total, lam_i), d_psi)
            g_step = fidelity['dynamic_inflow']['load_gain'] * g_step
            p = params_f
            q_force = p.air_density * np.pi * p.radius ** 2 * p.tip_speed ** 2
            mean = trim.mean_wrench
    if method is None:
        method = 'kernel' if rotor.can_fly else 'loop'
    if method not in INTEGRATION_METHODS:
        raise ValueError(f'method = {method!r}: use one of {INTEGRATION_METHODS}')
    if method == 'kernel':
        from . import fast_eom  # can_fly: numba is there
        # the loop's per-sample inputs as arrays, each element computed as the loop computes it
        w_eff = w.copy()
        par_s = None
        if varying_speed:
            for blade_i, lag_input in enumerate(LAG_MOMENT_INPUTS):
                w_eff[:, :, lag_input] += omega_dot[None, :] * euler[:, blade_i, None]
            # the loop's params_f.replace(rotor_speed=Omega_k, advance_ratio=V / (Omega_k R))
            # per sample gives these three entries (RotorParams' properties: tip_speed =
            # Omega R, flight_speed = advance_ratio tip_speed), computed here as those
            # properties compute them, on every sample at once (a per-sample loop setting a
            # copy's fields was 13 % of a 50-revolution cell's truth)
            par_s = np.repeat(fast_eom.pack_parameters(rotor)[None], total, axis=0)
            tip_speed_k = omega_k * params_f.radius
            advance_ratio_k = params_f.flight_speed / (omega_k * params_f.radius)
            par_s[:, fast_eom.P_OMEGA] = omega_k
            par_s[:, fast_eom.P_TIP_SPEED] = tip_speed_k
            par_s[:, fast_eom.P_FLIGHT_SPEED] = advance_ratio_k * tip_speed_k
            t_eff = (np.arange(total) % n) * d_psi / omega_k
        else:
            k_az = np.arange(total)
            t_eff = np.where(k_az >= n_settle, k_az - n_settle, k_az) * dt_k
        injection = None
        if inject:
            injection = {'base': base, 'gust': gust, 'ratio': omega_f / omega_k, 'dynamic': (
                (e_step, g_step, mean, q_force, p.radius) if fidelity.on('dynamic_inflow') else None)}
        if segments is not None:
            clean = _fly_segments(params_f, segments, sensors, fidelity, x, t_eff, dt_k, w_eff,
                                  par_s, gust, omega_f / omega_k, n_settle, n_samples, n,
                                  substeps, inject)
            t = t_start[n_settle:] - t_start[n_settle] if n_settle else t_start
            return clean, t
        _, snap = rotor.fly(x, t_eff, dt_k, controls, substeps=substeps, noise=w_eff,
                            blade=blade, keep_from=n_settle, store_states=False,
                            par_per_sample=par_s, injection=injection)
        clean = sensors.measure(snap)
        clean = clean.reshape((nb, n_samples) + clean.shape[1:])
        t = t_start[n_settle:] - t_start[n_settle] if n_settle else t_start
        return clean, t
    if segments is not None:
        raise ValueError("a fault onset is flown by the kernel (method 'kernel'), not 'loop'")
    clean = None
    for k in range(total):
        if varying_speed:
            omega = omega_k[k]
            rotor.params = params_f.replace(rotor_speed=omega,
                                            advance_ratio=params_f.flight_speed / (omega * params_f.radius))
        w_k = None if w is None else w[:, k].copy()
        if varying_speed:
            for blade_i, lag_input in enumerate(LAG_MOMENT_INPUTS):
                w_k[:, lag_input] += omega_dot[k] * euler[:, blade_i]
        if inject:
            lam = base + d_lam
            if gust is not None:
                lam = lam + gust[:, k]
            lam = lam * (omega_f / omega_k[k])     # induced velocity, not its ratio, is held
            rotor._inflow_cache = (alpha_s, lam[:, 0], lam[:, 2] / lam[:, 0], lam[:, 1] / lam[:, 0])
        if varying_speed:   # the kernel's azimuth is Omega t: the sample's azimuth 2 pi k / N
            t_eff = np.full(nb, (k % n) * d_psi / omega_k[k])
        else:               # as integrate(): t = k dt, restarted after the whole settle revolutions
            t_eff = np.full(nb, (k - n_settle if k >= n_settle else k) * dt_k[k])
        record = k >= n_settle
        need_snap = record or (inject and fidelity.on('dynamic_inflow'))
        if need_snap:
            x, snap = rk4_interval(rotor, x, t_eff, dt_k[k], controls, w_k, blade, substeps,
                                   snapshot=True)
        else:
            x = rk4_interval(rotor, x, t_eff, dt_k[k], controls, w_k, blade, substeps)
        if record:
            value = sensors.measure(snap)
            if clean is None:
                clean = np.empty((nb, n_samples) + value.shape[1:])
            clean[:, k - n_settle] = value
        if inject and fidelity.on('dynamic_inflow'):
            d = snap['hub_wrench'] - mean
            loads = np.stack([d[:, 2] / q_force, -d[:, 3] / (q_force * p.radius),
                              d[:, 4] / (q_force * p.radius)], axis=1)
            d_lam = d_lam @ e_step.T + loads @ g_step.T
    t = t_start[n_settle:] - t_start[n_settle] if n_settle else t_start
    return clean, t


def _fly_segments(params_f, segments, sensors, fidelity, x, t_eff, dt_k, w_eff, par_s, gust,
                  ratio, n_settle, n_samples, n, substeps, inject):
    """_fly_flight's kernel flight of a fault that starts during the run: the segments of
    constant blade one after the other (see _fly_flight), clean (B, n_samples, m)."""
    nb = x.shape[0]
    starts = [0] + [n_settle + k0 for k0, _, _ in segments[1:]]
    stops = starts[1:] + [n_settle + n_samples]
    pieces = []
    for (_, seg_fault, seg_blade), a, b in zip(segments, starts, stops):
        rotor, trim = trimmed_rotor(params_f, seg_fault, n)
        controls = np.repeat(trim.controls[None], nb, axis=0)
        injection = None
        if inject:
            alpha_s = controls[:, 3].copy()
            lam0, kx, ky = (np.broadcast_to(v, (nb,)).astype(float) for v in
                            aero.momentum_inflow(params_f, rotor.thrust_coefficient, alpha_s))
            dynamic = None
            if fidelity.on('dynamic_inflow'):
                mu = params_f.advance_ratio * float(np.cos(trim.controls[3]))
                lam_i = float(lam0[0])
                lam_total = params_f.advance_ratio * float(np.sin(trim.controls[3])) + lam_i
                e_step, g_step = inflow_step(*pitt_peters_matrices(mu, lam_total, lam_i),
                                             2.0 * np.pi / n)
                g_step = fidelity['dynamic_inflow']['load_gain'] * g_step
                p = params_f
                q_force = p.air_density * np.pi * p.radius ** 2 * p.tip_speed ** 2
                dynamic = (e_step, g_step, trim.mean_wrench, q_force, p.radius)
            injection = {'base': np.stack([lam0, lam0 * ky, lam0 * kx], axis=1),
                         'gust': None if gust is None else gust[:, a:b],
                         'ratio': ratio[a:b], 'dynamic': dynamic}
        x, snap = rotor.fly(x, t_eff[a:b], dt_k[a:b], controls, substeps=substeps,
                            noise=w_eff[:, a:b], blade=seg_blade,
                            keep_from=max(n_settle - a, 0), store_states=False,
                            par_per_sample=None if par_s is None else par_s[a:b],
                            injection=injection)
        value = sensors.measure(snap)
        pieces.append(value.reshape((nb, b - max(a, n_settle)) + value.shape[1:]))
    return np.concatenate(pieces, axis=1)


def run_fault_changes(fault, fidelity: Fidelity, aircraft, seed, first_run, n_runs,
                      run_changes=None) -> np.ndarray:
    """(runs,) the fault change c (faults.fault_change) each run's blade has: the fault's own
    (or run_changes, a fault growing between flights: campaign.py), times 1 + spread U(-1, 1)
    per run with the `severity_spread` effect on, from the aircraft's run streams."""
    c = np.full(n_runs, fault_change(fault)) if run_changes is None else \
        np.asarray(run_changes, dtype=float).reshape(n_runs)
    if fidelity.on('severity_spread'):
        run_seed = aircraft_run_seed(seed, aircraft)
        gs = run_effect_generators(run_seed, n_runs, first_run, _RUN_SEVERITY)
        u = np.array([g.uniform(-1.0, 1.0) for g in gs])
        c = c * (1.0 + fidelity['severity_spread']['spread'] * u)
    return c


def simulate_realistic(params, fault, sensors, fidelity: Fidelity, *, aircraft=0, n_runs=1,
                       n_revs=5, samples_per_rev=128, seed=0, first_run=0, settle_revs=None,
                       process_noise=True, method=None, flights=None,
                       run_changes=None, onset=None) -> TruthRecord:
    """simulate_truth with the effects of `fidelity` on (see the module docstring).
    method: _fly_flight's ('kernel', 'loop' or None); flights: simulate_truth's FlightCache
    (the flights of every sensor group; the sensors' own errors are applied per call).
    onset: a rigid/onset.FaultOnset, the fault starting during the run (its blade, with every
    per-run effect, is the undamaged one's before it)."""
    n = samples_per_rev
    n_samples = n_revs * n
    # every run-to-run draw (noise, gusts, damper temperatures, severities, outliers, jitter) is
    # the aircraft's own: aircraft flown with the same seed must not share them (fidelity.py)
    run_seed = seed if fidelity.ideal else aircraft_run_seed(seed, aircraft)
    gens = run_generators(run_seed, n_runs, first_run)
    rotor0, _ = trimmed_rotor(params, fault, n)
    sigma_w = rotor0.noise_sigma if process_noise else np.zeros_like(rotor0.noise_sigma)
    # the base draws, in the order of simulate_truth (process noise, then sensor noise)
    w = np.stack([g.standard_normal((n_samples, sigma_w.size)) for g in gens]) * sigma_w
    v = np.stack([g.standard_normal((n_samples, len(sensors.channels))) for g in gens]) * sensors.sigma

    key = None
    if flights is not None:
        key = flights.key('rigid-realistic', dataclasses.asdict(params),
                          None if fault is None else dataclasses.asdict(fault), fidelity.as_dict(),
                          aircraft, n_runs, n_revs, n, seed, first_run, settle_revs, process_noise,
                          None if run_changes is None else np.asarray(run_changes, float).tolist(),
                          *(() if onset is None else (onset.as_dict(),)))
        hit = flights.get(key)
        if hit is not None:
            return _with_flight_states(
                _measured(hit[0][..., channel_index(sensors)], hit[1].copy(), v, sensors,
                          fidelity, aircraft, seed, run_seed, first_run, n,
                          _tacho_before_runs(params, fidelity, aircraft, seed, first_run,
                                             n_runs, settle_revs, n)),
                params, fidelity, aircraft, run_seed, first_run)
    measured = sensors if flights is None else ALL_GROUPS

    n_settle = _settle_samples(fidelity, settle_revs, n)
    total = n_settle + n_samples

    # per-run blade parameters (B, 2)
    blade = {k: np.repeat(val[None, :], n_runs, axis=0).astype(float) for k, val in rotor0.blade.items()}
    track = np.zeros(2)
    if fidelity.on('tolerances'):
        factors, track = aircraft_blades(params, fidelity, aircraft)
        for name, f in factors.items():
            blade[name] = blade[name] * f[None, :]
    if fidelity.on('damper_temperature'):
        dt_cfg = fidelity['damper_temperature']
        gt = run_effect_generators(run_seed, n_runs, first_run, _RUN_TEMPERATURE)
        # offset_c (optional, not in the YAML): the flights' mean damper temperature off the
        # design point (study case 9: calibrated at one temperature, flown at another)
        d_temp = (dt_cfg.get('offset_c', 0.0)
                  + np.array([g.uniform(-1.0, 1.0) for g in gt]) * dt_cfg['temperature_range_c'])
        blade['lag_damping'] = blade['lag_damping'] * np.maximum(
            1.0 - dt_cfg['damping_per_degree'] * d_temp, 0.05)[:, None]
    c_run = None
    if fault is not None and (fidelity.on('severity_spread') or run_changes is not None):
        c_run = run_fault_changes(fault, fidelity, aircraft, seed, first_run, n_runs,
                                  run_changes)
        f_run = change_factor(fault.name, c_run)
        blade[fault.parameter][:, fault.blade] *= f_run / fault.factor()

    w_full = np.zeros((n_runs, total, sigma_w.size))
    w_full[:, n_settle:] = w
    # a fault that starts during the run: [(first sample, the segment's fault, (runs,) its
    # blade's factor on the run's full fault)]: the segment's change is its fraction of the
    # run's own (the severity spread's included); the first segment's fault is the one
    # _fly_flight starts from
    onset_segments = None
    if onset is not None:
        dt_nominal = 2.0 * np.pi / (n * params.rotor_speed)
        onset.check_run(n_samples * dt_nominal, fault)
        full = np.full(n_runs, fault_change(fault)) if c_run is None else c_run
        onset_segments = []
        for k0, f in onset.segments(fault, n_samples, dt_nominal, n):
            fraction = 0.0 if f is None else fault_change(f) / fault_change(fault)
            onset_segments.append((k0, f, change_factor(fault.name, fraction * full)
                                   / change_factor(fault.name, full)))
    if fidelity.on('tolerances'):
        k_pitch = blade['pitch_link_stiffness'] * params.pitch_horn_arm ** 2
        # the link's preload moment follows its stiffness: the segment's with an onset
        link = None
        if onset_segments is not None and fault.parameter == 'pitch_link_stiffness':
            link = np.ones((n_runs, total))
            for k0, _, ratio in onset_segments:
                link[:, (n_settle + k0) if k0 else 0:] = ratio[:, None]
        for blade_i, column in ((0, 2), (1, 5)):
            load = (k_pitch[:, blade_i] * track[blade_i])[:, None]
            w_full[:, :, column] += load if link is None or fault.blade != blade_i else load * link

    flight_of_run = _flight_of_runs(fidelity, first_run, n_runs)
    n_flights = int(flight_of_run.max()) + 1 if n_runs else 1
    clean = np.empty((n_runs, n_samples, len(measured.channels)))
    t_run = np.empty((n_runs, n_samples))
    for flight in range(n_flights):
        runs = np.flatnonzero(flight_of_run == flight)
        if runs.size == 0:
            continue
        params_f = flight_params(params, fidelity, aircraft, flight)
        gust = None
        if fidelity.on('turbulence'):
            gust = _gusts(params_f, fidelity, run_seed, first_run, runs, total, n)
        # a varying rotor speed: each run its own governor phase, so each run a kernel call
        # of its own (the kernel's per-sample parameters are shared by the runs it flies)
        groups = [runs[i:i + 1] for i in range(runs.size)] if fidelity.on('rotor_speed') else [runs]
        for group in groups:
            phase = governor_phase(run_seed, first_run + int(group[0]))
            sub_blade = {k: val[group] for k, val in blade.items()}
            sub_gust = None if gust is None else gust[np.searchsorted(runs, group)]
            segments = None
            if onset_segments is not None:
                segments = []
                for k0, seg_fault, ratio in onset_segments:
                    seg_blade = {k: val.copy() for k, val in sub_blade.items()}
                    seg_blade[fault.parameter][:, fault.blade] *= ratio[group]
                    segments.append((k0, seg_fault, seg_blade))
                # the settle revolutions and the Euler lag loads: the first segment's blade
                sub_blade = segments[0][2]
            c, t = _fly_flight(params_f, fault if segments is None else segments[0][1],
                               measured, fidelity, sub_blade, w_full[group], sub_gust, n_settle,
                               n_samples, n, phase, method, segments)
            clean[group] = c
            t_run[group] = t[None, :]

    if flights is not None:
        flights.put(key, clean, t_run)
        clean = clean[..., channel_index(sensors)]
        t_run = t_run.copy()
    return _with_flight_states(
        _measured(clean, t_run, v, sensors, fidelity, aircraft, seed, run_seed, first_run, n,
                  _tacho_before_runs(params, fidelity, aircraft, seed, first_run, n_runs,
                                     settle_revs, n)),
        params, fidelity, aircraft, run_seed, first_run)


# Revolutions flown before each run where an effect leaves the trim (the run starts on the
# trimmed orbit, not on the off-trim rotor's own response). 2 settle the flap and pitch modes.
# A rotor speed off the trim's and changing leaves the lightly damped lag mode ringing: its
# transient decays by about 0.7 per revolution and, after 2 settle revolutions, put 1.1-1.5
# sensor sigmas of error per revolution on hub_mz through the whole 5-revolution run (measured:
# the noise-free rotor-speed truth against the filter's linear response to the exact speed,
# aircraft 61). After 10 it is 0.15 of that, which a rotor that has been flying does not have
# either; the filter's own start then dominates.
SETTLE_REVS = 2
SETTLE_REVS_VARYING_SPEED = 10


def _settle_samples(fidelity, settle_revs, n) -> int:
    """Samples flown before each run (SETTLE_REVS, or settle_revs) where an effect leaves the
    trim."""
    off_trim = any(fidelity.on(e) for e in ('tolerances', 'damper_temperature', 'severity_spread',
                                            'dynamic_inflow', 'turbulence', 'rotor_speed'))
    if settle_revs is None:
        settle_revs = SETTLE_REVS_VARYING_SPEED if fidelity.on('rotor_speed') else SETTLE_REVS
    return settle_revs * n if off_trim else 0


def _flight_of_runs(fidelity, first_run, n_runs) -> np.ndarray:
    """The flight (condition) each run is flown in: the aircraft's flights in turn."""
    n_flights = fidelity['flight_condition']['flights'] if (
        fidelity.on('flight_condition') or fidelity.on('rotor_speed')) else 1
    return (first_run + np.arange(n_runs)) % n_flights


def _tacho_before_runs(params, fidelity, aircraft, seed, first_run, n_runs, settle_revs, n):
    """(runs, TACHO_HISTORY_REVS + settle revolutions) tacho pulses before each run [s]."""
    n_settle = _settle_samples(fidelity, settle_revs, n)
    flight_of_run = _flight_of_runs(fidelity, first_run, n_runs)
    run_seed = seed if fidelity.ideal else aircraft_run_seed(seed, aircraft)
    speed = {f: flight_params(params, fidelity, aircraft, f).rotor_speed
             for f in np.unique(flight_of_run).tolist()}
    omega = [speed[f] for f in flight_of_run.tolist()]
    phases = [governor_phase(run_seed, first_run + i) for i in range(n_runs)]
    if not fidelity.on('rotor_speed'):
        return np.stack([pre_run_pulses(w, fidelity, p, n_settle, n) for w, p in zip(omega, phases)])
    return governed_pre_run_pulses(omega, fidelity, phases, n_settle, n)


# pre-run pulses of governed runs already computed, (omega_f, oscillation, oscillation_hz,
# phase, settle samples, N) -> pulses: every cell of a truth group (sensor sets, banks, the
# classical detector and the calibrations) asks for the same runs' pulses again
_PRE_RUN_PULSES: collections.OrderedDict = collections.OrderedDict()
_PRE_RUN_PULSES_MAX = 8192      # runs (~1.4 kB each at 160 + 10 revolutions)


def governed_pre_run_pulses(omega_f, fidelity: Fidelity, phases, n_settle: int, n: int) -> np.ndarray:
    """(runs, TACHO_HISTORY_REVS + settle revolutions) pre_run_pulses of runs with the
    governor's oscillation (the `rotor_speed` effect), run i at flight speed omega_f[i] and
    phase phases[i]: bit for bit each run's pre_run_pulses (the same functions, on arrays of
    runs instead of one run's scalars: 160 revolutions of 2 N sequential steps a run were 60 %
    of a study cell's time), and runs asked for before are read back."""
    rs = fidelity['rotor_speed']
    keys = [(float(w), float(rs['oscillation']), float(rs['oscillation_hz']), float(p),
             int(n_settle), int(n)) for w, p in zip(omega_f, phases)]
    out = np.empty((len(keys), TACHO_HISTORY_REVS + len(range(0, int(n_settle), int(n)))))
    missing = []
    for i, k in enumerate(keys):
        if k in _PRE_RUN_PULSES:
            out[i] = _PRE_RUN_PULSES[k]
            _PRE_RUN_PULSES.move_to_end(k)
        else:
            missing.append(i)
    if missing:
        omega = np.array([keys[i][0] for i in missing])
        phase = np.array([keys[i][3] for i in missing])
        out[missing] = _governed_pre_run_pulses(omega, fidelity, phase, n_settle, n)
        for i in missing:
            row = out[i].copy()
            row.flags.writeable = False
            _PRE_RUN_PULSES[keys[i]] = row
            while len(_PRE_RUN_PULSES) > _PRE_RUN_PULSES_MAX:
                _PRE_RUN_PULSES.popitem(last=False)
    return out


def _governed_pre_run_pulses(omega_f, fidelity, phase_rad, n_settle, n) -> np.ndarray:
    """pre_run_pulses of (runs,) arrays of runs (omega_f, phase_rad), the governor on: one
    run's law (governed_sample_times, governed_tacho_history), each step on every run at once."""
    rs = fidelity['rotor_speed']
    _, _, t_start = governed_sample_times(omega_f, rs, phase_rad, n_settle + 1, n)
    history = governed_tacho_history(omega_f, rs, phase_rad, n, TACHO_HISTORY_REVS)
    return _relative_to_run(history, t_start, n_settle, n)


def _with_flight_states(rec, params, fidelity, aircraft, run_seed, first_run) -> TruthRecord:
    """The record with each run's flight state as a HUMS measures it (flight_state.py): its
    flight's airspeed and gross weight, their sensor errors from the aircraft's streams."""
    flight_of_run = _flight_of_runs(fidelity, first_run, rec.z.shape[0])
    per_flight = {f: flight_params(params, fidelity, aircraft, f)
                  for f in np.unique(flight_of_run).tolist()}
    states = measured_flight_states([per_flight[f] for f in flight_of_run.tolist()], fidelity,
                                    aircraft=aircraft, run_seed=run_seed, first_run=first_run)
    return dataclasses.replace(rec, flight_condition=flight_of_run, **states)


def _measured(clean, t_run, v, sensors, fidelity, aircraft, seed, run_seed, first_run,
              n, tacho_before) -> TruthRecord:
    """The record of the flown runs' noise-free channels: the installed sensors' errors (the
    `sensors` effect, their per-run draws from the aircraft's run seed) and the noise added;
    the record names the caller's seed."""
    if fidelity.on('sensors'):
        clean, v = apply_sensor_effects(clean, v, t_run, sensors, fidelity, aircraft=aircraft,
                                        seed=run_seed, first_run=first_run)
    k = np.arange(clean.shape[1])
    return TruthRecord(clean + v, clean, k % n, t_run[0].copy(), sensors.channels, n,
                       (int(seed), int(first_run)), t_run_s=t_run, tacho_before_s=tacho_before)


def _gusts(params_f, fidelity, seed, first_run, runs, total, n):
    """Per run (len(runs), total, 3): the gust's (lambda_0, lambda_s, lambda_c) at each sample.

    The Dryden vertical gust is a frozen field carried over the disk at the flight speed; the
    rotor sees its linear fit over the disk area (E17, disk_inflow_weights): its mean and its
    fore-aft slope, each at sample k from the field within R / V ahead of and behind the hub
    (the field is drawn over the run and that margin). The fit's slope follows the local
    gradient w' R / V of a gust long against the disk and averages out the gusts shorter than
    it: the local gradient of a Dryden gust sampled N times per revolution (the earlier truth)
    is white up to the sampling frequency, its variance grew with N and was 5x the mean's at
    100 ft, 97 % of it above 1/rev: forcing that no disk of finite size feels."""
    cfg = fidelity['turbulence']
    sigma_w, l_w, _, _ = dryden_low_altitude(cfg['w20_knots'], cfg['altitude_ft'])
    speed = params_f.flight_speed
    dt = 2.0 * np.pi / (params_f.rotor_speed * n)
    offsets, w_mean, w_slope = disk_inflow_weights(params_f.radius, speed, dt)
    margin = int(offsets[-1])
    gens = run_effect_generators(seed, int(runs.max()) + 1, first_run, _RUN_GUST)
    white = np.stack([gens[i].standard_normal((total + 2 * margin + 1, 2)) for i in runs])
    w_g = dryden_vertical_gust(white, dt, sigma_w, l_w, speed)   # up +, (B, total + 2 margin)
    tip = params_f.tip_speed
    out = np.zeros((len(runs), total, 3))
    # sample k of the run is the field's k + margin; correlation picks w_g[k + margin + j]
    for i in range(len(runs)):
        out[i, :, 0] = -np.correlate(w_g[i], w_mean, mode='valid') / tip
        out[i, :, 2] = np.correlate(w_g[i], w_slope, mode='valid') / tip
    return out
