"""The measured rotor speed (E16's inputs, core/tacho.py): from pulses and the sample clock,
causal, the batch and the event-by-event form alike."""

import numpy as np
import pytest
from scipy.optimize import brentq

from hums_mmae.core.errors import ParameterError
from hums_mmae.core.tacho import TachoSpeed, tacho_inputs

OMEGA, N = 34.0, 128


def _governed(amplitude, freq_hz, phase, revs, n=N):
    """Event times [ns] of azimuth 2 pi k / N for Omega(t) = OMEGA (1 + a sin(w t + phase)),
    from the exact azimuth theta(t) = OMEGA t - OMEGA a / w (cos(w t + phase) - cos(phase))."""
    w = 2 * np.pi * freq_hz

    def theta(t):
        return OMEGA * t - OMEGA * amplitude / w * (np.cos(w * t + phase) - np.cos(phase))

    times, t_prev = [0.0], 0.0
    for k in range(1, revs * n + 1):
        target = 2 * np.pi * k / n
        t_prev = brentq(lambda t: theta(t) - target, t_prev, t_prev + 4 * np.pi / (OMEGA * n))
        times.append(t_prev)
    times = np.array(times)
    speed = OMEGA * (1 + amplitude * np.sin(w * times + phase))
    rate = OMEGA * amplitude * w * np.cos(w * times + phase)
    return np.round(times * 1e9).astype(np.int64), speed, rate


@pytest.fixture(scope="module")
def governed():
    return _governed(0.005, 0.5, 0.7, revs=80)


def test_constant_speed_gives_zero_inputs():
    t = np.round(np.arange(40 * N) * 2 * np.pi / (OMEGA * N) * 1e9).astype(np.int64)
    for source in ("tacho", "sample_clock"):
        u = tacho_inputs(t[::N], t[-5 * N:], OMEGA, speed_source=source, samples_per_rev=N)
        # the stamps' ns rounding only: 1 ns in a 23 ms block of the sample clock is 6e-5
        # rad/s^2 in its rate
        np.testing.assert_allclose(u[:, 0], 0.0, atol=1e-5)
        np.testing.assert_allclose(u[:, 1], 0.0, atol=2e-4)


def test_unknown_before_two_pulses_and_bad_input():
    t = np.arange(3 * N, dtype=np.int64) * 1_000_000
    assert np.isnan(tacho_inputs(t[:1], t, OMEGA)).all()
    u = tacho_inputs(t[::N], t, OMEGA)
    assert np.isnan(u[:N]).all() and np.isfinite(u[N:]).all()
    with pytest.raises(ParameterError, match="strictly increasing"):
        tacho_inputs(np.array([0, 10, 10]), t, OMEGA)
    with pytest.raises(ParameterError, match="speed_source"):
        tacho_inputs(t[::N], t, OMEGA, speed_source="gps")
    with pytest.raises(ParameterError, match="regime_time_constant_s"):
        tacho_inputs(t[::N], t, OMEGA, regime_time_constant_s=-1.0)
    live = TachoSpeed(OMEGA)
    live.add_pulse(100)
    with pytest.raises(ParameterError, match="not after"):
        live.add_pulse(100)


def test_sample_clock_follows_the_governor_the_pulses_lag(governed):
    """The rate of a +-0.5 % oscillation at 0.5 Hz (0.53 rad/s^2 peak). From the sample clock,
    once its first two blocks (N / 4 samples) are seen: rms error under 10 % of the amplitude
    (the block means lag 1/8 to 3/8 revolution, ~11 % at the peak), the speed within 2 % of
    its amplitude; from the pulses the rate is off by a large part of it (their revolution
    means lag 1/2 to 3/2 revolution, 30-50 degrees of the oscillation)."""
    times, speed, rate = governed
    run = slice(60 * N, 65 * N)          # a 5-revolution run after 60 revolutions of history
    pulses = times[:65 * N + 1:N]
    amplitude = OMEGA * 0.005 * 2 * np.pi * 0.5
    seen = slice(N // 4, None)
    errors = {}
    for source in ("tacho", "sample_clock"):
        u = tacho_inputs(pulses, times[run], OMEGA, regime_time_constant_s=None,
                         speed_source=source, samples_per_rev=N)[seen]
        errors[source] = (np.abs(u[:, 0] - (speed[run][seen] - OMEGA)).max(),
                          np.sqrt(np.mean((u[:, 1] - rate[run][seen]) ** 2)))
    assert errors["sample_clock"][1] < 0.1 * amplitude
    assert errors["sample_clock"][0] < 0.02 * OMEGA * 0.005
    assert errors["tacho"][1] > 0.4 * amplitude


def test_regime_speed_takes_out_a_steady_droop():
    """A flight 0.5 % below the design speed: relative to the regime, the input is ~0."""
    slow = OMEGA * 0.995
    t = np.round(np.arange(200 * N) * 2 * np.pi / (slow * N) * 1e9).astype(np.int64)
    u = tacho_inputs(t[::N], t[-N:], OMEGA, speed_source="sample_clock", samples_per_rev=N)
    np.testing.assert_allclose(u[:, 0], 0.0, atol=1e-4)
    np.testing.assert_allclose(u[:, 1], 0.0, atol=2e-4)
    design = tacho_inputs(t[::N], t[-N:], OMEGA, regime_time_constant_s=None)
    np.testing.assert_allclose(design[:, 0], slow - OMEGA, atol=1e-4)


@pytest.mark.parametrize("source", ["tacho", "sample_clock"])
@pytest.mark.parametrize("regime", [10.0, None])
def test_event_by_event_equals_the_batch(governed, source, regime):
    times, _, _ = governed
    run_start = 30 * N
    pulses = times[:run_start + 5 * N:N]
    samples = times[run_start:run_start + 5 * N]
    batch = tacho_inputs(pulses, samples, OMEGA, regime, source, N)
    live = TachoSpeed(OMEGA, regime, source, N)
    out = []
    pulse_iter = iter(pulses.tolist())
    next_pulse = next(pulse_iter)
    live.start_run()
    for stamp in samples.tolist():
        while next_pulse is not None and next_pulse <= stamp:
            live.add_pulse(next_pulse)
            next_pulse = next(pulse_iter, None)
        live.add_sample(stamp)
        out.append(live.inputs_at(stamp))
    np.testing.assert_allclose(np.array(out), batch, rtol=1e-12, atol=1e-12)
