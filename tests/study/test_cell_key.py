"""The cell cache key (study/cells.py): a changed truth-fidelity source or magnitude, or a
changed elastic model source, must not reuse a cached cell; the ideal rigid keys stay as they were."""
import dataclasses
import hashlib
import json

from hums_mmae.study import cells
from hums_mmae.study.cells import STUDY_VERSION, CellSpec
from hums_truth import fidelity as fid
from hums_truth.rigid.hypotheses import _source_hash


def test_ideal_rigid_key_is_unchanged():
    spec = CellSpec(sensors='hub', severities='case3', level=None, truth='moisture')
    text = json.dumps([STUDY_VERSION, _source_hash(), spec.as_dict()], sort_keys=True)
    assert spec.key == hashlib.sha256(text.encode()).hexdigest()[:20]


def test_realistic_key_follows_the_fidelity_magnitudes_and_sources(monkeypatch):
    spec = CellSpec(sensors='hub', truth_model='realistic', aircraft=1)
    ideal = CellSpec(sensors='hub')
    before, ideal_before = spec.key, ideal.key
    base = fid.load_fidelity()

    def edited(path=None):
        m = {e: dict(v) for e, v in base.magnitudes.items()}
        m['turbulence']['w20_knots'] = 30.0
        return fid.Fidelity(m, base.enabled)
    monkeypatch.setattr(fid, 'load_fidelity', edited)
    assert spec.key != before
    assert ideal.key == ideal_before          # the ideal truth does not depend on them
    monkeypatch.undo()
    assert spec.key == before
    monkeypatch.setattr(cells, 'source_hash', lambda sources: 'other-code')
    assert spec.key != before and ideal.key == ideal_before


def test_elastic_key_follows_the_elastic_sources(monkeypatch):
    from hums_truth.elastic import hypotheses
    spec = CellSpec(blade='elastic', sensors='hub', level=None, truth='0.3')
    before = spec.key
    monkeypatch.setattr(hypotheses, '_source_hash', lambda: 'other-elastic-code')
    assert spec.key != before


def test_cells_differing_only_in_sensors_or_filters_fly_the_same_truth():
    """Common random numbers: the truth seed follows the truth's settings, not the filters'."""
    base = CellSpec(sensors='hub', severities='case3', level=None, truth='moisture',
                    truth_model='realistic', aircraft=1)
    same = [CellSpec(**{**base.as_dict(), **change}) for change in (
        {'sensors': 'tip', 'noise': 1e-3}, {'sensors': 'accel'}, {'process_noise_scale': 3.0},
        {'measurement_noise_scale': 2.0}, {'p_min': 1e-3}, {'tol': 0.05, 'min_runs': 20},
        {'runs': 100}, {'level': 2})]            # with a severity set the level is the bank's
    for spec in same:
        assert spec.truth_group == base.truth_group and spec.truth_seed == base.truth_seed
        assert spec.key != base.key
    other = [CellSpec(**{**base.as_dict(), **change}) for change in (
        {'truth': 'pitch_link'}, {'truth_model': 'ideal'}, {'seed': 1},
        {'severities': None, 'level': 3}, {'rotor_overrides': (('rotor', 'twist_deg', -6.0),)})]
    assert len({s.truth_group for s in other} | {base.truth_group}) == len(other) + 1
    assert len({s.truth_seed for s in other} | {base.truth_seed}) == len(other) + 1
    # another aircraft: other runs (its own group), drawn by the realistic truth from the
    # aircraft itself (fidelity.aircraft_run_seed), so the cell's seed leaves it out
    other_aircraft = CellSpec(**{**base.as_dict(), 'aircraft': 2})
    assert other_aircraft.truth_group != base.truth_group
    assert other_aircraft.truth_seed == base.truth_seed
    a = CellSpec(sensors='tip', level=2, truth='lag_damper')
    assert a.truth_group != CellSpec(sensors='tip', level=3, truth='lag_damper').truth_group
    # an elastic cell's truth effect acts on its sensors only: its ideal and realistic (sensors)
    # cells, and its aircraft, fly the same runs; its crack and the study seed do not
    elastic = CellSpec(blade='elastic', sensors='hub', level=None, truth='0.3')
    paired = CellSpec(**{**elastic.as_dict(), 'truth_model': 'sensors', 'aircraft': 1})
    assert elastic.truth_group.startswith('elastic-') and elastic.key != paired.key
    assert (paired.truth_group, paired.truth_seed) == (elastic.truth_group, elastic.truth_seed)
    for change in ({'truth': '0.5'}, {'truth': 'none'}, {'seed': 2}):
        moved = CellSpec(**{**elastic.as_dict(), **change})
        assert moved.truth_group != elastic.truth_group and moved.truth_seed != elastic.truth_seed
    assert elastic.truth_group != CellSpec(sensors='hub', level=None, truth='0.3').truth_group


def test_acquisition_environments_have_their_own_cells():
    keys = {CellSpec(sensors='hub', truth_model=p, aircraft=1).key for p in fid.PRESETS}
    groups = {CellSpec(sensors='hub', truth_model=p, aircraft=1).truth_group for p in fid.PRESETS}
    assert len(keys) == len(groups) == len(fid.PRESETS)


def test_ideal_rigid_truth_seed_is_unchanged():
    """The ideal truth's cells keep their seeds bit for bit (the aircraft stays in their hash)."""
    for aircraft in (0, 3):
        spec = CellSpec(sensors='hub', severities='case3', level=None, truth='moisture', seed=2,
                        aircraft=aircraft)
        truth = {k: v for k, v in dataclasses.asdict(spec).items() if k in cells.TRUTH_FIELDS}
        truth['level'] = None
        digest = hashlib.sha256(json.dumps(truth, sort_keys=True).encode()).hexdigest()
        assert spec.truth_seed == (int(digest[:8], 16) + 7919 * 2) % (2 ** 31)
