"""The trim controls both rotors take, and the error of a trim that does not converge.

Every rotor's `evaluate(x, t, controls, ...)` takes controls (B, 4) in this order: collective
theta_0.75, cyclic theta_1c, theta_1s and the shaft forward tilt alpha_s [rad]; the trims
(rigid/trim.py, elastic/trim.py) solve for them and report them under these names.
"""
from __future__ import annotations

CONTROL_NAMES = ('collective_075', 'cyclic_1c', 'cyclic_1s', 'shaft_tilt')


class TrimError(RuntimeError):
    """The trim did not converge."""
