"""Rotor truth models and the truth node.

    rigid/     the rigid articulated rotor with fuselage (docs/rotor.md)
    elastic/   the hingeless rotor with elastic blades on a fixed shaft (docs/elastic.md)

Shared by both rotors: params (RotorParams, the articulated rotor's data and the aerodynamic
data aero.py reads), aero (blade elements, inflow), integrate (RK4 over sample intervals),
linearize (periodic linear models, LinearRotorModel), controls (CONTROL_NAMES, TrimError),
cache (the on-disk model cache), record (TruthRecord, per-run random streams), harmonics.
The truth node's runtime: truth_node, run_source. Parameter files: data/.
"""
