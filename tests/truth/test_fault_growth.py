"""A fault growing with flight hours (issue 31, rigid/growth.py) and the truth's per-run fault
change (realistic.run_changes, run_fault_changes): the laws as stated, the fault's own change
per run flies the very record of the fault, a change per run moves the faulty blade's
parameter by exactly that change, the spread's per-run changes are the truth's draws."""

import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.fidelity import truth_spec
from hums_truth.params import ParameterError, RotorParams
from hums_truth.rigid.faults import Fault, change_factor, fault_change
from hums_truth.rigid.growth import FaultGrowth
from hums_truth.rigid.realistic import run_fault_changes
from hums_truth.rigid.truth import simulate_truth


def test_laws():
    g = FaultGrowth('pitch_link', 'linear', onset_h=20.0, rate_per_h=0.003)
    assert g.change(10.0) == 0.0
    assert g.change([20.0, 120.0]) == pytest.approx([0.0, 0.3])
    assert g.hours_to(0.3) == pytest.approx(120.0)
    e = FaultGrowth('moisture', 'exponential', onset_h=10.0, initial=0.004, time_constant_h=40.0)
    assert e.change(5.0) == 0.0
    assert e.change(50.0) == pytest.approx(0.004 * np.e)
    assert e.hours_to(0.004 * np.e) == pytest.approx(50.0)
    with pytest.raises(ParameterError):
        FaultGrowth('pitch_link', 'linear', rate_per_h=0.0)
    with pytest.raises(ParameterError):
        FaultGrowth('pitch_link', 'cubic', rate_per_h=1.0)


def test_change_and_factor():
    for f in (Fault('pitch_link', severity=0.2), Fault('pitch_bearing', severity=6.0),
              Fault('moisture', severity=0.03)):
        assert change_factor(f.name, fault_change(f)) == pytest.approx(f.factor())


def test_run_changes_fly_the_faults_own_record_and_the_spreads_draws():
    params = RotorParams.load()
    sensors = SensorSet.from_names(['hub'])
    fid = truth_spec('realistic')
    fault = Fault('pitch_link', severity=0.05)
    kw = dict(n_runs=3, n_revs=1, seed=5, fidelity=fid, aircraft=1)
    a = simulate_truth(params, fault, sensors, **kw)
    b = simulate_truth(params, fault, sensors, run_changes=[0.05] * 3, **kw)
    np.testing.assert_array_equal(a.z, b.z)
    c = run_fault_changes(fault, fid, 1, 5, 0, 3)
    assert np.all(np.abs(c / 0.05 - 1.0) <= fid['severity_spread']['spread'] + 1e-12)
    assert np.unique(c).size == 3
    # a healthy blade (change 0) flown about the fault's trim differs from the fault's runs
    h = simulate_truth(params, fault, sensors, run_changes=[0.0] * 3, **kw)
    assert not np.allclose(h.z_clean, a.z_clean)
    with pytest.raises(ValueError):
        simulate_truth(params, fault, sensors, n_runs=1, n_revs=1, run_changes=[0.1])
