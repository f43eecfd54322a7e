"""The tacho pulses before each run of a governed rotor (rigid/realistic.py): computed for all
runs of a call at once (governed_pre_run_pulses) and read back for runs asked for before, bit
for bit each run's own pre_run_pulses (the study's cells fly the same runs many times); the one
law both take, the governor's speed integrated forward over the samples and back over the
history (governed_sample_times, governed_tacho_history), puts a revolution between pulses."""
import numpy as np
from scipy.integrate import quad

from hums_truth import fidelity as fid
from hums_truth.rigid import realistic


def _one_by_one(params, fidelity, aircraft, seed, first_run, n_runs, settle_revs, n):
    n_settle = realistic._settle_samples(fidelity, settle_revs, n)
    flights = realistic._flight_of_runs(fidelity, first_run, n_runs)
    run_seed = realistic.aircraft_run_seed(seed, aircraft)
    return np.stack([realistic.pre_run_pulses(
        realistic.flight_params(params, fidelity, aircraft, f).rotor_speed, fidelity,
        realistic.governor_phase(run_seed, first_run + i), n_settle, n)
        for i, f in enumerate(flights.tolist())])


def test_the_batched_pulses_are_each_runs_own_bit_for_bit(params):
    n = 16                                  # few samples a revolution: a fast test
    for spec in ('rotor_speed', 'light_100ft'):
        fidelity = fid.truth_spec(spec)
        for settle_revs in (None, 0, 3):
            realistic._PRE_RUN_PULSES.clear()
            batched = realistic._tacho_before_runs(params, fidelity, 61, 17, 2, 7, settle_revs, n)
            expected = _one_by_one(params, fidelity, 61, 17, 2, 7, settle_revs, n)
            settle = (realistic.SETTLE_REVS_VARYING_SPEED if settle_revs is None
                      else settle_revs)
            assert batched.shape == (7, realistic.TACHO_HISTORY_REVS + settle)
            assert np.array_equal(batched, expected), (spec, settle_revs)
            # runs 4..9 again (4..8 read back, 9 new): still each run's own
            again = realistic._tacho_before_runs(params, fidelity, 61, 17, 4, 6, settle_revs, n)
            assert np.array_equal(again, _one_by_one(params, fidelity, 61, 17, 4, 6, settle_revs, n))
            assert np.array_equal(again[:5], batched[2:])


def test_the_read_back_is_bounded_and_its_rows_are_read_only(params, monkeypatch):
    monkeypatch.setattr(realistic, '_PRE_RUN_PULSES_MAX', 3)
    realistic._PRE_RUN_PULSES.clear()
    fidelity = fid.truth_spec('rotor_speed')
    out = realistic._tacho_before_runs(params, fidelity, 61, 17, 0, 5, None, 16)
    assert out.shape[0] == 5 and len(realistic._PRE_RUN_PULSES) == 3
    row = next(iter(realistic._PRE_RUN_PULSES.values()))
    assert not row.flags.writeable
    out[0, 0] = 0.0      # the caller's array is its own, the kept rows unchanged
    assert np.array_equal(realistic._tacho_before_runs(params, fidelity, 61, 17, 0, 5, None, 16)[1:],
                          _one_by_one(params, fidelity, 61, 17, 0, 5, None, 16)[1:])


def test_the_pulses_are_a_revolution_of_the_governors_speed_apart(params):
    """Between successive pulses, back over the history and forward over the settle samples, the
    governor's speed integrated exactly (quad) turns the rotor 2 pi, to the error of the speed
    held over each of the N steps: at most |Omega'|_max dt_max^2 / 2 a step (measured: 0.98 of
    that bound at N = 16, 32 and 128; a history at the flight's constant speed is 54x off)."""
    n, revs = 16, 12
    rs = fid.truth_spec('rotor_speed')['rotor_speed']
    rng = np.random.default_rng(7)
    phases = rng.uniform(0.0, 2.0 * np.pi, 3)
    omega = params.rotor_speed * (1.0 + rs['droop'] * rng.uniform(-1.0, 1.0, 3))
    history = realistic.governed_tacho_history(omega, rs, phases, n, revs)
    _, _, t_k = realistic.governed_sample_times(omega, rs, phases, revs * n + 1, n)
    pulses = np.concatenate([history, t_k[:, ::n]], axis=1)     # ..., -T, then 0 (a pulse), T, ...
    a, hz = rs['oscillation'], rs['oscillation_hz']
    for i in range(omega.size):
        # one run's floats step through the same law: the same pulses
        assert np.array_equal(realistic.governed_tacho_history(
            float(omega[i]), rs, float(phases[i]), n, revs), history[i])
        assert np.array_equal(realistic.governed_sample_times(
            float(omega[i]), rs, float(phases[i]), revs * n + 1, n)[2], t_k[i])

        def speed(t_s, i=i):
            return realistic.governor_speed(omega[i], rs, t_s, phases[i])
        azimuth = np.array([quad(speed, t0, t1, epsabs=1e-12, epsrel=1e-12)[0]
                            for t0, t1 in zip(pulses[i, :-1], pulses[i, 1:])])
        dt_max = 2.0 * np.pi / (n * omega[i] * (1.0 - a))
        held = n * omega[i] * a * 2.0 * np.pi * hz * dt_max ** 2 / 2.0
        assert np.all(np.abs(azimuth - 2.0 * np.pi) <= held), i
