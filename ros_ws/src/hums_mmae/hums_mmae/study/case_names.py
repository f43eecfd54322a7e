"""The study's cases by name and number (docs/method.md section 8): `hums study NAME` runs case NUMBER."""

CASES = {'tip': 1, 'experiment': 2, 'hub': 3, 'accel': 4, 'crack': 5, 'signatures': 6,
         'robustness': 7, 'realistic': 8}

# Case 9's grid (`hums study calibrated`), here so that the parser reads it without importing
# the study (numpy, the rotor): the sensor sets (tip at its nominal sigma 1e-3), the aircraft
# seeds, the healthy calibration runs K and the runs per cell (a p's standard error <= 0.05).
CASE9_SENSORS = ('tip', 'hub', 'accel')
CASE9_AIRCRAFT = (0, 1, 2)
CASE9_K = (1, 3, 10, 30)
CASE9_RUNS = 100
