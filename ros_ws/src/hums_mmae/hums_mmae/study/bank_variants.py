"""The study's bank and rotor variants that a cell's set-up is built from: a leaf module (only
the standard library, yaml and hums_truth), so that study/cells.py needs neither case 10's
module nor the sensitivity tables' (issue 28.14: cells -> sensitivity -> runner -> cells and
cells -> disturbance -> cells were import circles). disturbance.py and sensitivity.py re-export
what they used to define here."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from importlib import resources

import yaml

from hums_truth.cache import cache_dir
from hums_truth.params import RotorParams

# The disturbance-aware bank's options beyond E16 and E18, measured in case 10 (docs/method.md
# section 8): the warm start from the rotor-speed history (E30) and the evidence decision at
# the classical detector's design p_FA (E31). CellSpec bank name -> BankSetup fields.
WARM_START_REVS = 20          # core/warm_start.WARM_START_REVS (not imported: a leaf module)
BANK_VARIANTS = {
    'disturbance_aware': {},
    'disturbance_aware_e31': {'warm_start_revs': WARM_START_REVS, 'decision': 'evidence',
                              'design_p_fa': 0.05},
    # the same with E36/E37's decision: detection on the TSA of the baseline's innovations
    'disturbance_aware_e37': {'warm_start_revs': WARM_START_REVS, 'decision': 'innovation_tsa',
                              'design_p_fa': 0.05},
    # E37 on the innovations of the tacho-aware filters WITHOUT the gust's shaping states: the
    # TSA averages the gust's non-periodic response out and C_s learns its periodic remainder,
    # while the gust states of the filters take up part of the faults' periodic signatures
    # (measured, case 10: the pitch bearing's d' in E36's features 2.3 -> 4.9 at 100 ft)
    'tacho_aware_e37': {'warm_start_revs': WARM_START_REVS, 'decision': 'innovation_tsa',
                        'design_p_fa': 0.05, 'gust_model': 'none'},
}
# the variants that decide by E36/E37 (their cells and calibrations keyed on its source)
INNOVATION_VARIANTS = tuple(name for name, v in BANK_VARIANTS.items()
                            if v.get('decision') == 'innovation_tsa')


def disturbance_aware_setup(setup, **options):
    """The disturbance-aware bank built from a standard BankSetup (study case 10's column, the
    CellSpec bank 'disturbance_aware'): the one place that says what that bank is.

    The filters take the tacho-measured rotor speed and its rate as known inputs (E16,
    docs/method.md 2.1) and are augmented with the gust's shaping states (E18, 2.2), whose
    intensity and scale their calibration learns from the aircraft's healthy runs. `options`:
    further BankSetup fields given as field=value. The cells' cache keys hold every BankSetup
    field of the set-up returned here (cells.setup_key), so a change of this function that
    changes the set-up makes new cells, never reuses the old ones."""
    # a variant's options win: tacho_aware_e37 turns the gust states off
    fields = {'known_inputs': 'rotor_speed', 'gust_model': 'dryden', **options}
    return dataclasses.replace(setup, **fields)


def rotor_params_path(overrides) -> str:
    """Path of data/articulated.yaml with `overrides` ((section, key, value), ...) applied,
    validated by RotorParams.load (ParameterError names a bad key or value)."""
    overrides = tuple(tuple(item) for item in overrides)
    doc = yaml.safe_load(resources.files('hums_truth').joinpath('data/articulated.yaml').read_text())
    for item in overrides:
        if len(item) != 3:
            raise ValueError(f'rotor override {item!r}: (section, key, value)')
        section, key, value = item
        if section not in doc or key not in doc[section]:
            raise ValueError(f'rotor override {section}.{key}: no such parameter in articulated.yaml')
        doc[section][key] = value
    digest = hashlib.sha256(json.dumps(overrides, sort_keys=True).encode()).hexdigest()[:16]
    folder = cache_dir() / 'params'
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'articulated-{digest}.yaml'
    if not path.exists():
        text = ('# data/articulated.yaml with the edits ' + json.dumps(overrides)
                + ' (hums_mmae.study.sensitivity)\n' + yaml.safe_dump(doc, sort_keys=False))
        tmp = path.with_suffix('.tmp')
        tmp.write_text(text)
        RotorParams.load(tmp)
        tmp.replace(path)
    return str(path)
