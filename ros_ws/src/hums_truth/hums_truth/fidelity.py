"""Truth fidelity: the effects that make the truth differ from the filters' model (issue 13).

The filters' models are the trimmed, linearized articulated rotor of data/articulated.yaml with
quasi-steady Drees inflow, exact blade properties, a constant rotor speed, white held loads and
ideal Gaussian sensors. The effects below change only the truth (rigid/realistic.py flies them);
the filters stay as they are. Each effect is a block of the `truth_fidelity:` section of the
parameter file, with its magnitudes, their sources and their validity ranges (_RANGES); a truth
is named by a spec (`truth_spec`):

    ideal                     every effect off: today's truth, bit for bit
    realistic                 every effect on, at the file's magnitudes
    ENVIRONMENT               an acquisition environment (ENVIRONMENTS): every effect on, or
                              every one but the turbulence, at a named turbulence level
    EFFECT[,EFFECT...]        the named effects on (e.g. dynamic_inflow or tolerances,sensors)

Random draws come from streams of their own, so turning one effect on leaves every other draw
(process and sensor noise of each run, the other effects) unchanged:
    per aircraft (as-built tolerances, sensor calibration, the flight conditions): the
        `aircraft` seed, SeedSequence([aircraft, TAG, ...]);
    per run (process and sensor noise, damper temperature, severity, gusts, outliers, jitter):
        the aircraft's own run seed s_a = aircraft_run_seed(seed, aircraft), the runs' noise
        from SeedSequence([s_a, run]) as the ideal truth's from [seed, run], the effects' from
        SeedSequence([s_a, run, TAG, item]). Two aircraft flown with the same seed therefore do
        not fly the same gusts, damper temperatures and noise; a non-ideal truth of aircraft a
        at seed s draws the process and sensor noise of the ideal truth at seed s_a. The ideal
        truth (no aircraft in it) keeps its seed.
"""
from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from .params import ParameterError

EFFECTS = ('dynamic_inflow', 'tolerances', 'damper_temperature', 'rotor_speed', 'turbulence',
           'sensors', 'flight_condition', 'severity_spread')
# Acquisition environments: named truths, each the realistic truth in one atmosphere. Their
# turbulence is MIL-F-8785C 3.7.3 low-altitude Dryden (MIL-HDBK-1797 Appendix R): sigma_w =
# 0.1 W20, L_w = h, with the wind at 20 ft W20 of MIL-F-8785C fig. 10: light 15 kt, moderate
# 30 kt, severe 45 kt. name -> (the effects on, magnitude overrides of the parameter file).
ENVIRONMENTS = {
    # every effect but the turbulence: the acquisition in still air
    'calm': (tuple(e for e in EFFECTS if e != 'turbulence'), {}),
    # light turbulence at 1000 ft (the top of the low-altitude model: L_w = 305 m, slow gusts)
    'light_1000ft': (EFFECTS, {'turbulence': {'w20_knots': 15.0, 'altitude_ft': 1000.0}}),
    # light turbulence at 100 ft (L_w = 30.5 m: the gusts change fastest across the disk): the
    # stress case; the packaged file's magnitudes, so `realistic` flies this too
    'light_100ft': (EFFECTS, {'turbulence': {'w20_knots': 15.0, 'altitude_ft': 100.0}}),
    # moderate turbulence at 100 ft
    'moderate': (EFFECTS, {'turbulence': {'w20_knots': 30.0, 'altitude_ft': 100.0}}),
}
PRESETS = ('ideal', 'realistic') + tuple(ENVIRONMENTS)

# (effect, key) -> (low, high): the documented range of every magnitude.
_RANGES = {
    ('dynamic_inflow', 'load_gain'): (0.0, 2.0),
    ('tolerances', 'mass'): (0.0, 0.02),
    ('tolerances', 'track_tip_mm'): (0.0, 20.0),
    ('tolerances', 'pitch_link_stiffness'): (0.0, 0.3),
    ('tolerances', 'lag_damping'): (0.0, 0.5),
    ('tolerances', 'pitch_damping'): (0.0, 0.8),
    ('damper_temperature', 'temperature_range_c'): (0.0, 60.0),
    ('damper_temperature', 'damping_per_degree'): (0.0, 0.03),
    ('rotor_speed', 'droop'): (0.0, 0.05),
    ('rotor_speed', 'oscillation'): (0.0, 0.05),
    ('rotor_speed', 'oscillation_hz'): (0.01, 5.0),
    ('turbulence', 'w20_knots'): (0.0, 90.0),
    ('turbulence', 'altitude_ft'): (10.0, 1000.0),
    ('sensors', 'scale_tip'): (0.0, 0.1),
    ('sensors', 'scale_hub'): (0.0, 0.2),
    ('sensors', 'scale_accel'): (0.0, 0.1),
    ('sensors', 'bias_sigmas'): (0.0, 5.0),
    ('sensors', 'outlier_probability'): (0.0, 0.05),
    ('sensors', 'outlier_sigmas'): (1.0, 100.0),
    ('sensors', 'jitter_s'): (0.0, 1.0e-4),
    ('flight_condition', 'gross_weight'): (0.0, 0.1),
    ('flight_condition', 'advance_ratio'): (0.0, 0.1),
    ('flight_condition', 'flights'): (1, 10),
    ('severity_spread', 'spread'): (0.0, 0.9),
}
_KEYS = {effect: tuple(k for e, k in _RANGES if e == effect) for effect in EFFECTS}


class FidelityError(ParameterError):
    """An unknown effect, an unknown key or a magnitude outside its documented range."""


@dataclass(frozen=True)
class Fidelity:
    """The truth's effects: which are on (`enabled`) and every effect's magnitudes."""

    magnitudes: dict                        # effect -> {key: value}
    enabled: frozenset = field(default_factory=frozenset)
    preset: str | None = None               # the ENVIRONMENTS name it was made from, if any

    def on(self, effect: str) -> bool:
        return effect in self.enabled

    def __getitem__(self, effect: str) -> dict:
        return self.magnitudes[effect]

    @property
    def ideal(self) -> bool:
        return not self.enabled

    @property
    def label(self) -> str:
        if self.preset is not None:
            return self.preset
        if not self.enabled:
            return 'ideal'
        if self.enabled == frozenset(EFFECTS):
            return 'realistic'
        return ','.join(e for e in EFFECTS if e in self.enabled)

    def with_effects(self, effects) -> Fidelity:
        return Fidelity(self.magnitudes, frozenset(effects))

    def as_dict(self) -> dict:
        out = {'enabled': [e for e in EFFECTS if e in self.enabled],
               'magnitudes': copy.deepcopy(self.magnitudes)}
        if self.preset is not None:
            out['preset'] = self.preset
        return out


def _validate(section: dict, source: str) -> dict:
    if not isinstance(section, dict):
        raise FidelityError(f'{source}: truth_fidelity must be a mapping of effects')
    unknown = set(section) - set(EFFECTS)
    if unknown:
        raise FidelityError(f'{source}: unknown truth_fidelity effect(s) {sorted(unknown)}; '
                            f'known: {", ".join(EFFECTS)}')
    out = {}
    for effect in EFFECTS:
        block = section.get(effect)
        if not isinstance(block, dict):
            raise FidelityError(f'{source}: truth_fidelity.{effect} missing or not a mapping')
        extra = set(block) - set(_KEYS[effect]) - {'enabled'}
        if extra:
            raise FidelityError(f'{source}: unknown key(s) truth_fidelity.{effect}.{sorted(extra)[0]}; '
                                f'known: {", ".join(_KEYS[effect])}')
        values = {}
        for key in _KEYS[effect]:
            name = f'truth_fidelity.{effect}.{key}'
            if key not in block:
                raise FidelityError(f'{source}: {name} missing')
            value = block[key]
            if isinstance(value, str):    # PyYAML reads 1.0e-3 without a sign as a string
                try:
                    value = float(value)
                except ValueError:
                    raise FidelityError(f'{name} = {value!r} is not a number') from None
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise FidelityError(f'{name} = {value!r} is not a number')
            low, high = _RANGES[(effect, key)]
            if not (np.isfinite(value) and low <= value <= high):
                raise FidelityError(f'{name} = {value!r} is outside its documented range [{low}, {high}]')
            values[key] = int(value) if isinstance(low, int) and isinstance(high, int) else float(value)
        if 'enabled' in block and not isinstance(block['enabled'], bool):
            raise FidelityError(f'truth_fidelity.{effect}.enabled = {block["enabled"]!r}: '
                                'use true or false')
        values['enabled'] = bool(block.get('enabled', False))
        out[effect] = values
    return out


def load_fidelity(path: str | Path | None = None) -> Fidelity:
    """The truth_fidelity section of the parameter file (default: the packaged articulated.yaml);
    its `enabled` flags give the enabled effects (all off in the packaged file: the ideal truth)."""
    if path is None:
        text = resources.files('hums_truth').joinpath('data/articulated.yaml').read_text()
    else:
        text = Path(path).read_text()
    magnitudes, enabled = _parsed(text, str(path or 'articulated.yaml'))
    return Fidelity(copy.deepcopy(magnitudes), enabled)  # the caller's own magnitudes


@functools.lru_cache(maxsize=32)
def _parsed(text: str, source: str) -> tuple:
    """The validated section of one file content: the file is read at every load, its parse
    kept (a study's cell keys and truths load it hundreds of times, 30 ms a parse)."""
    doc = yaml.safe_load(text) or {}
    if 'truth_fidelity' not in doc:
        raise FidelityError(f'{source}: no truth_fidelity section')
    magnitudes = _validate(doc['truth_fidelity'], source)
    enabled = frozenset(e for e in EFFECTS if magnitudes[e].pop('enabled'))
    return magnitudes, enabled


def truth_effects(spec: str) -> tuple:
    """A preset (`ideal`, `realistic`, an ENVIRONMENTS name) or comma-separated effect names ->
    the effects it turns on (no file read: cheap enough for a parameter check); FidelityError
    names a bad one and lists the known presets and effects."""
    known = f'presets {", ".join(PRESETS)}; or effect names, comma separated: {", ".join(EFFECTS)}'
    if not isinstance(spec, str) or not spec.strip():
        raise FidelityError(f'truth {spec!r}: use one of the {known}')
    names = [s.strip() for s in spec.split(',') if s.strip()]
    if names == ['ideal']:
        return ()
    if names == ['realistic']:
        return EFFECTS
    if len(names) == 1 and names[0] in ENVIRONMENTS:
        return ENVIRONMENTS[names[0]][0]
    unknown = [n for n in names if n not in EFFECTS]
    if unknown:
        what = 'a preset stands alone' if unknown[0] in PRESETS else 'unknown preset or effect'
        raise FidelityError(f'truth {unknown[0]!r}: {what}; use one of the {known}')
    return tuple(names)


def is_truth_spec(spec) -> bool:
    try:
        truth_effects(spec)
    except FidelityError:
        return False
    return True


def truth_spec(spec: str | None, path: str | Path | None = None) -> Fidelity:
    """A preset or comma-separated effect names (truth_effects) -> the Fidelity (magnitudes from
    the parameter file; an acquisition environment's overrides on top, validated like the file's,
    its name the label). None means the file's own `on` flags."""
    base = load_fidelity(path)
    if spec is None:
        return base
    effects = truth_effects(spec)
    name = spec.strip()
    if name not in ENVIRONMENTS:
        return base.with_effects(effects)
    magnitudes = copy.deepcopy(base.magnitudes)
    for effect, values in ENVIRONMENTS[name][1].items():
        for key, value in values.items():
            low, high = _RANGES[(effect, key)]
            if not low <= value <= high:      # a preset outside the documented range: a bug here
                raise FidelityError(f'preset {name}: truth_fidelity.{effect}.{key} = {value!r} '
                                    f'is outside its documented range [{low}, {high}]')
            magnitudes[effect][key] = value
    return Fidelity(magnitudes, frozenset(effects), preset=name)


# ------------------------------------------------------------------------------ random streams
TAG_AIRCRAFT, TAG_RUN = 0x13A1, 0x13B2


def aircraft_generator(aircraft: int, item: int) -> np.random.Generator:
    """Stream `item` of an aircraft: the same aircraft seed gives the same as-built draws."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        [int(aircraft), TAG_AIRCRAFT, int(item)])))


TAG_AIRCRAFT_RUNS = 0x13D4


def aircraft_run_seed(seed: int, aircraft: int) -> int:
    """The seed of an aircraft's runs (a non-ideal truth: every run-to-run draw is the aircraft's
    own), from the caller's seed and the aircraft seed; a 64-bit integer of SeedSequence."""
    entropy = np.random.SeedSequence([int(seed), int(aircraft), TAG_AIRCRAFT_RUNS])
    return int(entropy.generate_state(1, np.uint64)[0])


def run_effect_generators(seed: int, n_runs: int, first_run: int, item: int):
    """Per-run stream `item` of the effects, independent of the runs' process and sensor noise."""
    return [np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        [int(seed), first_run + i, TAG_RUN, int(item)]))) for i in range(n_runs)]


# ------------------------------------------------------------------------------ sensors
# The installed-sensor errors act on the sensor output only, so they apply to any truth (rigid
# and elastic alike). Streams: per aircraft item 2; per run items 4 (outliers) and 5 (jitter).
SENSOR_SCALE_KEY = {'tip': 'scale_tip', 'hub': 'scale_hub', 'accel': 'scale_accel'}
_AC_SENSOR, _RUN_OUTLIER, _RUN_JITTER = 2, 4, 5


def sensor_errors(sensors, fidelity: Fidelity, aircraft: int):
    """(scale (m,), bias (m,)) of an aircraft's installed sensors."""
    cfg = fidelity['sensors']
    gen = aircraft_generator(aircraft, _AC_SENSOR)
    m = len(sensors.channels)
    u = gen.uniform(-1.0, 1.0, (2, m))
    half = np.concatenate([np.full(6, cfg[SENSOR_SCALE_KEY[n]]) for n in sensors.names])
    return 1.0 + half * u[0], cfg['bias_sigmas'] * sensors.sigma * u[1]


def apply_sensor_effects(clean, noise, t_run, sensors, fidelity: Fidelity, *, aircraft, seed,
                         first_run):
    """(clean, noise) of runs (B, n, m) with the `sensors` effect: sample-time jitter
    z(t + delta) = z(t) + delta dz/dt (t_run (B, n) the sample times), then scale and bias, and
    the heavy tail (a fraction of the noise draws `outlier_sigmas` wider)."""
    cfg = fidelity['sensors']
    n_runs, n_samples = clean.shape[:2]
    if cfg['jitter_s'] > 0.0:
        gj = run_effect_generators(seed, n_runs, first_run, _RUN_JITTER)
        delta = np.stack([g.standard_normal(n_samples) for g in gj]) * cfg['jitter_s']
        rate = np.stack([np.gradient(clean[i], t_run[i], axis=0) for i in range(n_runs)])
        clean = clean + delta[..., None] * rate
    scale, bias = sensor_errors(sensors, fidelity, aircraft)
    clean = clean * scale + bias
    go = run_effect_generators(seed, n_runs, first_run, _RUN_OUTLIER)
    wide = np.stack([g.uniform(size=noise.shape[1:]) < cfg['outlier_probability'] for g in go])
    return clean, np.where(wide, noise * cfg['outlier_sigmas'], noise)


# ------------------------------------------------------------------------------ turbulence
def dryden_low_altitude(w20_knots: float, altitude_ft: float):
    """MIL-F-8785C 3.7.3 (MIL-HDBK-1797 App. R) low-altitude Dryden scales below 1000 ft:
    sigma_w = 0.1 W20, L_w = h, sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4,
    L_u = h / (0.177 + 0.000823 h)^1.2 (h in ft). Returns (sigma_w, L_w, sigma_u, L_u) in SI."""
    knot, foot = 0.514444, 0.3048
    sigma_w = 0.1 * w20_knots * knot
    h = altitude_ft
    sigma_u = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    return sigma_w, h * foot, sigma_u, h / (0.177 + 0.000823 * h) ** 1.2 * foot


def dryden_vertical_psd(omega_rad_s, sigma: float, length: float, speed: float):
    """One-sided temporal PSD of the Dryden vertical gust [(m/s)^2 / (rad/s)] seen at speed V
    (MIL-F-8785C): Phi(w) = sigma^2 L / (pi V) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2; its
    integral over w in [0, inf) is sigma^2."""
    a = length * np.asarray(omega_rad_s) / speed
    return sigma ** 2 * length / (np.pi * speed) * (1.0 + 3.0 * a ** 2) / (1.0 + a ** 2) ** 2


def dryden_vertical_gust(white: np.ndarray, dt: float, sigma: float, length: float, speed: float):
    """Vertical gust (B, n) [m/s] at samples dt apart from unit normal draws `white` (B, n + 1, 2).

    The Dryden filter (1 + sqrt(3) T s) / (1 + T s)^2, T = L / V, in state space, discretized
    exactly (the discrete state noise is the continuous filter's covariance gained over one step),
    started from its stationary distribution (draw 0) and scaled to the variance sigma^2: the
    sampled sequence has the Dryden spectrum (dryden_vertical_psd) below the Nyquist frequency.
    """
    from scipy.linalg import expm, solve_continuous_lyapunov
    tau = length / speed
    a = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
    b = np.array([0.0, 1.0])
    c = np.array([1.0 / tau ** 2, np.sqrt(3.0) / tau])
    p_inf = solve_continuous_lyapunov(a, -np.outer(b, b))      # unit-intensity white input
    scale = sigma / np.sqrt(c @ p_inf @ c)
    phi = expm(a * dt)
    l_q = np.linalg.cholesky(p_inf - phi @ p_inf @ phi.T)
    l_0 = np.linalg.cholesky(p_inf)
    n = white.shape[1] - 1
    x = white[:, 0] @ l_0.T
    out = np.empty((white.shape[0], n))
    for k in range(n):
        out[:, k] = x @ c
        x = x @ phi.T + white[:, k + 1] @ l_q.T
    return scale * out


def disk_inflow_weights(radius: float, speed: float, dt: float):
    """Weights of the rotor disk's linear inflow fit to a frozen vertical gust field (E17).

    The field w_g(t + x / V) (x forward of the hub, up +) changes the inflow ratio over the disk
    by -w_g / (Omega R); its least-squares fit lambda_0 + lambda_c r cos(psi) over the disk area
    (psi = 0 over the tail: x = -r R cos(psi); the sine and cosine terms decouple from the mean)
    is, with the chord of the disk at x, 2 sqrt(R^2 - x^2):

        lambda_0 = -1 / (Omega R) * mean over the disk of w_g(t + x / V)
        lambda_c =  1 / (Omega R) * int w_g(t + x / V) (x / R) 2 sqrt(R^2 - x^2) dx
                                    / int (x / R)^2 2 sqrt(R^2 - x^2) dx

    i.e. in frequency, with a = omega R / V, lambda_0 = -w 2 J1(a) / a and lambda_c = w 8 i J2(a) / a
    (per Omega R): the slope of a gust long against the disk (lambda_c -> w' R / V, the local
    gradient) and nothing of the gusts shorter than it, which the disk averages out. Returns
    (offsets (2M + 1,) in samples, w0, wc) with lambda_0 = -sum_j w0_j w_g[k + j] / (Omega R)
    and lambda_c = sum_j wc_j w_g[k + j] / (Omega R): the samples within R / V of the hub's."""
    m = max(int(np.ceil(radius / (speed * dt))), 1)
    offsets = np.arange(-m, m + 1)
    x = np.clip(offsets * speed * dt / radius, -1.0, 1.0)     # x / R of each sample
    chord = np.sqrt(np.maximum(1.0 - x ** 2, 0.0))
    # the midpoint rule over the offsets: the end samples carry the disk's edge slivers
    w0 = chord / chord.sum()
    wc = x * chord / np.sum(x ** 2 * chord)
    return offsets, w0, wc
