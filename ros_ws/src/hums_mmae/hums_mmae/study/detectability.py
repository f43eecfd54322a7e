"""The crack detectability map, information bound (`hums study detectability --json`).

Per true crack location, the smallest physical crack (depth ratio a/h on a grid) that an ideal
matched-filter classifier, knowing every hypothesis's noise-free trimmed hub-load signal, detects
at p_D >= 0.9 with p_FA <= 0.05 and localises at p_I >= 0.9, with the hub loads' sensor noise
(1 kN, 1 kN m by default) white over one single run (N_REVS revolutions). The bank cannot do
better: it also faces the process noise and estimates the states the classifier is given.

    detection  Neyman-Pearson test undamaged vs the true crack: p_D = Phi(d - z_{1-p_FA}),
               d = ||s_true / sigma|| over the run (the deflection of the matched filter)
    location   maximum-likelihood choice among the bank's hypotheses (undamaged and the filter
               locations, each at the true a/h): p_I = share of noise draws in which the filter
               location nearest the true one wins; noise drawn in the span of the signals (the
               rest of the noise does not change the ranking), `draws` draws, seeded
    pairwise   the expected log-likelihood ratio between the true crack and each hypothesis,
               E[ln L_true / L_j] = ||s_true - s_j||^2 / (2 sigma^2)

Signatures are the filters' 6-mode trimmed outputs (docs/elastic.md: 3 % of the truth's), at
`samples_per_rev`; their energy is scaled to the study's 128 samples/rev (they are band-limited
to a few per rev, so the energy per sample does not depend on the sampling).
"""
from __future__ import annotations

import time

import numpy as np
from scipy.stats import norm

from hums_sensors import SensorSet
from hums_truth.elastic.hypotheses import reference_output
from hums_truth.elastic.params import ElasticParams, check_depth_ratio, check_location

from .elastic import N_REVS

STUDY_SAMPLES_PER_REV = 128
TARGET_PD, TARGET_PFA, TARGET_PI = 0.9, 0.05, 0.9
DEPTH_RATIOS = (0.1, 0.2, 0.3, 0.4, 0.5)


def _nearest(filters, x):
    return int(np.argmin([abs(f - x) for f in filters]))


def ideal_classifier(whitened_bank: np.ndarray, whitened_true: np.ndarray, draws: int,
                     rng: np.random.Generator) -> np.ndarray:
    """Share of draws in which each bank hypothesis (rows, undamaged first) is the ML choice for
    y = s_true + white noise (all signals whitened, flattened over the run)."""
    span = np.vstack([whitened_bank, whitened_true[None]])
    q, _ = np.linalg.qr(span.T)                              # orthonormal basis of the span
    bank, true = whitened_bank @ q, whitened_true @ q
    y = true[None] + rng.standard_normal((draws, q.shape[1]))
    dist = ((y[:, None, :] - bank[None]) ** 2).sum(-1)
    return np.bincount(np.argmin(dist, axis=1), minlength=len(bank)) / draws


def detectability_bound(params_path=None, depth_ratios=DEPTH_RATIOS, locations=None,
                        samples_per_rev: int = 64, hub_noise: float | None = None,
                        draws: int = 20000, seed: int = 0) -> dict:
    """The information-bound map (module docstring); every a/h on the grid for every location."""
    t0 = time.perf_counter()
    ep = ElasticParams.load(params_path)
    depths = sorted(check_depth_ratio(a, 'depth ratio a/h') for a in depth_ratios)
    true_locations = tuple(ep.truth_locations if locations is None
                           else [check_location(x, 'crack location') for x in locations])
    filters = tuple(ep.filter_locations)
    sensors = SensorSet.from_names(['hub'], None if hub_noise is None else {'hub': hub_noise})
    sigma = np.asarray(sensors.sigma, float)
    energy_scale = N_REVS * STUDY_SAMPLES_PER_REV / samples_per_rev   # one rev -> one run
    modes = ep.filter
    base = reference_output(ep, None, sensors, samples_per_rev, modes)
    rng = np.random.default_rng(seed)
    z = norm.ppf(1.0 - TARGET_PFA)
    cells = []
    for a in depths:
        def whitened(x):
            s = reference_output(ep, ep.physical_crack(x, a), sensors, samples_per_rev, modes) - base
            return (s / sigma).ravel() * np.sqrt(energy_scale)
        cache = {x: whitened(x) for x in sorted(set(filters) | set(true_locations))}
        bank = np.vstack([np.zeros_like(cache[filters[0]])] + [cache[f] for f in filters])
        for x in true_locations:
            s = cache[x]
            d = float(np.linalg.norm(s))
            shares = ideal_classifier(bank, s, draws, rng)
            target = 1 + _nearest(filters, x)
            cells.append({
                'location': x, 'depth_ratio': a, 'deflection': d,
                'p_detect': float(norm.cdf(d - z)), 'p_identify': float(shares[target]),
                'identified_as': filters[target - 1],
                'shares': dict(zip(['undamaged'] + [f'crack_{f:.2f}' for f in filters],
                                   map(float, shares))),
                'expected_llr': dict(zip(['undamaged'] + [f'crack_{f:.2f}' for f in filters],
                                         (float(0.5 * np.sum((s - b) ** 2)) for b in bank)))})
    smallest = {}
    for x in true_locations:
        rows = [c for c in cells if c['location'] == x]
        det = [c['depth_ratio'] for c in rows if c['p_detect'] >= TARGET_PD]
        loc = [c['depth_ratio'] for c in rows if c['p_identify'] >= TARGET_PI]
        smallest[f'{x:g}'] = {'detected': min(det) if det else None,
                              'localised': min(loc) if loc else None}
    return {
        'method': 'information bound: ideal matched-filter classifier (module docstring)',
        'sensors': 'hub', 'sensor_sigma': sigma.tolist(), 'n_revs': N_REVS,
        'samples_per_rev_signature': samples_per_rev, 'samples_per_rev_study': STUDY_SAMPLES_PER_REV,
        'modes': modes, 'crack': 'physical, blade 1, bank hypotheses at the true a/h',
        'targets': {'p_detect': TARGET_PD, 'p_false_alarm': TARGET_PFA, 'p_identify': TARGET_PI},
        'depth_ratios': depths, 'filter_locations': filters, 'draws': draws, 'seed': seed,
        'smallest_depth_ratio': smallest, 'cells': cells,
        'monte_carlo': None,   # the bank's Monte-Carlo map is not computed yet
        'timing_s': time.perf_counter() - t0}
