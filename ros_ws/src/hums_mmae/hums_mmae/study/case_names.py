"""The study's cases by name and number (docs/method.md section 8): `hums study NAME` runs case NUMBER."""

from hums_truth.acquisition import DEFAULT_RUN_REVS

CASES = {'tip': 1, 'experiment': 2, 'hub': 3, 'accel': 4, 'crack': 5, 'signatures': 6,
         'robustness': 7, 'realistic': 8}

# Case 9's grid (`hums study calibrated`), here so that the parser reads it without importing
# the study (numpy, the rotor): the sensor sets (tip at its nominal sigma 1e-3), the aircraft
# seeds, the healthy calibration runs K and the runs per cell (a p's standard error <= 0.05).
CASE9_SENSORS = ('tip', 'hub', 'accel')
CASE9_AIRCRAFT = (0, 1, 2)
CASE9_K = (1, 3, 10, 30)
CASE9_RUNS = 100

# Case 10's grid (`hums study disturbance`, issue 27 item 7): the aircraft seeds are fresh ones
# that no other test, doc or case uses (aircraft 0-2 are cases 8/9's, 1 the demo's, 21 and 31-33
# the E16 figures' of docs/method.md), so the case is a held-out test of the banks, not of what
# they were developed on; the acquisition environments of hums_truth.fidelity.ENVIRONMENTS; the
# run lengths in revolutions (the paper's 5 and a 50-revolution acquisition); runs per cell.
CASE10_AIRCRAFT = (71, 72, 73)
CASE10_SENSORS = ('tip', 'hub', 'accel')
CASE10_ENVIRONMENTS = ('calm', 'light_1000ft', 'light_100ft')
CASE10_REVS = (DEFAULT_RUN_REVS, 50)
CASE10_RUNS = 60
# healthy runs K of each calibration and of the classical detector's training: 100, so that E37's
# threshold (the calibration runs' leave-one-out quantile, E47) leaves one aircraft's p_FA in
# 0.020-0.090 (E48, 90 %) about its design 0.05, against 0.009-0.118 at K = 30 (the K of
# `hums calibrate --simulate`), whose spread cost one goal on aircraft 568-570 (docs/method.md
# case 10). The gust and noise searches take 30 of them (core/calibration.NOISE_FIT_RUNS).
CASE10_CALIBRATION_RUNS = 100
# its default columns (study/disturbance.COLUMNS says what each is): every one but E31's, which
# is asked for by name (E37's cells count E31's decision of their runs as well; the default grid
# stays within the case's 20 minutes)
CASE10_COLUMNS = ('ideal', 'calibrated', 'disturbance_aware', 'disturbance_aware_e37',
                  'tacho_aware_e37', 'classical')
