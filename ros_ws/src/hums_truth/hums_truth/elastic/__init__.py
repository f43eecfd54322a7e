"""Hingeless two-bladed rotor with elastic blades on a fixed shaft (method.md 5.3, study case 5).

    ep    = ElasticParams.load(path=None)                 # data/elastic.yaml, validated
    rotor = ElasticRotor(ep, crack=Crack(0.3), n_modes=6)   # nonlinear modal equations
    rotor, trim = hypotheses.trimmed_rotor(ep, crack, n_modes)          # cached trim
    lin   = hypotheses.linear_model(ep, crack, SensorSet(['hub']))      # LinearRotorModel
    rec   = truth.simulate_truth(ep, crack, sensors, n_runs=150, seed=0)  # TruthRecord

Modules: params (data, Crack, errors), beam (finite elements, closed forms, crack-to-element
map), blade (one blade: FE structure, modes, modal projection), rotor (the two-bladed rotor's
equations and hub loads), trim, linear (filter models), hypotheses (bank, caches), truth,
check (`hums model check --blade elastic`), signatures. Choices and results: docs/elastic.md.
"""
from .params import (
                     Crack,
                     CrackDepthError,
                     CrackLocationError,
                     ElasticParameterError,
                     ElasticParams,
                     MeshError,
                     StiffnessReductionError,
)
from .rotor import ElasticRotor

__all__ = ['Crack', 'CrackDepthError', 'CrackLocationError', 'ElasticParameterError', 'ElasticParams', 'MeshError',
           'StiffnessReductionError', 'ElasticRotor']
