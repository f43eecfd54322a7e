"""The healthy runs of a cell's calibrations and of the classical detector's training (study
case 10: the same 30 runs of an aircraft, truth and length for every sensor set, bank and true
case) are flown once through one FlightCache (study/cells.training_flights) and read back bit
for bit. Aircraft 61 (a development seed), the light-turbulence-at-100-ft truth, 5 runs."""
import numpy as np

from hums_mmae.study import cells
from hums_mmae.study.calibrated import CALIBRATION_SEED
from hums_mmae.study.classical import classical_study_cell
from hums_mmae.study.disturbance import column_spec
from hums_mmae.tools.calibrate import simulated_runs
from hums_truth.fidelity import truth_spec
from hums_truth.flights import FlightCache

AIRCRAFT, TRUTH, RUNS = 61, 'light_100ft', 5


def _setup(sensors, column='disturbance_aware'):
    return column_spec(column, sensors, TRUTH, 5, AIRCRAFT, 'none', 2).bank_setup()


def test_the_calibration_runs_are_flown_once_for_every_sensor_set_and_bank():
    flights = FlightCache()
    got = {}
    for sensors, column in (('hub', 'disturbance_aware'), ('accel', 'calibrated'),
                            ('hub', 'disturbance_aware_e31')):
        setup = _setup(sensors, column)
        shared = simulated_runs(setup, truth_spec(TRUTH), AIRCRAFT, RUNS, CALIBRATION_SEED + AIRCRAFT,
                                with_inputs=True, with_history=True, flights=flights)
        alone = simulated_runs(setup, truth_spec(TRUTH), AIRCRAFT, RUNS, CALIBRATION_SEED + AIRCRAFT,
                               with_inputs=True, with_history=True)
        for a, b in zip(shared[:3], alone[:3]):      # z, u, u_history: bit for bit
            assert (a is None and b is None) or np.array_equal(a, b)
        assert shared[3] == alone[3]
        got[(sensors, column)] = shared[0]
    assert (flights.misses, flights.hits, len(flights)) == (1, 2, 1)
    # each sensor set its own channels of the one flight
    assert not np.array_equal(got[('hub', 'disturbance_aware')], got[('accel', 'calibrated')])
    assert np.array_equal(got[('hub', 'disturbance_aware')], got[('hub', 'disturbance_aware_e31')])


def test_the_classical_detector_trains_on_the_calibrations_flights_bit_for_bit():
    setup = _setup('hub', 'calibrated')
    flights = FlightCache()
    simulated_runs(setup, truth_spec(TRUTH), AIRCRAFT, RUNS, CALIBRATION_SEED + AIRCRAFT,
                   flights=flights)
    common = dict(runs=2, seed=5, truth=TRUTH, aircraft=AIRCRAFT, training_runs=RUNS)
    shared = classical_study_cell(setup, 'none', training_flights=flights, **common)
    assert (flights.misses, flights.hits) == (1, 1)   # its training read the calibration's runs
    alone = classical_study_cell(setup, 'none', **common)
    shared.pop('timing_s'), alone.pop('timing_s')
    assert shared == alone
    # the study's cells share one per process
    assert cells.training_flights() is cells.training_flights()
