"""Study case 5: crack localisation on the hingeless elastic rotor with hub loads.

The functions the CLI calls (docs/elastic.md):

    elastic_model_check(params_path=None, samples_per_rev=128, quick=False) -> dict
        `hums model check --blade elastic --json`
    write_elastic_signatures(out_dir, params_path=None, samples_per_rev=128, sensors='hub') -> dict
        `hums signatures --blade elastic --sensors hub --out DIR`
    elastic_study_cell(crack, runs=150, seed=0, ...) -> dict
        `hums study cell --blade elastic --sensors hub --crack 0.3 --runs 150 --json`
    elastic_crack_table(runs=150, seed=0, ...) -> dict
        `hums study crack --json`

A cell: the truth (hums_truth.elastic.truth, nonlinear, modes.truth modes per blade, fresh seeds
per batch) flies all runs of a batch as arrays; the bank of J = 5 filters (undamaged and cracks
at the filter locations, each the reduced linear model of its hypothesis about its own trim,
hums_truth.elastic.hypotheses.linear_model) filters the batch at once
(hums_mmae.core.montecarlo.monte_carlo_cell). True cracks lie between the filter locations, never on
one, so a run's identification counts as correct (p_I) when it names the filter hypothesis
nearest to the true location (0.1, 0.2 -> 0.15; 0.3, 0.4 -> 0.35; 0.5, 0.6 -> 0.55; 0.7, 0.8,
0.9 -> 0.75); p_D counts any crack hypothesis.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.bank_setup import discrete_model
from hums_mmae.core.montecarlo import monte_carlo_cell
from hums_sensors import SensorSet
from hums_truth.acquisition import DEFAULT_RUN_REVS, check_run_revs
from hums_truth.elastic.hypotheses import bank_hypotheses, check_hypothesis_mesh, linear_model
from hums_truth.elastic.params import Crack, ElasticParams, check_location, check_reduction, crack_name
from hums_truth.elastic.threads import single_blas_thread
from hums_truth.elastic.truth import simulate_truth

UNDAMAGED = ('none', 'undamaged', 'baseline')


def parse_crack(crack) -> float | None:
    """None / 'none' / 'undamaged' -> None; a number or numeric string -> x/R in (0, 1)
    (CrackLocationError otherwise)."""
    if crack is None or (isinstance(crack, str) and crack.strip().lower() in UNDAMAGED):
        return None
    return check_location(crack, 'crack')


def nearest_hypothesis(location: float | None, filter_locations) -> int:
    """Bank index of the filter hypothesis a true crack should be identified as (0: undamaged)."""
    if location is None:
        return 0
    dist = np.abs(np.asarray(filter_locations, float) - location)
    return int(np.argmin(dist)) + 1


@dataclass(frozen=True)
class ElasticBankSetup:
    """Everything that defines the crack bank (parameters, sensors, discretization, floor)."""

    params_path: str | None = None
    samples_per_rev: int = 128
    p_min: float = 5e-4
    noise: float | None = None              # sensor sigma of the group; default its nominal
                                            # (hub 1 kN / 1 kN m, tip 1 mm / 1 mrad)
    process_noise_scale: float = 1.0
    discretization: str = 'zoh'
    periodic: str = 'reference'
    sensor_group: str = 'hub'               # hub loads (case 5) or tip response (the
                                            # detectability map's alternative, rotating frame)
    depth_ratio: float | None = None        # None: the parameter file's crack definition; a/h:
                                            # every crack hypothesis a physical crack of this a/h

    def params(self) -> ElasticParams:
        return ElasticParams.load(self.params_path)

    @property
    def sensors(self) -> SensorSet:
        return SensorSet.from_names([self.sensor_group],
                                    None if self.noise is None else {self.sensor_group: self.noise})

    def crack(self, ep: ElasticParams, location: float) -> Crack:
        """The crack of a hypothesis or a truth at x/R = location under this setup."""
        if self.depth_ratio is None:
            return ep.default_crack(location)
        return ep.physical_crack(location, self.depth_ratio)

    def hypotheses(self, ep: ElasticParams | None = None):
        ep = ep or self.params()
        if self.depth_ratio is None:
            return bank_hypotheses(ep)
        check_hypothesis_mesh(ep)
        return [None] + [self.crack(ep, x) for x in ep.filter_locations]

    def names(self, ep: ElasticParams | None = None) -> tuple:
        return tuple(crack_name(c) for c in self.hypotheses(ep))

    def models(self, ep: ElasticParams | None = None):
        ep = ep or self.params()
        return [discrete_model(linear_model(ep, c, self.sensors, self.samples_per_rev,
                                            self.discretization, periodic=self.periodic),
                               self.process_noise_scale)
                for c in self.hypotheses(ep)]

    def bank(self, ep: ElasticParams | None = None) -> FilterBank:
        return FilterBank(self.models(ep), p_min=self.p_min, gains='periodic')


def elastic_study_cell(crack, runs: int = 150, seed: int = 0, *, batch: int = 50, tol: float = 0.03,
                       min_runs: int = 50, reduction: float | None = None, params_path=None,
                       samples_per_rev: int = 128, p_min: float = 5e-4, noise: float | None = None,
                       process_noise_scale: float = 1.0, periodic: str = 'reference',
                       setup: ElasticBankSetup | None = None, truth: str = 'ideal',
                       aircraft: int = 0, flights=None, revs: int = DEFAULT_RUN_REVS) -> dict:
    """Monte-Carlo identification cell of one true crack location (None / 'none' = undamaged),
    single runs of `revs` revolutions (default the paper's 5).

    truth: the truth's fidelity (hums_truth.fidelity.truth_spec; the elastic truth has only the
    `sensors` effect, hums_truth.elastic.truth.ELASTIC_EFFECTS), aircraft: the seed of its
    installed sensors' calibration. flights: a hums_truth.flights.FlightCache shared with the
    other cells flying the same truth runs (the same crack and seed): each batch is integrated
    once for all of them.

    Returns the CellResult fields (names, identified_counts, confusion_row, p_fa / p_d / p_i,
    mean_q, identification_prob, std_error, converged, seeds, n_runs) plus: true crack,
    the nearest filter hypothesis (the "correct" answer), the identified hypothesis and
    location with its share of runs, counts and mean fitness per hypothesis by name, timings.
    """
    from hums_truth.elastic.truth import check_elastic_fidelity
    from hums_truth.fidelity import truth_spec
    revs = check_run_revs(revs)
    fidelity = truth_spec(truth)     # the sensors' magnitudes of data/articulated.yaml
    check_elastic_fidelity(fidelity)
    location = parse_crack(crack)
    setup = setup or ElasticBankSetup(params_path, samples_per_rev, p_min, noise,
                                      process_noise_scale, periodic=periodic)
    ep = setup.params()
    if location is not None:
        check_hypothesis_mesh(ep, extra=(location,))
        if reduction is None:     # the setup's crack definition (the file's, or its a/h)
            true_crack = setup.crack(ep, location)
        else:
            true_crack = Crack(location, check_reduction(reduction, 'reduction'), int(ep.blade) - 1)
    else:
        if reduction is not None:
            check_reduction(reduction, 'reduction')
        true_crack = None
    sensors = setup.sensors
    t0 = time.perf_counter()
    bank = setup.bank(ep)
    t_models = time.perf_counter() - t0
    timing = {'truth_s': 0.0}

    def simulate(n_runs, batch_seed):
        t = time.perf_counter()
        rec = simulate_truth(ep, true_crack, sensors, n_runs=n_runs, n_revs=revs,
                             samples_per_rev=setup.samples_per_rev, seed=batch_seed,
                             fidelity=fidelity, aircraft=aircraft, flights=flights)
        timing['truth_s'] += time.perf_counter() - t
        return rec.z

    names = bank.names
    true_index = nearest_hypothesis(location, ep.filter_locations)
    t1 = time.perf_counter()
    with single_blas_thread():
        cell = monte_carlo_cell(simulate, bank, true_index, 0, max_runs=runs, batch=min(batch, runs),
                                n_revs=revs, samples_per_rev=setup.samples_per_rev, tol=tol,
                                min_runs=min(min_runs, runs), seed=seed)
    total = time.perf_counter() - t1
    out = cell.to_dict()
    locations = (None,) + tuple(ep.filter_locations)
    top = int(np.argmax(cell.identified_counts))
    out.update({
        'blade': 'elastic', 'sensors': sensors.label, 'noise': sensors.noise,
        'depth_ratio': None if true_crack is None else true_crack.depth_ratio,
        'true': 'undamaged' if true_crack is None else true_crack.label(),
        'true_location': location,
        'reduction': None if true_crack is None else true_crack.reduction,
        'correct_hypothesis': names[true_index],
        'identified_model': names[top],
        'identified_location': locations[top],
        'identified_probability': float(cell.identified_counts[top] / cell.n_runs),
        'counts': dict(zip(names, cell.identified_counts.tolist())),
        'mean_fitness': dict(zip(names, cell.mean_q.tolist())),
        'periodic_output': setup.periodic,
        'truth_fidelity': fidelity.label, 'aircraft': int(aircraft), 'revs_per_run': revs,
        'timing_s': {'models': t_models, 'truth': timing['truth_s'],
                     'bank_and_decisions': total - timing['truth_s'], 'cell_total': total},
    })
    return out


def elastic_crack_table(runs: int = 150, seed: int = 0, *, locations=None, include_undamaged=True,
                        **cell_options) -> dict:
    """Study case 5: every true location of the spec (the undamaged truth, then x/R = 0.1 .. 0.9
    of data/elastic.yaml crack.truth_locations) -> its Monte-Carlo cell, as a table."""
    setup = cell_options.pop('setup', None) or ElasticBankSetup(
        cell_options.pop('params_path', None), cell_options.pop('samples_per_rev', 128),
        cell_options.pop('p_min', 5e-4), cell_options.pop('noise', None),
        cell_options.pop('process_noise_scale', 1.0), periodic=cell_options.pop('periodic', 'reference'))
    ep = setup.params()
    truths = list(ep.truth_locations if locations is None else locations)
    cases = ([None] if include_undamaged else []) + truths
    rows, cells = [], {}
    t0 = time.perf_counter()
    for loc in cases:
        cell = elastic_study_cell(loc, runs=runs, seed=seed, setup=setup, **cell_options)
        key = 'none' if loc is None else f'{loc:g}'
        cells[key] = cell
        rows.append({
            'true': key, 'n_runs': cell['n_runs'], 'correct': cell['correct_hypothesis'],
            'identified': cell['identified_model'], 'identified_probability': cell['identified_probability'],
            'p_fa': cell['p_fa'], 'p_d': cell['p_d'], 'p_i': cell['p_i'],
            'counts': cell['counts'], 'mean_fitness': cell['mean_fitness'],
            'time_s': cell['timing_s']['cell_total'] + cell['timing_s']['models'],
        })
    return {'blade': 'elastic', 'sensors': 'hub', 'runs': runs, 'seed': seed,
            'names': list(setup.names(ep)), 'filter_locations': list(ep.filter_locations),
            'rows': rows, 'cells': cells, 'time_s': time.perf_counter() - t0}


def format_crack_table(table: dict) -> str:
    """Plain-text table of elastic_crack_table (one line per true location)."""
    names = table['names']
    head = f"{'true':>6} {'runs':>5} {'identified':>12} {'share':>6} {'p_D':>6} {'p_I':>6}  " + \
        ' '.join(f'{n[-4:]:>6}' for n in names)
    lines = [head]
    for row in table['rows']:
        pd_ = '' if row['p_d'] is None else f"{row['p_d']:.3f}"
        pi_ = '' if row['p_i'] is None else f"{row['p_i']:.3f}"
        if row['p_fa'] is not None:
            pd_ = f"FA {row['p_fa']:.2f}"
        lines.append(f"{row['true']:>6} {row['n_runs']:>5} {row['identified']:>12} "
                     f"{row['identified_probability']:>6.3f} {pd_:>6} {pi_:>6}  "
                     + ' '.join(f"{row['counts'][n]:>6d}" for n in names))
    return '\n'.join(lines)


def elastic_model_check(params_path=None, samples_per_rev: int = 128, quick: bool = False) -> dict:
    """`hums model check --blade elastic`: see hums_truth.elastic.check.model_check."""
    from hums_truth.elastic.check import model_check
    return model_check(ElasticParams.load(params_path), samples_per_rev=samples_per_rev, quick=quick)


def write_elastic_signatures(out_dir, params_path=None, samples_per_rev: int = 128,
                             sensors: str = 'hub') -> dict:
    """`hums signatures --blade elastic --sensors hub --out DIR`: PNG + JSON of the crack
    signatures (hums_truth.elastic.signatures.write_signatures)."""
    from hums_truth.elastic.signatures import write_signatures
    return write_signatures(ElasticParams.load(params_path), out_dir, samples_per_rev, sensors)
