"""Fault signatures (study case 6): noise-free measurement difference, faulty minus baseline.

Each hypothesis is trimmed on its own (the pilot retrims a damaged rotor), so the signature is
the difference of the two trimmed periodic responses over one revolution, azimuth of blade 1.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..harmonics import harmonic_amplitudes
from ..integrate import sample_interval
from .faults import FAULT_NAMES, FAULTS, Fault
from .hypotheses import trimmed_rotor


def trimmed_output(params, fault, sensors, samples_per_rev=128) -> np.ndarray:
    """Noise-free sensor channels (N, m) along the hypothesis's own trimmed orbit."""
    rotor, trim = trimmed_rotor(params, fault, samples_per_rev)
    n = samples_per_rev
    t = np.arange(n) * sample_interval(rotor, n)
    _, snap = rotor.evaluate(trim.orbit[:n], t, trim.controls, snapshot=True)
    return sensors.measure(snap)


def fault_signatures(params, sensors, samples_per_rev=128, levels=None) -> dict:
    """{fault: {level: (N, m) difference to the baseline}}; levels default to all of the spec."""
    base = trimmed_output(params, None, sensors, samples_per_rev)
    out = {}
    for name in FAULT_NAMES:
        n_levels = len(FAULTS[name][2])
        out[name] = {}
        for level in (levels or range(1, n_levels + 1)):
            if level > n_levels:
                continue
            fault = Fault(name, level=level)
            out[name][level] = trimmed_output(params, fault, sensors, samples_per_rev) - base
    return out


def write_signatures(params, sensors, out_dir, samples_per_rev=128) -> dict:
    """A PNG per sensor set (rows: faults, columns: channels, a line per level) and a JSON."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sig = fault_signatures(params, sensors, samples_per_rev)
    channels, units = sensors.channels, sensors.units
    azimuth = np.arange(samples_per_rev) * 360.0 / samples_per_rev
    fig, axes = plt.subplots(len(FAULT_NAMES), len(channels), figsize=(3.1 * len(channels), 9.5),
                             sharex=True, squeeze=False)
    report = {'sensors': sensors.label, 'samples_per_rev': samples_per_rev, 'channels': list(channels),
              'units': list(units), 'peak_difference': {}, 'harmonics_of_top_level': {}}
    for row, name in enumerate(FAULT_NAMES):
        levels = sorted(sig[name])
        cmap = plt.get_cmap('viridis')
        report['peak_difference'][name] = {}
        for li, level in enumerate(levels):
            diff = sig[name][level]
            label = Fault(name, level=level).label()
            report['peak_difference'][name][label] = dict(zip(channels, np.abs(diff).max(axis=0).tolist()))
            for col in range(len(channels)):
                axes[row, col].plot(azimuth, diff[:, col], color=cmap(li / max(1, len(levels) - 1)),
                                    lw=1.2, label=label)
        top = sig[name][levels[-1]]
        report['harmonics_of_top_level'][name] = {
            ch: amp.tolist() for ch, amp in zip(channels, harmonic_amplitudes(top).T)}
        axes[row, 0].set_ylabel(f'{name}\n\u0394 (faulty - baseline)')
        axes[row, -1].legend(fontsize=6, loc='upper right')
    for col, (ch, unit) in enumerate(zip(channels, units)):
        axes[0, col].set_title(f'{ch} [{unit}]', fontsize=9)
        axes[-1, col].set_xlabel('azimuth of blade 1 [deg]')
        axes[-1, col].set_xticks([0, 90, 180, 270, 360])
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.suptitle(f'Fault signatures, {sensors.label} sensors: trimmed response of the damaged rotor '
                 f'minus the baseline over one revolution (fault in blade 1)', fontsize=11)
    fig.tight_layout()
    png = out_dir / f'signatures_{sensors.label}.png'
    fig.savefig(png, dpi=110)
    plt.close(fig)
    report['figure'] = str(png)
    (out_dir / f'signatures_{sensors.label}.json').write_text(json.dumps(report, indent=1))
    return report
