"""Rigid articulated two-bladed rotor on a 6-DOF fuselage (method.md 5.1, 5.2; study cases 1-4, 6).

    params = RotorParams.load(path=None)                 # hums_truth.params, data/articulated.yaml
    rotor  = ArticulatedRotor(params, fault=Fault('pitch_link', level=3))   # nonlinear equations
    rotor, trim = hypotheses.trimmed_rotor(params, fault, 128)              # cached trim
    lin    = hypotheses.linear_model(params, fault, SensorSet.from_names(['tip']), 128)
    rec    = truth.simulate_truth(params, fault, sensors, n_runs=150, seed=0)   # TruthRecord

Modules: rotor (ArticulatedRotor: Kane's equations of the blades and fuselage, sensor
snapshot), kinematics (rotations, Kane's partial velocities), fast_eom (numba backend of
rotor.evaluate), faults (fault table, per-blade parameters), trim (propulsive trim by Newton
shooting), hypotheses (bank, caches), truth (Monte-Carlo truth simulation), check
(`hums model check`), signatures (`hums signatures`). Shared with the elastic rotor, at package
level: params, aero, integrate, linearize, cache, record, harmonics, controls. Choices and
results: docs/rotor.md.

No names are imported here, so `hums_truth.rigid.faults` stays light (no numba at import).
"""
