"""Rotor-model sensitivity tables beside study cases 3 and 4 (issue 15 items 1 and 3): the
variants' parameter files, their cells' cache keys, and what the variants do to the bank."""
import pytest

from hums_mmae.study.cases import StudySettings
from hums_mmae.study.cells import CellSpec
from hums_mmae.study.sensitivity import (
    HOLD_VARIANTS,
    PITCH_DAMPER_VARIANTS,
    hold_specs,
    pitch_damper_specs,
    rotor_params_path,
)
from hums_truth.params import RotorParams


def test_variant_parameter_files_carry_their_edit_and_nothing_else():
    base = RotorParams.load()
    elastic = RotorParams.load(rotor_params_path(PITCH_DAMPER_VARIANTS['elastic']))
    former = RotorParams.load(rotor_params_path(HOLD_VARIANTS['former']))
    assert base.pitch_damper_rate == 'total' and elastic.pitch_damper_rate == 'elastic'
    assert base.hold_frequency_position == 0.1 and former.hold_frequency_position == 0.5
    assert elastic.replace(pitch_damper_rate='total') == base
    assert former.replace(hold_frequency_position=0.1) == base
    with pytest.raises(ValueError, match='rotor.pitch_damper'):
        rotor_params_path((('rotor', 'pitch_damper', 'elastic'),))


def test_packaged_variant_is_the_case_cell_and_an_edit_is_a_new_cell():
    """The packaged model's cells keep the keys (and cache) of the case-3/4 cells; an edited
    rotor gets its own key, seed and parameter file, lists from JSON give the same key."""
    s = StudySettings()
    plain = s.spec(sensors='accel', severities='case3', truth='pitch_bearing')
    pd = pitch_damper_specs(s)
    assert pd[('pitch_damper', 'accel', 'total', 'pitch_bearing')].key == plain.key
    edited = pd[('pitch_damper', 'accel', 'elastic', 'pitch_bearing')]
    assert edited.key != plain.key and edited.cell_seed != plain.cell_seed
    assert edited.truth_seed != plain.truth_seed      # another rotor: other truth runs
    assert edited.params_path and plain.params_path is None
    assert edited.bank_setup().params().pitch_damper_rate == 'elastic'
    again = CellSpec(**{**edited.as_dict(), 'rotor_overrides': [list(v) for v in edited.rotor_overrides]})
    assert again.key == edited.key
    hold = hold_specs(s)
    assert hold[('hold', 'hub', 'split', 'none')].key == s.spec(sensors='hub', severities='case3').key
    assert hold[('hold', 'hub', 'former', 'none')].bank_setup().params().hold_frequency_position == 0.5


def test_friction_fault_mixes_with_the_baseline_when_the_damper_sees_the_elastic_rate_only():
    """Issue 15 item 3: with the bearing damper on the total rate, friction x1.5 adds a 1/rev
    moment (the cyclic command rate is ~10x the elastic one) that the accelerometers identify;
    on the elastic rate only, that moment is gone and the friction hypothesis mixes with the
    baseline. 30 runs per cell: a gap of >= 0.2 in p_I is several standard errors."""
    from hums_mmae.study.cells import run_cell
    s = StudySettings(runs=30, min_runs=30)
    specs = pitch_damper_specs(s)
    total = run_cell(specs[('pitch_damper', 'accel', 'total', 'pitch_bearing')].as_dict())
    elastic = run_cell(specs[('pitch_damper', 'accel', 'elastic', 'pitch_bearing')].as_dict())
    assert total['p_i'] >= 0.85
    assert elastic['p_i'] <= total['p_i'] - 0.2
    baseline = elastic['names'].index('baseline')
    assert elastic['identified_counts'][baseline] > total['identified_counts'][baseline]
