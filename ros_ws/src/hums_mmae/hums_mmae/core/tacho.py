"""The rotor speed a HUMS measures: the known inputs of E16 from once-per-revolution tacho pulses.

Each pair of successive pulses T_{i-1} < T_i gives the revolution's mean speed

    Omega_i = 2 pi / (T_i - T_{i-1}),   taken at the revolution's middle c_i = (T_{i-1} + T_i) / 2.

At a sample time t, with T_i the latest pulse at or before t (causal: what the node has), the
speed is extrapolated from the last two revolutions and the rate is their slope:

    Omega'(t) = (Omega_i - Omega_{i-1}) / (c_i - c_{i-1})
    Omega(t)  = Omega_i + Omega'(t) (t - c_i)

The input the filters take is the deviation from the **flight's regime speed**, an exponential
average of the revolution speeds with time constant tau (default 10 s),

    R_i = R_{i-1} + (1 - exp(-(T_i - T_{i-1}) / tau)) (Omega_i - R_{i-1}),   R_1 = Omega_1,

    u(t) = [Omega(t) - R_i, Omega'(t)]                                        (E16's u)

because the filters' rotor-speed input matrices are linearized at fixed controls (the
governor's speed oscillation, ~0.5 Hz, is faster than the pilot's retrim), while a steady
droop of a flight is retrimmed: it is part of the flight regime (its calibrated baseline), not
of the input. tau = None takes the deviation from the design speed instead. With one revolution
seen the rate is zero; before two pulses the inputs are NaN (unknown: the bank takes them as
zero and flags them, FilterBank.run's ``input_missing``).

Extrapolating the pulses' revolution means over half to one and a half revolutions lags a
0.5 Hz oscillation by 30-50 degrees (the figures below, measured in the tests).

**Sample clock** (speed_source 'sample_clock', the default of the bank set-up): the samples
themselves are phase-locked to the rotor (N per revolution at azimuth 2 pi k / N, the
acquisition's own azimuth clock), so every N / 8-th sample stamp is an event 2 pi / 8 apart and
the same formulas run on them: the lag drops from 1/2-3/2 revolution to 1/8-3/8. For a +-0.5 %
oscillation at 0.5 Hz (tests/core/test_core_tacho.py) the rate's rms error is 0.33 rad/s from
the pulses (62 % of its 0.53 rad/s amplitude) and 0.041 rad/s (8 %) from the sample clock,
the speed's peak error 0.097 and 0.0015 rad/s. The regime speed stays the pulses'. The sample
clock of a run starts with the run (as the Monte Carlo's record does): its first two blocks,
N / 4 samples, take the pulses' estimate.

Times are integer nanoseconds (the node's stamps); differences are taken in integers before
they become floats, so a flight hours long keeps nanosecond resolution. ``TachoSpeed`` is the
same computation, event by event, for the live node; ``tacho_inputs`` the batch of one run.
"""
from __future__ import annotations

import math

import numpy as np

from hums_mmae.core.errors import DimensionError, ParameterError

INPUT_NAMES = ('rotor_speed_deviation', 'rotor_acceleration')   # [rad/s], [rad/s^2] (E16)
DEFAULT_REGIME_TIME_CONSTANT_S = 10.0
TWO_PI = 2.0 * math.pi


def _check_constant(regime_time_constant_s, design_speed):
    if regime_time_constant_s is not None and not (
            math.isfinite(regime_time_constant_s) and regime_time_constant_s > 0):
        raise ParameterError(f'regime_time_constant_s must be > 0 or None, got '
                             f'{regime_time_constant_s!r}')
    if not (math.isfinite(design_speed) and design_speed > 0):
        raise ParameterError(f'design_speed must be > 0 [rad/s], got {design_speed!r}')


SPEED_SOURCES = ('tacho', 'sample_clock')
# the sample clock's speed track: blocks of N / 8 sample intervals (16 at N = 128): 1/8 rev
# means, a lag of 1/8 to 3/8 rev instead of 1/2 to 3/2 rev of the pulses' revolution means
SAMPLE_CLOCK_BLOCKS_PER_REV = 8


def _track(events_ns, origin_ns, step_rad):
    """Mean speed over each interval between equal-azimuth events (I,), the intervals' middles
    [s from origin_ns] and the slope between successive means (0 for the first)."""
    period = np.diff(events_ns) * 1e-9
    speed = step_rad / period
    middle = (events_ns[1:] - origin_ns + events_ns[:-1] - origin_ns) * 0.5e-9
    rate = np.zeros_like(speed)
    rate[1:] = np.diff(speed) / np.diff(middle)
    return speed, middle, rate, period


def _validated_times(name, times):
    times = np.asarray(times)
    if times.ndim != 1:
        raise DimensionError(f'{name} must be 1-D, got shape {times.shape}')
    times = times.astype(np.int64)
    if (np.diff(times) <= 0).any():
        raise ParameterError(f'{name} must be strictly increasing')
    return times


def tacho_inputs(pulses_ns, samples_ns, design_speed: float,
                 regime_time_constant_s: float | None = DEFAULT_REGIME_TIME_CONSTANT_S,
                 speed_source: str = 'tacho', samples_per_rev: int | None = None):
    """u (S, 2) at the sample times samples_ns (S,) from the pulse times pulses_ns (P,), both
    integer ns and strictly increasing (module docstring). speed_source 'sample_clock': the
    speed and rate from the run's own phase-locked samples (blocks of N / 8 intervals, N =
    samples_per_rev) once two blocks are seen, the pulses before that; the regime speed is
    always the pulses'."""
    _check_constant(regime_time_constant_s, design_speed)
    if speed_source not in SPEED_SOURCES:
        raise ParameterError(f'speed_source {speed_source!r}: use one of {SPEED_SOURCES}')
    pulses = _validated_times('pulses_ns', pulses_ns)
    samples = _validated_times('samples_ns', samples_ns)
    u = np.full((samples.size, 2), np.nan)
    if pulses.size < 2:
        return u
    speed, middle, rate, period = _track(pulses, pulses[0], TWO_PI)
    if regime_time_constant_s is None:
        regime = np.full_like(speed, design_speed)
    else:
        regime = np.empty_like(speed)
        alpha = -np.expm1(-period / regime_time_constant_s)
        level = speed[0]
        for i in range(speed.size):      # a recursion, sequential by nature; P is small
            if i:
                level += alpha[i] * (speed[i] - level)
            regime[i] = level
    latest = np.searchsorted(pulses, samples, side='right') - 1   # latest pulse <= t
    seen = latest >= 1
    rev = latest[seen] - 1
    t = (samples[seen] - pulses[0]) * 1e-9
    u[seen, 0] = speed[rev] + rate[rev] * (t - middle[rev]) - regime[rev]
    u[seen, 1] = rate[rev]
    if speed_source == 'sample_clock':
        if samples_per_rev is None or samples_per_rev < SAMPLE_CLOCK_BLOCKS_PER_REV:
            raise ParameterError(f'speed_source sample_clock needs samples_per_rev >= '
                                 f'{SAMPLE_CLOCK_BLOCKS_PER_REV}, got {samples_per_rev!r}')
        block = samples_per_rev // SAMPLE_CLOCK_BLOCKS_PER_REV
        clock = samples[::block]
        c_speed, c_middle, c_rate, _ = _track(clock, pulses[0], TWO_PI * block / samples_per_rev)
        latest_c = np.searchsorted(clock, samples, side='right') - 1
        fine = seen & (latest_c >= 2)          # two block means: a speed and a rate
        i = latest_c[fine] - 1
        t_f = (samples[fine] - pulses[0]) * 1e-9
        u[fine, 0] = c_speed[i] + c_rate[i] * (t_f - c_middle[i]) - regime[latest[fine] - 1]
        u[fine, 1] = c_rate[i]
    return u


class _Track:
    """The running form of _track: the latest interval's mean speed, middle and slope."""

    __slots__ = ('step_rad', 'origin', 'last', 'speed', 'middle', 'rate', 'period', 'intervals')

    def __init__(self, step_rad, origin):
        self.step_rad, self.origin = step_rad, origin
        self.last = self.speed = self.middle = self.period = None
        self.rate = 0.0
        self.intervals = 0

    def add(self, stamp_ns):
        if self.last is not None:
            self.period = (stamp_ns - self.last) * 1e-9
            speed = self.step_rad / self.period
            middle = (stamp_ns - self.origin + self.last - self.origin) * 0.5e-9
            if self.speed is not None:
                self.rate = (speed - self.speed) / (middle - self.middle)
            self.speed, self.middle = speed, middle
            self.intervals += 1
        self.last = stamp_ns

    def extrapolated(self, t):
        return self.speed + self.rate * (t - self.middle)


class TachoSpeed:
    """``tacho_inputs`` event by event, for the live node: add_pulse(stamp_ns) for every tacho
    pulse, start_run() at a run's first sample, add_sample(stamp_ns) for each of its samples
    (the sample clock), then inputs_at(stamp_ns) for that sample. Same numbers as the batch."""

    def __init__(self, design_speed: float,
                 regime_time_constant_s: float | None = DEFAULT_REGIME_TIME_CONSTANT_S,
                 speed_source: str = 'tacho', samples_per_rev: int | None = None):
        _check_constant(regime_time_constant_s, design_speed)
        if speed_source not in SPEED_SOURCES:
            raise ParameterError(f'speed_source {speed_source!r}: use one of {SPEED_SOURCES}')
        if speed_source == 'sample_clock' and (samples_per_rev is None
                                               or samples_per_rev < SAMPLE_CLOCK_BLOCKS_PER_REV):
            raise ParameterError(f'speed_source sample_clock needs samples_per_rev >= '
                                 f'{SAMPLE_CLOCK_BLOCKS_PER_REV}, got {samples_per_rev!r}')
        self.design_speed = float(design_speed)
        self.regime_time_constant_s = regime_time_constant_s
        self.speed_source = speed_source
        self.block = None if samples_per_rev is None else samples_per_rev // SAMPLE_CLOCK_BLOCKS_PER_REV
        self._step = None if samples_per_rev is None else TWO_PI * self.block / samples_per_rev
        self.reset()

    def reset(self) -> None:
        """Forget every pulse (a new flight)."""
        self._pulses = None
        self._regime = None
        self._clock = None
        self._run_samples = 0

    @property
    def pulses(self) -> int:
        return 0 if self._pulses is None else self._pulses.intervals + 1

    def add_pulse(self, stamp_ns: int) -> None:
        stamp_ns = int(stamp_ns)
        if self._pulses is None:
            self._pulses = _Track(TWO_PI, stamp_ns)
        elif stamp_ns <= self._pulses.last:
            raise ParameterError(f'tacho pulse {stamp_ns} ns is not after the latest '
                                 f'{self._pulses.last} ns')
        track = self._pulses
        track.add(stamp_ns)
        if track.speed is None:
            return
        if self.regime_time_constant_s is None:
            self._regime = self.design_speed
        elif self._regime is None:
            self._regime = track.speed
        else:
            self._regime += -math.expm1(-track.period / self.regime_time_constant_s) * (
                track.speed - self._regime)

    def start_run(self) -> None:
        """A run begins: its sample clock starts anew (the batch's clock is the run's samples)."""
        self._clock = None
        self._run_samples = 0

    def add_sample(self, stamp_ns: int) -> None:
        """A sample of the run, in order: every N / 8-th is an event of the sample clock."""
        if self.speed_source != 'sample_clock' or self._pulses is None:
            return
        if self._run_samples % self.block == 0:
            if self._clock is None:
                self._clock = _Track(self._step, self._pulses.origin)
            self._clock.add(int(stamp_ns))
        self._run_samples += 1

    @property
    def regime_speed(self) -> float | None:
        """The flight's regime speed R [rad/s] (None before two pulses)."""
        return self._regime

    def inputs_at(self, stamp_ns: int) -> np.ndarray:
        """u (2,) at a sample stamp (NaN before two pulses)."""
        pulses = self._pulses
        if pulses is None or pulses.speed is None:
            return np.full(2, np.nan)
        t = (int(stamp_ns) - pulses.origin) * 1e-9
        track = self._clock if (self._clock is not None and self._clock.intervals >= 2) else pulses
        return np.array([track.extrapolated(t) - self._regime, track.rate])
