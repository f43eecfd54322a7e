"""The truth node's tacho pre-roll (run_source.pre_roll_pulses, no ROS): the pulses of the rotor's
history before the flight's first run, stamped from its first sample, in stamp order, from the
same record the Monte Carlo has (TruthRecord.tacho_pulses), and what the MMAE node's rotor speed
(core/tacho.py, E16) makes of them: known from the flight's first sample."""
import math

import numpy as np
import pytest

from hums_mmae.core.tacho import tacho_inputs
from hums_sensors import SensorSet
from hums_truth.fidelity import truth_spec
from hums_truth.record import TACHO_HISTORY_REVS
from hums_truth.rigid.truth import simulate_truth
from hums_truth.run_source import pre_roll_pulses, simulate_batch
from hums_truth.truth_params import PARAMS

TIP = SensorSet.from_names(['tip'], noise={'tip': 1e-3})
N, REVS, T0 = 128, 2, 1_700_000_000_000_000_000   # a wall-clock t0 [ns]


def _p(**kw):
    p = {spec.name: spec.default for spec in PARAMS}
    p.update({"batch_runs": 1, "n_runs": 1, "revs_per_run": REVS, "seed": 5, **kw})
    return p


@pytest.fixture(scope='module')
def varying(params):
    """Run 0 of a truth whose rotor speed varies (the governor): batch and record."""
    fid = truth_spec('rotor_speed')
    batch = simulate_batch(params, None, TIP, _p(truth='rotor_speed', aircraft=1), 0, fid)
    rec = simulate_truth(params, None, TIP, n_runs=1, n_revs=REVS, seed=5, fidelity=fid,
                         aircraft=1)
    return batch, rec


def test_the_pre_roll_is_the_records_history_before_run_0_stamped_from_its_first_sample(varying):
    (_, z, t, _, _, before), rec = varying
    np.testing.assert_array_equal(z, rec.z)
    # the record's own pre-run pulses (160 history + the settle revolutions), nothing else
    np.testing.assert_array_equal(before, rec.tacho_before_s)
    assert before.shape[1] > TACHO_HISTORY_REVS
    stamps, speeds = pre_roll_pulses(before[0], TACHO_HISTORY_REVS, T0)
    assert stamps.dtype == np.int64 and stamps.size == TACHO_HISTORY_REVS
    np.testing.assert_array_equal(stamps, T0 + np.round(before[0, -TACHO_HISTORY_REVS:] * 1e9))
    assert np.all(np.diff(stamps) > 0) and stamps[-1] < T0      # in stamp order, before run 0
    # each pulse carries its revolution's mean speed, the last one's up to the run's first pulse
    ends = np.append(before[0, -TACHO_HISTORY_REVS:], 0.0)
    np.testing.assert_allclose(speeds, 2 * math.pi / np.diff(ends), rtol=1e-12)
    # the governor's speed varies over the history (not a constant written out)
    assert 1e-4 < np.ptp(speeds) / speeds.mean() < 0.05
    # fewer revolutions: the last ones before the run
    few, _ = pre_roll_pulses(before[0], 3, T0)
    np.testing.assert_array_equal(few, stamps[-3:])
    assert pre_roll_pulses(before[0], 0, T0)[0].size == 0


def test_with_the_pre_roll_the_rotor_speed_is_known_from_the_flights_first_sample(varying):
    """What the MMAE node computes (core/tacho.py on the flight's pulses and stamps): without
    the pre-roll the first revolution has no rotor speed (one pulse), with it every sample has;
    and with the whole record's history it is the Monte Carlo's input to rounding."""
    (_, _, t, _, _, before), rec = varying
    samples = T0 + np.round(t[0] * 1e9).astype(np.int64)
    own = samples[::N]
    speed = 2 * math.pi / (N * (t[0, 1] - t[0, 0]))
    u0 = tacho_inputs(own, samples, speed)
    assert np.isnan(u0[:N]).all() and np.isfinite(u0[N:]).all()
    stamps, _ = pre_roll_pulses(before[0], TACHO_HISTORY_REVS, T0)
    u = tacho_inputs(np.concatenate([stamps, own]), samples, speed)
    assert np.isfinite(u).all()
    full = T0 + np.round(before[0] * 1e9).astype(np.int64)
    u_full = tacho_inputs(np.concatenate([full, own]), samples, speed)
    u_rec = tacho_inputs(np.round(rec.tacho_pulses()[0] * 1e9).astype(np.int64),
                         np.round(rec.sample_times()[0] * 1e9).astype(np.int64), speed)
    np.testing.assert_allclose(u_full, u_rec, rtol=0, atol=1e-4)


def test_a_constant_speed_truth_has_the_records_synthetic_history(params):
    _, _, t, dt_s, _, before = simulate_batch(params, None, TIP, _p(), 0)
    assert t is None
    rec = simulate_truth(params, None, TIP, n_runs=1, n_revs=REVS, seed=5)
    np.testing.assert_allclose(before, rec.tacho_pulses()[:, :TACHO_HISTORY_REVS], rtol=0,
                               atol=1e-12)
    stamps, speeds = pre_roll_pulses(before[0], 20, T0)
    period_ns = N * dt_s * 1e9
    assert np.abs(np.diff(np.append(stamps, T0)) - period_ns).max() <= 1.0   # ns rounding
    np.testing.assert_allclose(speeds, params.rotor_speed, rtol=1e-9)
    # one-revolution runs (no second pulse in the run): the same history from the sample grid
    _, _, _, _, _, one = simulate_batch(params, None, TIP, _p(revs_per_run=1), 0)
    np.testing.assert_allclose(one, before, rtol=0, atol=1e-9)


def test_a_t0_too_early_leaves_out_what_would_be_stamped_before_zero_and_bad_counts_fail(varying):
    (*_, before), _ = varying
    t0 = -round(before[0, -5] * 1e9) + 1      # room for 5 pulses, not 6
    stamps, speeds = pre_roll_pulses(before[0], TACHO_HISTORY_REVS, t0)
    assert stamps.size == speeds.size == 5 and stamps.min() > 0
    with pytest.raises(ValueError, match='pulses before'):
        pre_roll_pulses(before[0, :10], 11, T0)
    with pytest.raises(ValueError, match='increasing'):
        pre_roll_pulses(before[0, ::-1], 3, T0)


def test_the_parameter_is_declared_with_its_range():
    spec = next(s for s in PARAMS if s.name == 'pre_roll_tacho_revs')
    assert spec.default == TACHO_HISTORY_REVS
    from hums_runtime.parameters import ParameterError, validate_params
    assert validate_params(PARAMS, {'pre_roll_tacho_revs': 0})['pre_roll_tacho_revs'] == 0
    for bad in (-1, TACHO_HISTORY_REVS + 1):
        with pytest.raises(ParameterError, match="'pre_roll_tacho_revs'"):
            validate_params(PARAMS, {'pre_roll_tacho_revs': bad})
