"""Crack signatures (study case 6 for the elastic rotor): trimmed hub loads of the rotor with a
crack at each true location, minus the undamaged rotor's, over one revolution.

Each rotor is trimmed on its own (the pilot retrims), with the truth's mode count; blade 1 is
cracked by default (data/elastic.yaml crack.blade), azimuth of blade 1 on the x axis.
Figures: signatures_elastic_hub.png (the six channels, one line per location, root dark to tip
light) and signatures_elastic_hub_harmonics.png (the 0..4/rev amplitudes per channel against
the crack location); the JSON holds peaks, rms and harmonics per location.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hums_sensors import SensorSet

from ..harmonics import harmonic_amplitudes
from .hypotheses import check_hypothesis_mesh, reference_output
from .params import ElasticParams


def crack_signatures(ep: ElasticParams, sensors, samples_per_rev: int = 128, locations=None,
                     n_modes: int | None = None) -> dict:
    """{location: (N, m) trimmed output difference to the undamaged rotor}."""
    locations = list(ep.truth_locations if locations is None else locations)
    check_hypothesis_mesh(ep, extra=locations)
    base = reference_output(ep, None, sensors, samples_per_rev, n_modes)
    return {float(x): reference_output(ep, ep.default_crack(x), sensors, samples_per_rev, n_modes) - base
            for x in locations}


def write_signatures(ep: ElasticParams, out_dir, samples_per_rev: int = 128, sensors='hub') -> dict:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    sensors = SensorSet.from_names(sensors) if isinstance(sensors, (str, list, tuple)) else sensors
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sig = crack_signatures(ep, sensors, samples_per_rev)
    base = reference_output(ep, None, sensors, samples_per_rev)
    channels, units = sensors.channels, sensors.units
    locations = sorted(sig)
    azimuth = np.arange(samples_per_rev) * 360.0 / samples_per_rev
    cmap = plt.get_cmap('viridis')
    colour = {x: cmap(i / max(1, len(locations) - 1)) for i, x in enumerate(locations)}
    ncol = 3
    nrow = int(np.ceil(len(channels) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(13.5, 3.4 * nrow + 0.8), sharex=True, squeeze=False)
    for c, (ch, unit) in enumerate(zip(channels, units)):
        ax = axes.flat[c]
        for x in locations:
            ax.plot(azimuth, sig[x][:, c], color=colour[x], lw=1.3, label=f'x/R = {x:g}')
        ax.set_title(f'\u0394 {ch} [{unit}]', fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xticks([0, 90, 180, 270, 360])
        ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel('azimuth of blade 1 [deg]')
    axes.flat[ncol - 1].legend(fontsize=7, loc='upper right', ncol=2)
    fig.suptitle(f'Crack signatures, hub loads: trimmed rotor with a {100 * ep.reduction:g} % crack '
                 f'(EI flap, EI chord, GJ) in blade {ep.blade} minus the undamaged rotor, one revolution',
                 fontsize=11)
    fig.tight_layout()
    png = out_dir / f'signatures_elastic_{sensors.label}.png'
    fig.savefig(png, dpi=110)
    plt.close(fig)

    harm = {x: harmonic_amplitudes(sig[x], 4) for x in locations}     # (5, m)
    fig, axes = plt.subplots(nrow, ncol, figsize=(13.5, 3.2 * nrow + 0.8), sharex=True, squeeze=False)
    for c, (ch, unit) in enumerate(zip(channels, units)):
        ax = axes.flat[c]
        for h, style in zip(range(5), ('-', '-', '--', '-', ':')):
            ax.plot(locations, [harm[x][h, c] for x in locations], style, marker='o', ms=3,
                    label=f'{h}/rev')
        ax.set_title(f'|\u0394 {ch}| harmonics [{unit}]', fontsize=10)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel('crack location x/R')
    axes.flat[0].legend(fontsize=7)
    fig.suptitle('Crack signature harmonics against the crack location (fixed frame; 1/rev and '
                 '3/rev appear only because one blade differs)', fontsize=11)
    fig.tight_layout()
    png_h = out_dir / f'signatures_elastic_{sensors.label}_harmonics.png'
    fig.savefig(png_h, dpi=110)
    plt.close(fig)

    report = {
        'blade': 'elastic', 'sensors': sensors.label, 'samples_per_rev': samples_per_rev,
        'reduction': ep.reduction, 'cracked_blade': ep.blade, 'truth_modes': ep.truth,
        'channels': list(channels), 'units': list(units), 'locations': locations,
        'undamaged_harmonics': harmonic_amplitudes(base, 4).tolist(),
        'peak_difference': {f'{x:g}': dict(zip(channels, np.abs(sig[x]).max(axis=0).tolist()))
                            for x in locations},
        'rms_difference': {f'{x:g}': float(np.sqrt(np.mean(sig[x] ** 2))) for x in locations},
        'harmonics': {f'{x:g}': {ch: harm[x][:, c].tolist() for c, ch in enumerate(channels)}
                      for x in locations},
        'figure': str(png), 'figure_harmonics': str(png_h),
    }
    (out_dir / f'signatures_elastic_{sensors.label}.json').write_text(json.dumps(report, indent=1))
    return report
