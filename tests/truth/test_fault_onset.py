"""A fault that starts during a run (issue 32 item 1, rigid/onset.py): before the onset the
run is the healthy run of the same seed, after a step it converges to the damaged run of the
same seed (the switch's transient decaying), a ramp lies between them, an onset at 0 is the
damaged run; the ideal and the realistic truths; bad onsets are refused."""

import numpy as np
import pytest

from hums_sensors import SensorSet
from hums_truth.fidelity import truth_spec
from hums_truth.params import ParameterError, RotorParams
from hums_truth.rigid.faults import Fault, fault_change
from hums_truth.rigid.onset import FaultOnset, partial_fault
from hums_truth.rigid.truth import simulate_truth

N = 128


@pytest.fixture(scope='module')
def params():
    return RotorParams.load()


def _rev_error(a, b, sigma, rev):
    """max |a - b| / sigma over revolution rev."""
    sl = slice(rev * N, (rev + 1) * N)
    return float((np.abs(a[:, sl] - b[:, sl]) / sigma).max())


def test_onset_parameters_are_checked():
    for bad in ({'onset_s': -0.1}, {'onset_s': float('nan')}, {'onset_s': 0.1, 'ramp_s': -1.0},
                {'onset_s': float('inf')}, {'onset_s': True}):
        with pytest.raises(ParameterError):
            FaultOnset(**bad)
    onset = FaultOnset(1.0)
    with pytest.raises(ParameterError):
        onset.check_run(0.9, Fault('pitch_link', severity=0.05))   # after the run's end
    with pytest.raises(ParameterError):
        onset.check_run(2.0, None)   # nothing to start


def test_segments_of_a_step_and_a_ramp():
    fault = Fault('pitch_bearing', severity=1.5)
    dt = 0.001
    assert FaultOnset(0.0).segments(fault, 500, dt, 100) == [(0, fault)]
    assert FaultOnset(0.1005).segments(fault, 500, dt, 100) == [(0, None), (101, fault)]
    ramp = FaultOnset(0.1, ramp_s=0.25).segments(fault, 1000, dt, 100)   # 3 one-revolution steps
    assert [k for k, _ in ramp] == [0, 100, 200, 300]
    changes = [fault_change(f) for _, f in ramp[1:]]
    np.testing.assert_allclose(changes, np.array([1, 2, 3]) / 3 * fault_change(fault))
    assert ramp[-1][1] == fault
    assert partial_fault(fault, 0.25).factor() == pytest.approx(1.25)


@pytest.mark.parametrize('truth', ['ideal', 'realistic'])
def test_before_the_onset_healthy_after_a_step_damaged(params, truth):
    sensors = SensorSet.from_names(['tip'])
    fidelity = None if truth == 'ideal' else truth_spec('realistic')
    fault = Fault('pitch_link', severity=0.05)
    rev_s = 2 * np.pi / params.rotor_speed
    kw = dict(n_runs=2, n_revs=7, seed=9104, fidelity=fidelity, aircraft=91)
    healthy = simulate_truth(params, None, sensors, **kw)
    damaged = simulate_truth(params, fault, sensors, **kw)
    step = simulate_truth(params, fault, sensors, onset=FaultOnset(2 * rev_s), **kw)
    k_on = 2 * N
    if truth == 'ideal':
        np.testing.assert_array_equal(step.z[:, :k_on], healthy.z[:, :k_on])
    else:
        # the installed sensors' sample-time jitter reads a sample's neighbours: the last
        # sample before the onset sees a little of it
        np.testing.assert_allclose(step.z_clean[:, :k_on - 2], healthy.z_clean[:, :k_on - 2],
                                   rtol=0, atol=1e-12)
    sigma = sensors.sigma
    apart = _rev_error(healthy.z_clean, damaged.z_clean, sigma, 5)
    assert apart > 2.0   # the fault's signature: a few sensor sigmas on the tip
    after = [_rev_error(step.z_clean, damaged.z_clean, sigma, rev) for rev in (3, 4, 5, 6)]
    assert max(after) < 0.2 * apart   # the damaged run, up to the switch's decaying transient
    assert after[-1] < after[0]
    at_start = simulate_truth(params, fault, sensors, onset=FaultOnset(0.0), **kw)
    np.testing.assert_allclose(at_start.z_clean, damaged.z_clean, rtol=0, atol=1e-12)
    with pytest.raises(ParameterError):
        simulate_truth(params, fault, sensors, onset=FaultOnset(7.01 * rev_s), **kw)


def test_a_ramp_lies_between(params):
    sensors = SensorSet.from_names(['tip'])
    fault = Fault('pitch_link', severity=0.05)
    rev_s = 2 * np.pi / params.rotor_speed
    kw = dict(n_runs=1, n_revs=7, seed=9105)
    healthy = simulate_truth(params, None, sensors, **kw)
    damaged = simulate_truth(params, fault, sensors, **kw)
    ramp = simulate_truth(params, fault, sensors, onset=FaultOnset(2 * rev_s, 2.5 * rev_s), **kw)
    np.testing.assert_array_equal(ramp.z[:, :2 * N], healthy.z[:, :2 * N])
    sigma = sensors.sigma
    # during the ramp (revolutions 2-4: a third, two thirds, all of the change) it approaches
    # the damaged run, and is there after it
    to_damaged = [_rev_error(ramp.z_clean, damaged.z_clean, sigma, rev) for rev in (2, 3, 4, 6)]
    assert to_damaged[0] > to_damaged[1] > to_damaged[3]
    assert to_damaged[3] < 0.1 * _rev_error(healthy.z_clean, damaged.z_clean, sigma, 6)
    with pytest.raises(ValueError):
        simulate_truth(params, fault, sensors, onset=FaultOnset(rev_s), scatter=0.1, **kw)


def test_truth_node_parameters(params):
    """onset_s / onset_ramp_s (truth_params.py) checked before a flight, and the node's batch
    (run_source.simulate_batch) flies the onset."""
    from hums_runtime.parameters import ParameterError as NodeParameterError
    from hums_truth.run_source import simulate_batch
    from hums_truth.truth_params import PARAMS, fault_onset

    p = {spec.name: spec.default for spec in PARAMS}
    assert fault_onset(p, params.rotor_speed) is None
    rev_s = 2 * np.pi / params.rotor_speed
    for bad in ({'onset_s': 1.0}, {'onset_s': -1.0, 'onset_ramp_s': 0.1},
                {'fault': 'pitch_link', 'onset_s': 5.0 * rev_s}):
        with pytest.raises(NodeParameterError):
            fault_onset({**p, **bad}, params.rotor_speed)
    p.update(fault='pitch_link', onset_s=2.5 * rev_s, onset_ramp_s=rev_s, revs_per_run=4,
             batch_runs=1, n_runs=1, seed=9106)
    onset = fault_onset(p, params.rotor_speed)
    assert onset == FaultOnset(2.5 * rev_s, rev_s)
    sensors = SensorSet.from_names(['tip'])
    fault = Fault('pitch_link', severity=0.05)
    _, z, *_ = simulate_batch(params, fault, sensors, p, 0)
    rec = simulate_truth(params, fault, sensors, n_runs=1, n_revs=4, seed=9106, onset=onset)
    np.testing.assert_array_equal(z, rec.z)
