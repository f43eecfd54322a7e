"""One Monte-Carlo cell of the study as a plain, hashable, JSON-able task.

A cell's result is cached as JSON under <HUMS_CACHE_DIR>/cells/<key>.json, the key a hash of
the cell settings and of the model sources (hums_truth.rigid.hypotheses; for an elastic cell also
hums_truth.elastic.hypotheses), and for a truth other than the ideal one of the truth-fidelity
sources (fidelity.py, rigid/realistic.py, elastic/truth.py) and magnitudes (the truth_fidelity
section of data/articulated.yaml), so an interrupted study resumes and a repeated one costs
nothing, while a changed model or effect invalidates the cache.
The cell's seed is derived from the study seed and the settings, so the same cell gets the same
noise whichever worker, scheduler or order runs it (Dask and local runs are identical).
Cells draw their truth from the truth's settings alone (`truth_seed`: the true fault and
its severity, the truth model, the aircraft, scatter, sampling, rotor edits, the study seed; for
an elastic cell, whose truth effect acts on the sensor output only, not the truth model or the
aircraft, so case 5's ideal and realistic columns are paired; for a non-ideal rigid truth not
the aircraft either: that truth keys its runs' draws by the aircraft itself,
hums_truth.fidelity.aircraft_run_seed, so the aircraft enters them once, for every caller):
cells that differ only in the sensors, the sensor noise or the filters (Q / R compensation, the
floor, the stopping rule) fly the same runs, common random numbers. Their differences are then
paired (free of the truth's sampling noise), and the runner integrates each batch once for all
of them (`truth_group`, run_cell_group with a hums_truth.flights.FlightCache).
"""
from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import time
from pathlib import Path

from hums_truth.acquisition import DEFAULT_RUN_REVS, check_run_revs
from hums_truth.cache import cache_dir, source_hash
from hums_truth.rigid.faults import CASE3_SEVERITY
from hums_truth.rigid.hypotheses import _source_hash

# 2: rigid cells seeded by their truth alone (common random numbers, truth_seed)
# 3: elastic cells too: the ideal and the realistic column of case 5 fly the same runs
# 4: the ideal rigid truth without scatter flown as its deviation from the trimmed orbit
# 5: a non-ideal rigid truth draws its runs per aircraft itself (fidelity.aircraft_run_seed);
#    its cells' truth_seed leaves the aircraft out (the ideal cells' seeds are unchanged)
# 6: the realistic truth's governor oscillation has each run's own phase (runs of a flight
#    no longer share one rotor-speed profile)
# 7: the realistic truth's gust is the disk's linear fit of the frozen field (E17), not the
#    local gradient at the hub; a varying rotor speed settles 10 revolutions, not 2
STUDY_VERSION = 7

# the settings that define a rigid cell's truth runs (everything else is the filters' or sensors')
TRUTH_FIELDS = ('truth', 'level', 'severities', 'seed', 'scatter', 'samples_per_rev', 'blade',
                'truth_model', 'aircraft', 'rotor_overrides')
# truth settings added later: in a truth's digest only away from their default, so the cells
# cached before keep their truth runs (the paper's 5-revolution runs their seeds)
LATER_TRUTH_FIELDS = {'revs': DEFAULT_RUN_REVS}
# an elastic cell's: its truth's only effect acts on the sensor output (the installed hub-load
# sensors' errors, hums_truth.elastic.truth.ELASTIC_EFFECTS), so neither the truth model nor
# the aircraft (whose sensors they are) changes the flight or its noise draws
ELASTIC_TRUTH_FIELDS = tuple(f for f in TRUTH_FIELDS if f not in ('truth_model', 'aircraft'))
# the banks a rigid cell can run (study case 10): today's, or the disturbance-aware one
# (study/disturbance.disturbance_aware_setup of today's); and the detectors
BANKS = ('standard', 'disturbance_aware', 'disturbance_aware_e31', 'disturbance_aware_e37',
         'tacho_aware_e37')
DETECTORS = ('bank', 'classical')


@dataclasses.dataclass(frozen=True)
class CellSpec:
    sensors: str = 'tip'
    noise: float | None = None        # tip sigma [m, rad]; None = nominal sigma of each group
    level: int | None = 3             # bank damage level, or None with severities
    severities: str | None = None     # 'case3': the one-level set of study cases 3, 4, 7
    truth: str = 'none'               # true fault ('none' = undamaged), at the bank's level
    runs: int = 150
    seed: int = 0
    scatter: float = 0.0              # blade-to-blade parameter variation of the truth
    process_noise_scale: float = 1.0  # filters' Q compensation
    samples_per_rev: int = 128
    p_min: float = 5e-4
    tol: float = 0.03
    min_runs: int = 50
    blade: str = 'rigid'              # 'elastic': study case 5, truth = crack location x/R or 'none'
    truth_model: str = 'ideal'        # the truth's fidelity (hums_truth.fidelity: ideal, realistic, effects)
    aircraft: int = 0                 # the as-built aircraft's seed
    measurement_noise_scale: float = 1.0   # filters' R compensation
    # edits of the rotor's data/articulated.yaml for truth and filters alike, ((section, key,
    # value), ...): the rotor-model variants of hums_mmae.study.sensitivity
    rotor_overrides: tuple = ()
    # the single run's length in revolutions (hums_truth.acquisition; the paper's 5 by default):
    # part of the key and of the truth runs, so a 5- and a 50-revolution cell never share either
    revs: int = DEFAULT_RUN_REVS
    # study case 10 (study/disturbance.py): the bank (BANKS), its calibration on this many
    # healthy runs of the cell's own aircraft and truth (`hums calibrate --simulate`, runs of the
    # cell's length; 0: uncalibrated), and the detector (DETECTORS; 'classical': study/classical.py
    # on the same truth runs, trained on calibration_runs healthy runs, the calibration's flights)
    bank: str = 'standard'
    calibration_runs: int = 0
    detector: str = 'bank'
    # issue 32: the true fault starts this long after each run's first sample (s; a step,
    # hums_truth rigid/onset.py); < 0: damaged from the first sample
    onset_s: float = -1.0

    # fields added after cells were cached: left out of the key (and seed) at their defaults,
    # so the cells of the ideal truth keep their cached results
    _LATER = {'truth_model': 'ideal', 'aircraft': 0, 'measurement_noise_scale': 1.0,
              'rotor_overrides': (), 'revs': DEFAULT_RUN_REVS, 'bank': 'standard',
              'calibration_runs': 0, 'detector': 'bank', 'onset_s': -1.0}

    def __post_init__(self):   # lists from JSON or Dask -> the hashable tuples of the key
        object.__setattr__(self, 'rotor_overrides',
                           tuple(tuple(item) for item in self.rotor_overrides))
        object.__setattr__(self, 'revs', check_run_revs(self.revs, 'CellSpec.revs'))
        for name, allowed in (('bank', BANKS), ('detector', DETECTORS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f'CellSpec.{name} = {getattr(self, name)!r}: one of {allowed}')
        if not (isinstance(self.calibration_runs, int) and self.calibration_runs >= 0):
            raise ValueError(f'CellSpec.calibration_runs = {self.calibration_runs!r}: >= 0')
        if self.blade == 'elastic' and (self.bank, self.calibration_runs, self.detector) != \
                ('standard', 0, 'bank'):
            raise ValueError('an elastic cell has the standard, uncalibrated bank only')
        if self.onset_s >= 0 and (self.blade != 'rigid' or self.detector != 'bank'
                                  or self.truth == 'none'):
            raise ValueError('CellSpec.onset_s: a fault onset is a rigid bank cell of a fault')

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        for name, default in self._LATER.items():
            if out[name] == default:
                del out[name]
        return out

    @property
    def key(self) -> str:
        parts = [STUDY_VERSION, _source_hash(), self.as_dict()]
        # appended only where they apply, so the keys of rigid ideal cells stay as they were
        if self.blade == 'elastic':
            from hums_truth.elastic.hypotheses import _source_hash as elastic_source_hash
            parts.append(elastic_source_hash())
        if self.truth_model != 'ideal':
            parts.append(fidelity_key())
        if self.bank != 'standard':     # what the bank is, so a changed set-up is a new cell
            parts.append(setup_key(self.bank_setup()))
        if self.calibration_runs:
            parts.append(calibration_rule_key())
        if self.detector == 'classical':
            parts.append(classical_key())
        from hums_mmae.study.bank_variants import INNOVATION_VARIANTS
        if self.bank in INNOVATION_VARIANTS:
            parts.append(innovation_decision_key())
        text = json.dumps(parts, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    @property
    def cell_seed(self) -> int:
        settings = {k: v for k, v in self.as_dict().items() if k != 'seed'}
        digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()
        return (int(digest[:8], 16) + 7919 * int(self.seed)) % (2 ** 31)

    @property
    def truth_group(self) -> str:
        """What the cell's truth runs depend on, as a key: cells with the same key fly the same
        runs (an elastic cell's key starts with 'elastic-')."""
        elastic = self.blade == 'elastic'
        return ('elastic-' if elastic else '') + self._truth_digest(
            ELASTIC_TRUTH_FIELDS if elastic else TRUTH_FIELDS)

    def _truth_digest(self, fields) -> str:
        truth = {k: v for k, v in dataclasses.asdict(self).items() if k in fields}
        for name, default in LATER_TRUTH_FIELDS.items():
            if getattr(self, name) != default:
                truth[name] = getattr(self, name)
        if self.severities is not None:
            truth['level'] = None            # the severity set, not the bank level, sets the truth
        return hashlib.sha256(json.dumps(truth, sort_keys=True).encode()).hexdigest()[:20]

    @property
    def truth_seed(self) -> int:
        """The Monte-Carlo seed of a cell's truth: from its truth group and the study seed; for
        a non-ideal rigid truth without the aircraft, which that truth mixes into its runs'
        draws itself (one mechanism: hums_truth.fidelity.aircraft_run_seed)."""
        if self.blade == 'elastic':
            return (int(self.truth_group[8:16], 16) + 7919 * int(self.seed)) % (2 ** 31)
        if self.truth_model == 'ideal':
            return (int(self.truth_group[:8], 16) + 7919 * int(self.seed)) % (2 ** 31)
        digest = self._truth_digest(tuple(f for f in TRUTH_FIELDS if f != 'aircraft'))
        return (int(digest[:8], 16) + 7919 * int(self.seed)) % (2 ** 31)

    def bank_setup(self):
        from hums_mmae.core.bank_setup import BankSetup
        from hums_mmae.study.rigid import sensor_set
        severities = CASE3_SEVERITY if self.severities == 'case3' else None
        setup = BankSetup(sensor_set(self.sensors, self.noise),
                          level=None if severities else self.level, severities=severities,
                          samples_per_rev=self.samples_per_rev, p_min=self.p_min,
                          process_noise_scale=self.process_noise_scale,
                          measurement_noise_scale=self.measurement_noise_scale,
                          params_path=self.params_path)
        if self.bank != 'standard':
            from hums_mmae.study.bank_variants import BANK_VARIANTS, disturbance_aware_setup
            setup = disturbance_aware_setup(setup, **BANK_VARIANTS[self.bank])
        return setup

    @property
    def params_path(self) -> str | None:
        """The rotor parameter file of this cell: the packaged one, or its edited copy."""
        if not self.rotor_overrides:
            return None
        from hums_mmae.study.bank_variants import rotor_params_path
        return rotor_params_path(self.rotor_overrides)


def fidelity_key() -> list:
    """What a non-ideal truth depends on beyond the model: the sources of its effects and the
    packaged magnitudes (a changed magnitude or effect code must not reuse a cached cell)."""
    from hums_truth import fidelity
    from hums_truth.elastic import truth as elastic_truth
    from hums_truth.rigid import realistic
    sources = [Path(m.__file__) for m in (fidelity, realistic, elastic_truth)]
    return [source_hash(sources), fidelity.load_fidelity().as_dict()['magnitudes']]


def setup_key(setup) -> dict:
    """A bank set-up as JSON-able settings (every BankSetup field; the sensors by their channels
    and noise; not a calibration file's path): a field added to BankSetup enters it by itself."""
    out = {}
    later = getattr(setup, 'LATER_FIELDS', {})
    for f in dataclasses.fields(setup):
        value = getattr(setup, f.name)
        if f.name in later and value == later[f.name]:
            continue
        if f.name == 'sensors':
            out[f.name] = {'channels': list(value.channels), 'noise': value.noise}
        elif f.name != 'calibration_path':
            out[f.name] = json.loads(json.dumps(value, sort_keys=True, default=str))
    return out


def calibration_rule_key() -> list:
    """What a cell's calibration depends on beyond its cell settings (study/calibrated.py's rule,
    harmonics and seed stream)."""
    from hums_mmae.core.calibration import DEFAULT_HARMONICS
    from hums_mmae.study.calibrated import CALIBRATION_RULE, CALIBRATION_SEED
    return ['calibration', CALIBRATION_RULE, DEFAULT_HARMONICS, CALIBRATION_SEED]


def innovation_decision_key() -> list:
    """E36/E37's source (core/innovation_decision.py): what its calibrations learn and its
    cells decide."""
    from hums_mmae.core import innovation_decision
    return ['innovation_decision', source_hash([Path(innovation_decision.__file__)])]


def classical_key() -> list:
    """The classical detector's sources (core/classical.py, study/classical.py): its cell is its
    code."""
    from hums_mmae.core import classical as core_classical
    from hums_mmae.study import classical as study_classical
    return ['classical', source_hash([Path(core_classical.__file__), Path(study_classical.__file__)])]


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock next to `path` (two workers needing the same calibration: one makes
    it, the other waits and reads it)."""
    with open(path.with_suffix('.lock'), 'w') as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def cell_calibration(spec: CellSpec, setup, flights=None) -> Path:
    """The calibration of a cell's bank (cached under <cache>/calibrations): `hums calibrate
    --simulate` on spec.calibration_runs healthy runs of the cell's own aircraft and truth, of
    the cell's run length, with case 9's seed stream (CALIBRATION_SEED + aircraft: the flights
    the classical detector of the same cell trains on), known inputs as the bank takes them.
    flights: the FlightCache those runs are flown through (training_flights)."""
    from hums_mmae.core.calibration import DEFAULT_HARMONICS
    from hums_mmae.study.calibrated import CALIBRATION_SEED
    from hums_mmae.tools.calibrate import calibrate_runs, simulated_runs
    from hums_truth.fidelity import truth_spec
    parts = [STUDY_VERSION, _source_hash(), setup_key(setup), spec.truth_model, spec.aircraft,
             spec.calibration_runs, spec.revs, calibration_rule_key()]
    if setup.decision == 'innovation_tsa':
        parts.append(innovation_decision_key())
    if spec.truth_model != 'ideal':
        parts.append(fidelity_key())
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:20]
    folder = cache_dir() / 'calibrations'
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'cell-{key}.json'
    with _file_lock(path):
        if not path.exists():
            z, u, u_history, provenance = simulated_runs(
                setup, truth_spec(spec.truth_model, setup.params_path), spec.aircraft,
                spec.calibration_runs, CALIBRATION_SEED + spec.aircraft, spec.revs,
                with_inputs=True, with_history=True, flights=flights)
            tmp = path.with_suffix('.tmp')
            calibrate_runs(setup, z, provenance, DEFAULT_HARMONICS, u=u,
                           u_history=u_history).save(tmp)
            tmp.replace(path)
    return path


def cells_dir() -> Path:
    """<HUMS_CELL_CACHE_DIR> if set (e.g. to compare two schedulers), else <cache>/cells."""
    path = Path(os.environ['HUMS_CELL_CACHE_DIR']) if os.environ.get('HUMS_CELL_CACHE_DIR') \
        else cache_dir() / 'cells'
    path.mkdir(parents=True, exist_ok=True)
    return path


def cell_path(spec: CellSpec) -> Path:
    return cells_dir() / f'{spec.key}.json'


def cached_result(spec: CellSpec) -> dict | None:
    path = cell_path(spec)
    if path.exists():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:      # a torn write: recompute
            return None
    return None


def _elastic_setup(spec: CellSpec):
    from hums_mmae.study.elastic import ElasticBankSetup
    return ElasticBankSetup(samples_per_rev=spec.samples_per_rev, p_min=spec.p_min,
                            process_noise_scale=spec.process_noise_scale)


# The healthy runs of the calibrations and of the classical detector's training (CALIBRATION_SEED
# + aircraft): the same runs for every sensor set, bank and true case of an aircraft, truth and
# run length, i.e. for cells of several truth groups (each with its own FlightCache). Kept per
# process (a Dask worker keeps its own): each set is integrated once per process instead of once
# per calibration and per truth group (case 10: 9 calibrations and 5 truth groups' classical
# cells of each aircraft, environment and length flew the same 30 runs 14 times). A 50-revolution
# set of 30 runs is 28 MB (ALL_GROUPS' 18 channels).
TRAINING_FLIGHTS_BYTES = 256 * 2 ** 20
_TRAINING_FLIGHTS = None


def training_flights():
    """This process's FlightCache of calibration and training runs (above)."""
    global _TRAINING_FLIGHTS
    if _TRAINING_FLIGHTS is None:
        from hums_truth.flights import FlightCache
        _TRAINING_FLIGHTS = FlightCache(TRAINING_FLIGHTS_BYTES)
    return _TRAINING_FLIGHTS


def run_cell_group(spec_dicts: list) -> list:
    """Run (or read back) cells of one truth group in turn, sharing their flights; the Dask
    task function."""
    from hums_truth.flights import FlightCache
    flights = FlightCache()
    return [run_cell(spec, flights) for spec in spec_dicts]


def run_cell(spec_dict: dict, flights=None) -> dict:
    """Run (or read back) one cell. flights: the FlightCache of its truth group (rigid cells)."""
    from hums_mmae.study.rigid import study_cell
    use_shared_gain_cache()
    spec = CellSpec(**spec_dict)
    hit = cached_result(spec)
    if hit is not None:
        hit['cached'] = True
        return hit
    if spec.blade == 'elastic':
        from hums_mmae.study.elastic import elastic_study_cell
        result = elastic_study_cell(spec.truth, runs=spec.runs, seed=spec.truth_seed, tol=spec.tol,
                                    min_runs=spec.min_runs, setup=_elastic_setup(spec),
                                    truth=spec.truth_model, aircraft=spec.aircraft,
                                    flights=flights, revs=spec.revs)
    else:
        setup = spec.bank_setup()
        severity = None
        if setup.severities is not None and spec.truth != 'none':
            severity = setup.severities[spec.truth]
        common = dict(runs=spec.runs, seed=spec.truth_seed, severity=severity, scatter=spec.scatter,
                      tol=spec.tol, min_runs=spec.min_runs, truth=spec.truth_model,
                      aircraft=spec.aircraft, flights=flights, revs=spec.revs)
        if spec.detector == 'classical':
            from hums_mmae.study.classical import TRAINING_RUNS, classical_study_cell
            result = classical_study_cell(setup, spec.truth, **common,
                                          training_runs=spec.calibration_runs or TRAINING_RUNS,
                                          training_flights=training_flights())
        else:
            t_cal = time.perf_counter()
            if spec.calibration_runs:   # made once per bank, aircraft, truth and run length
                setup = dataclasses.replace(setup, calibration_path=str(
                    cell_calibration(spec, setup, training_flights())))
            t_cal = time.perf_counter() - t_cal
            onset = None
            if spec.onset_s >= 0:
                from hums_truth.rigid.onset import FaultOnset
                onset = FaultOnset(float(spec.onset_s))
            result = study_cell(setup, spec.truth, **common, onset=onset)
            result['calibration_time_s'] = t_cal
    result['spec'] = spec.as_dict()
    result['key'] = spec.key
    path = cell_path(spec)
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(result))
    tmp.replace(path)
    result['cached'] = False
    return result


def use_shared_gain_cache() -> None:
    """The banks' periodic Riccati solutions (the bulk of a bank's build) kept as files next to
    the model cache: every Dask worker and every later run of the same bank reads them instead
    of solving them again (riccati.set_disk_cache; the MMAE node does the same)."""
    from hums_mmae.core import riccati

    riccati.set_disk_cache(cache_dir())


def build_models(setup_dict: dict) -> str:
    """Trim and linearize every hypothesis of a bank (fills the model cache); a Dask task."""
    spec = CellSpec(**setup_dict)
    if spec.blade == 'elastic':
        _elastic_setup(spec).models()
    else:
        spec.bank_setup().linearize()
    return spec.key
