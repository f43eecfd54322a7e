"""Property tests of the model builders over the documented parameter ranges, and bad input."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hums_sensors import SensorError, SensorSet
from hums_truth.integrate import check_samples_per_rev
from hums_truth.params import ParameterError, RotorParams
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.rotor import ArticulatedRotor

BASE = RotorParams.load()

param_values = st.fixed_dictionaries({
    'radius': st.floats(5.0, 9.0),
    'chord': st.floats(0.3, 1.0),
    'rotor_speed': st.floats(25.0, 45.0),
    'mass_per_length': st.floats(8.0, 40.0),
    'hinge_offset': st.floats(0.0, 0.6),
    'pitch_inertia': st.floats(0.5, 10.0),
    'pitch_link_stiffness': st.floats(2e5, 5e6),
    'lag_damping': st.floats(0.0, 1e4),
    'advance_ratio': st.floats(0.0, 0.4),
})
states = st.lists(st.floats(-0.1, 0.1), min_size=24, max_size=24)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=param_values, state=states, t=st.floats(0.0, 1.0),
       fault=st.sampled_from([None, 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture']))
def test_mass_matrix_symmetric_positive_and_outputs_finite(values, state, t, fault):
    params = BASE.replace(**values)
    rotor = ArticulatedRotor(params, None if fault is None else Fault(fault, level=5))
    x = np.array(state)[None] * np.concatenate([np.ones(12), np.full(12, 10.0)])
    xdot, snap = rotor.evaluate(x, np.array([t]), np.array([0.15, 0.02, -0.05, 0.1]), snapshot=True)
    mass = snap['mass_matrix'][0]
    assert np.all(np.isfinite(xdot))
    assert np.abs(mass - mass.T).max() <= 1e-9 * np.abs(mass).max()
    assert np.linalg.eigvalsh(mass).min() > 0.0
    for key in ('hub_wrench', 'fuselage_acceleration', 'tip_pitch'):
        assert np.all(np.isfinite(snap[key]))


@pytest.mark.parametrize('key, value', [('pitch_link_stiffness', -1e6), ('lag_damping', -1.0),
                                        ('radius', 0.0), ('advance_ratio', 0.9),
                                        ('mass_per_length', float('nan'))])
def test_parameters_outside_ranges_are_named(key, value):
    with pytest.raises(ParameterError, match=key):
        BASE.replace(**{key: value})


def test_parameter_file_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('rotor: {radius: 7.1}\n')
    with pytest.raises(ParameterError, match='missing'):
        RotorParams.load(bad)
    text = (BASE_FILE := RotorParams.load.__globals__['resources'].files('hums_truth')
            .joinpath('data/articulated.yaml').read_text())
    assert BASE_FILE
    bad.write_text(text.replace('chord: 0.76', 'chord: wide'))
    with pytest.raises(ParameterError, match='chord'):
        RotorParams.load(bad)


@pytest.mark.parametrize('kwargs, match', [
    ({'name': 'tail_rotor', 'level': 1}, 'unknown fault'),
    ({'name': 'pitch_link', 'level': 0}, 'level'),
    ({'name': 'pitch_link', 'level': 6}, 'level'),
    ({'name': 'pitch_link', 'severity': 1.5}, 'severity'),
    ({'name': 'pitch_link', 'level': 1, 'blade': 2}, 'blade'),
])
def test_fault_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Fault(**kwargs)


def test_fault_levels_follow_the_spec_table():
    assert Fault('pitch_link', level=1).factor() == pytest.approx(0.90)
    assert Fault('pitch_link', level=5).factor() == pytest.approx(0.70)
    assert Fault('lag_damper', level=3).factor() == pytest.approx(0.32)
    assert Fault('lag_damper', level=5).factor() == pytest.approx(0.32)   # its last level
    assert Fault('pitch_bearing', level=1).factor() == pytest.approx(4.0)
    assert Fault('moisture', level=5).factor() == pytest.approx(1.04)


@pytest.mark.parametrize('n', [31, 513, 100.5, -1])
def test_samples_per_rev_range(n):
    with pytest.raises(ValueError, match='samples_per_rev'):
        check_samples_per_rev(n)


def test_sensor_errors():
    with pytest.raises(SensorError, match='unknown sensor'):
        SensorSet.from_names(['lidar'])
    with pytest.raises(SensorError, match='positive'):
        SensorSet.from_names(['tip'], noise={'tip': -1e-3})
    with pytest.raises(SensorError, match='not in the set'):
        SensorSet.from_names(['tip'], noise={'hub': 1e3})
    s = SensorSet.from_names('tip,accel')
    assert len(s.channels) == 12 and s.groups['accel'] == slice(6, 12)
