"""The study's cases by name and number (docs/method.md section 8): `hums study NAME` runs case NUMBER."""

CASES = {'tip': 1, 'experiment': 2, 'hub': 3, 'accel': 4, 'crack': 5, 'signatures': 6,
         'robustness': 7, 'realistic': 8}
