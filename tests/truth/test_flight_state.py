"""The flight state the truth records per run (hums_truth/flight_state.py): the run's flight
condition as a HUMS measures it, indicated airspeed and gross-weight estimate with their sensor
errors (a per-aircraft bias, a per-run error), from streams of their own."""
import numpy as np

from hums_sensors import SensorSet
from hums_truth import flight_state as FS
from hums_truth.fidelity import aircraft_run_seed, truth_spec
from hums_truth.params import RotorParams
from hums_truth.rigid.realistic import flight_params
from hums_truth.rigid.truth import simulate_truth


def test_errors_have_their_documented_size_and_are_the_aircrafts_own():
    params = RotorParams.load()
    fid = truth_spec('sensors')
    ias, weight = FS.true_flight_state(params)
    assert abs(ias - 140.77) < 0.01 and weight == params.fuselage_mass + 2 * 20.0 * params.blade_length
    runs = 2000
    out = {a: FS.measured_flight_states([params] * runs, fid, aircraft=a,
                                        run_seed=aircraft_run_seed(0, a), first_run=0)
           for a in (0, 1)}
    for o in out.values():
        err_v = o['airspeed_kt'] - o['true_airspeed_kt']
        err_w = o['gross_weight_kg'] / o['true_gross_weight_kg'] - 1.0
        # the per-run scatter, and the aircraft's bias within its half-width
        assert abs(err_v.std() - FS.AIRSPEED_NOISE_KT) < 0.05
        assert abs(err_w.std() - FS.WEIGHT_NOISE_FRACTION) < 0.0005
        assert abs(err_v.mean()) <= FS.AIRSPEED_BIAS_KT + 0.05
        assert abs(err_w.mean()) <= FS.WEIGHT_BIAS_FRACTION + 0.0005
    # two aircraft: different biases and different run errors
    assert not np.allclose(out[0]['airspeed_kt'], out[1]['airspeed_kt'])
    # a run's error does not depend on how many runs are drawn with it
    five = FS.measured_flight_states([params] * 5, fid, aircraft=1, run_seed=aircraft_run_seed(0, 1),
                                     first_run=3)
    np.testing.assert_array_equal(five['airspeed_kt'], out[1]['airspeed_kt'][3:8])
    # without the sensors effect the HUMS reads the exact values
    exact = FS.measured_flight_states([params] * 3, truth_spec('flight_condition'), aircraft=1,
                                      run_seed=1, first_run=0)
    np.testing.assert_array_equal(exact['airspeed_kt'], exact['true_airspeed_kt'])


def test_realistic_record_carries_each_runs_measured_flight_condition():
    params = RotorParams.load()
    sensors = SensorSet.from_names(['hub'])
    fid = truth_spec('flight_condition,sensors')
    kw = dict(n_runs=6, n_revs=1, samples_per_rev=32, seed=4, fidelity=fid)
    rec = simulate_truth(params, None, sensors, aircraft=2, **kw)
    np.testing.assert_array_equal(rec.flight_condition, [0, 1, 2, 0, 1, 2])
    for run, flight in enumerate(rec.flight_condition):
        ias, weight = FS.true_flight_state(flight_params(params, fid, 2, int(flight)))
        assert rec.true_airspeed_kt[run] == ias and rec.true_gross_weight_kg[run] == weight
    assert np.all(rec.airspeed_kt != rec.true_airspeed_kt)      # measured, with errors
    assert np.all(np.abs(rec.airspeed_kt - rec.true_airspeed_kt) < FS.AIRSPEED_BIAS_KT + 5 * FS.AIRSPEED_NOISE_KT)
    again = simulate_truth(params, None, sensors, aircraft=2, **kw)
    np.testing.assert_array_equal(again.airspeed_kt, rec.airspeed_kt)   # seeded
    np.testing.assert_array_equal(again.z, rec.z)
    other = simulate_truth(params, None, sensors, aircraft=3, **kw)
    assert not np.allclose(other.airspeed_kt, rec.airspeed_kt)           # per aircraft
    # without the installed sensors' errors the flight state is read exactly
    plain = simulate_truth(params, None, sensors, aircraft=2, **dict(kw, fidelity=truth_spec('flight_condition')))
    np.testing.assert_array_equal(plain.airspeed_kt, plain.true_airspeed_kt)
    # the ideal truth: the design condition, read exactly
    ideal = simulate_truth(params, None, sensors, n_runs=2, n_revs=1, samples_per_rev=32)
    np.testing.assert_array_equal(ideal.airspeed_kt, [FS.true_flight_state(params)[0]] * 2)
