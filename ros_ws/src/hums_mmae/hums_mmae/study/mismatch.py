"""The model mismatch made visible (`hums model mismatch`): noise-free truth against each filter.

For a sensor set and a truth fidelity (hums_truth.fidelity), the undamaged truth is flown without
the white held loads and without sensor noise (its effects, gusts included, stay on) over
`runs` runs of 5 revolutions. Per channel:
  model error         rms over runs and samples of (truth - the baseline filter's prediction
                      y*_k, its own trimmed periodic output at the sample's phase, E2);
  vs each filter      the same against every hypothesis's prediction;
  fault signature     rms over a revolution of (y*_fault - y*_baseline): what the bank must see;
both over the noise sigma, and the model error over each signature. Error/signature >= 1 on the
channels that carry a fault means the model error alone looks like (or hides) that fault.
The model error is also split in two:
  periodic part       its mean over the runs and revolutions at each phase: the aircraft's fixed
                      periodic difference from the model, what a calibrated baseline (TSA,
                      docs/calibration.md) can learn and remove;
  varying part        what is left: different from run to run (gusts, the rotor-speed
                      oscillation's phase, the flight condition of each run, per-run damper
                      temperature); no baseline removes it.
The rms ratios compare sizes channel by channel; whether a fault can be told from a healthy run
is its separability, d'_j = sqrt(s_j^T C^-1 s_j) (core/classical.py, ClassicalDetector):
  s_j                 the fault's noise-free signature (y*_j - y*_baseline, per phase and
                      channel) projected on the harmonics 0..2 per channel, the features;
  C                   the covariance of the same features of `healthy_runs` (K) healthy runs of
                      a truth, flown with its process and sensor noise: each run's synchronous
                      average over its revolutions, projected the same way; K ~ 30 runs for
                      6-18 x 5 features, so C is shrunk toward its diagonal (Schaefer-Strimmer
                      target D: every variance kept, spurious correlations damped) to invert it.
d' is the fault's mean shift in units of the healthy spread along it: ~1 and below, a single
run cannot tell it from healthy. It is given for the matched ideal truth (the filters' own
model: noise alone) and for the truth examined (its gusts, rotor speed, flight conditions in C).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hums_mmae.core.bank_setup import BankSetup
from hums_sensors import SensorSet
from hums_truth.acquisition import DEFAULT_RUN_REVS
from hums_truth.fidelity import truth_spec
from hums_truth.rigid.faults import CASE3_SEVERITY
from hums_truth.rigid.hypotheses import bank_hypotheses, hypothesis_name, linear_model
from hums_truth.rigid.truth import simulate_truth

SEPARABILITY_RUNS = 30        # K healthy runs per truth for the disturbance covariance C
SEPARABILITY_HARMONICS = 2    # features: mean, 1/rev and 2/rev per channel (core/classical.py)


def separability(params, sensors, fidelity, signatures: dict, *, aircraft=0,
                 runs=SEPARABILITY_RUNS, samples_per_rev=128, seed=0) -> dict:
    """d'_j of every fault (signatures: name -> (N, m) y*_j - y*_baseline) against the healthy
    run-to-run disturbance of a truth, learnt from `runs` healthy runs flown with their process
    and sensor noise (module docstring). Returns {'d_prime': {name: d'}, 'shrinkage': lambda}."""
    from hums_mmae.core.classical import ClassicalDetector
    rec = simulate_truth(params, None, sensors, n_runs=runs, n_revs=DEFAULT_RUN_REVS,
                         samples_per_rev=samples_per_rev, seed=seed, fidelity=fidelity,
                         aircraft=aircraft)
    detector = ClassicalDetector(signatures, samples_per_rev, channels=sensors.channels,
                                 harmonics=SEPARABILITY_HARMONICS).fit(rec.z)
    return {'d_prime': detector.separability(), 'shrinkage': detector.summary()['shrinkage']}


def model_mismatch(sensor_names: str, truth: str, *, aircraft=0, runs=4, out='out/mismatch',
                   samples_per_rev=128, params_path=None, seed=0,
                   healthy_runs=SEPARABILITY_RUNS) -> dict:
    sensors = SensorSet.from_names(sensor_names)
    setup = BankSetup(sensors, level=None, severities=CASE3_SEVERITY,
                      samples_per_rev=samples_per_rev, params_path=params_path)
    params = setup.params()
    fidelity = truth_spec(truth, params_path)
    hyps = bank_hypotheses(None, CASE3_SEVERITY)
    y0 = {hypothesis_name(f): linear_model(params, f, sensors, samples_per_rev).y_trim for f in hyps}
    rec = simulate_truth(params, None, sensors, n_runs=runs, n_revs=DEFAULT_RUN_REVS,
                         samples_per_rev=samples_per_rev, seed=seed, process_noise=False,
                         fidelity=fidelity, aircraft=aircraft)
    sigma = sensors.sigma
    phase = rec.phase
    rms = {name: np.sqrt(((rec.z_clean - y[phase][None]) ** 2).mean(axis=(0, 1))) for name, y in y0.items()}
    signature = {name: np.sqrt(((y - y0['baseline']) ** 2).mean(axis=0))
                 for name, y in y0.items() if name != 'baseline'}
    error = rec.z_clean - y0['baseline'][phase][None]
    n = samples_per_rev
    periodic = error.reshape(error.shape[0], -1, n, error.shape[-1]).mean(axis=(0, 1))   # (N, m)
    varying = error - periodic[phase][None]
    periodic_rms = np.sqrt((periodic ** 2).mean(axis=0))
    varying_rms = np.sqrt((varying ** 2).mean(axis=(0, 1)))
    channels = {}
    for c, ch in enumerate(sensors.channels):
        channels[ch] = {
            'model_error_over_sigma': float(rms['baseline'][c] / sigma[c]),
            'periodic_error_over_sigma': float(periodic_rms[c] / sigma[c]),
            'varying_error_over_sigma': float(varying_rms[c] / sigma[c]),
            'vs_filter_over_sigma': {n: float(r[c] / sigma[c]) for n, r in rms.items()},
            'signature_over_sigma': {n: float(s[c] / sigma[c]) for n, s in signature.items()},
            'model_error_over_signature': {n: float(rms['baseline'][c] / s[c]) if s[c] > 0 else None
                                           for n, s in signature.items()},
        }
    ratio = rms['baseline'] / sigma
    waveforms = {name: y - y0['baseline'] for name, y in y0.items() if name != 'baseline'}
    ideal = truth_spec('ideal', params_path)
    kw = dict(aircraft=aircraft, runs=healthy_runs, samples_per_rev=samples_per_rev, seed=seed)
    sep_ideal = separability(params, sensors, ideal, waveforms, **kw)
    sep_truth = sep_ideal if fidelity.ideal else separability(params, sensors, fidelity,
                                                              waveforms, **kw)
    sep = {'healthy_runs': int(healthy_runs), 'harmonics': SEPARABILITY_HARMONICS,
           'ideal': sep_ideal['d_prime'], 'truth': sep_truth['d_prime'],
           'shrinkage': {'ideal': sep_ideal['shrinkage'], 'truth': sep_truth['shrinkage']}}
    figure = Path(out) / f'mismatch_{sensors.label}_{fidelity.label.replace(",", "+")}.png'
    _plot(figure, sensors, fidelity.label, aircraft, ratio,
          {n: s / sigma for n, s in signature.items()}, sep)
    return {'sensors': sensors.label, 'truth': fidelity.label, 'aircraft': int(aircraft),
            'runs': runs, 'noise_sigma': sensors.noise, 'channels': channels,
            'separability': sep,
            'summary': {'model_error_over_sigma_max': float(ratio.max()),
                        'model_error_over_sigma_rms': float(np.sqrt((ratio ** 2).mean())),
                        'periodic_error_over_sigma_max': float((periodic_rms / sigma).max()),
                        'varying_error_over_sigma_max': float((varying_rms / sigma).max()),
                        'signature_over_sigma_max': {n: float((s / sigma).max())
                                                     for n, s in signature.items()},
                        # the masking by rms: the model error over the signature on the channel
                        # where the fault stands out most (smallest ratio)
                        'model_error_over_signature_min': {
                            n: float(np.min(rms['baseline'][s > 0] / s[s > 0])) if np.any(s > 0)
                            else None for n, s in signature.items()},
                        'd_prime_ideal': sep['ideal'], 'd_prime_truth': sep['truth']},
            'figure': str(figure)}


def cached_model_mismatch(sensor_names: str, truth: str, *, aircraft=0, runs=4, out='out/mismatch',
                          samples_per_rev=128, seed=0, healthy_runs=SEPARABILITY_RUNS) -> dict:
    """model_mismatch of the packaged parameters, its report cached as JSON next to the study
    cells (key: the arguments, the model sources, this module and, for a truth other than the
    ideal one, the fidelity sources and magnitudes as in study/cells.py); on a hit the PNG is
    drawn again from the cached report into `out`."""
    import hashlib
    import json

    from hums_mmae.study.cells import STUDY_VERSION, cells_dir, fidelity_key
    from hums_truth.cache import source_hash
    from hums_truth.rigid.hypotheses import _source_hash
    fidelity = truth_spec(truth)
    parts = [STUDY_VERSION, _source_hash(), source_hash([Path(__file__)]), sensor_names,
             fidelity.label, int(aircraft), int(runs), int(samples_per_rev), int(seed),
             int(healthy_runs)]
    if not fidelity.ideal:
        parts.append(fidelity_key())
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:20]
    path = cells_dir() / f'mismatch-{key}.json'
    if path.exists():
        try:
            rep = json.loads(path.read_text())
        except json.JSONDecodeError:
            rep = None
        if rep is not None:
            sensors = SensorSet.from_names(sensor_names)
            chans = rep['channels']
            figure = Path(out) / Path(rep['figure']).name
            faults = list(next(iter(chans.values()))['signature_over_sigma'])
            _plot(figure, sensors, rep['truth'], rep['aircraft'],
                  np.array([chans[c]['model_error_over_sigma'] for c in sensors.channels]),
                  {n: np.array([chans[c]['signature_over_sigma'][n] for c in sensors.channels])
                   for n in faults}, rep['separability'])
            rep['figure'] = str(figure)
            return rep
    rep = model_mismatch(sensor_names, truth, aircraft=aircraft, runs=runs, out=out,
                         samples_per_rev=samples_per_rev, seed=seed, healthy_runs=healthy_runs)
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(rep))
    tmp.replace(path)
    return rep


def _plot(path, sensors, label, aircraft, error, signatures, sep):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    path.parent.mkdir(parents=True, exist_ok=True)
    m = len(sensors.channels)
    x = np.arange(m)
    width = 0.8 / (1 + len(signatures))
    fig, (ax, ax_d) = plt.subplots(1, 2, figsize=(14.5, 4.8),
                                   gridspec_kw={'width_ratios': [2.6, 1.0]})
    ax.bar(x - 0.4 + width / 2, error, width, color='k', label=f'model error ({label})')
    for j, (name, s) in enumerate(signatures.items()):
        ax.bar(x - 0.4 + (j + 1.5) * width, s, width, label=f'signature {name}')
    ax.axhline(1.0, color='r', lw=1, ls='--', label='noise sigma')
    ax.set_yscale('log')
    ax.set_xticks(x, sensors.channels, rotation=30, fontsize=8)
    ax.set_ylabel('rms over the noise sigma')
    ax.set_title(f'{sensors.label}: model error of the {label} truth (aircraft {aircraft}) against '
                 'the case-3 fault signatures', fontsize=10)
    # head room for the legend above the tallest bar (it hid the bars it covered)
    tallest = max(float(np.max(error)), max(float(np.max(v)) for v in signatures.values()), 1.0)
    ax.set_ylim(top=tallest * 30.0)
    ax.legend(fontsize=7, ncol=3, loc='upper left')
    ax.grid(alpha=0.3, which='both', axis='y')
    _plot_separability(ax_d, label, sep)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_separability(ax, label, sep):
    """d' per fault: the matched ideal truth beside the truth examined (log scale)."""
    faults = list(sep['ideal'])
    x = np.arange(len(faults))
    colors = [f'C{j}' for j in range(len(faults))]      # the signatures' colours of the left panel
    ideal = np.array([sep['ideal'][f] for f in faults])
    truth = np.array([sep['truth'][f] for f in faults])
    ax.bar(x - 0.2, ideal, 0.4, color=colors, alpha=0.35, hatch='//', edgecolor='k', lw=0.5,
           label='ideal truth (matched model)')
    ax.bar(x + 0.2, truth, 0.4, color=colors, edgecolor='k', lw=0.5, label=f'{label} truth')
    for xi, v in zip(np.concatenate([x - 0.2, x + 0.2]), np.concatenate([ideal, truth])):
        ax.annotate(f'{v:.3g}', (xi, v), ha='center', va='bottom', fontsize=7)
    ax.axhline(1.0, color='r', lw=1, ls='--')
    ax.set_yscale('log')
    top = max(ideal.max(), truth.max(), 1.0)
    bottom = min(ideal.min(), truth.min(), 1.0)
    ax.set_ylim(bottom / 2.0, top * 12.0)
    ax.set_xticks(x, faults, rotation=20, fontsize=8)
    ax.set_ylabel("separability d' = sqrt(s' C^-1 s)")
    ax.set_title(f"d' per fault: harmonics 0..{sep['harmonics']}, C from "
                 f"{sep['healthy_runs']} healthy runs", fontsize=10)
    # neutral legend keys: the bars' colours are the faults', the fill says which truth
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    ax.legend(handles=[Patch(facecolor='0.85', hatch='//', edgecolor='k', lw=0.5,
                             label='ideal truth (matched model)'),
                       Patch(facecolor='0.45', edgecolor='k', lw=0.5, label=f'{label} truth'),
                       Line2D([], [], color='r', lw=1, ls='--', label="d' = 1")],
              fontsize=7, loc='upper left')
    ax.grid(alpha=0.3, which='both', axis='y')
