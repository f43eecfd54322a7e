"""What `hums fly` checks of its calibration before any node starts (issue 28 items 5, 7).

* ``classify``: ``--calibration F`` is a baseline calibration (``format: hums-calibration``) or a
  Monte-Carlo result for the ground station (single-run p_FA / p_D); a file that looks like a
  calibration (its keys) with another ``format`` is refused: it used to fly the bank
  uncalibrated without a word.
* ``check_design``: the ground station's figures read, finite, in range, and the N-of-n_D design
  made, here, instead of in the ground station after the launch ("no N-of-n_D design ...").
* ``mismatches``: the calibration's provenance against the flight: another aircraft, another
  truth, another hypothesis set (the Monte-Carlo cells' hypotheses, or the provenance's).
  ``hums fly`` refuses them unless ``--accept-calibration-mismatch`` (then printed and flagged in
  flight.json ``calibration_mismatch``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

# the top-level keys of a `hums calibrate` file (core/calibration.py, versions 1 and 2)
CALIBRATION_KEYS = frozenset({"format", "version", "channels", "sensors", "sensor_sigma",
                              "samples_per_rev", "rotor_params_hash", "baseline", "baseline_se",
                              "nominal_baseline", "regimes", "provenance", "whiteness"})


class CheckError(ValueError):
    """One line: what is wrong with the flight's calibration, before any node starts."""


def _json(path: str):
    try:
        return json.loads(Path(path).read_text())
    except OSError as e:
        raise CheckError(f"--calibration {path}: cannot be read ({e.strerror or e})") from None
    except ValueError as e:
        raise CheckError(f"--calibration {path}: not JSON ({e})") from None


def classify(path: str) -> str:
    """'baseline' or 'design' (a Monte-Carlo result); CheckError for a file that is neither."""
    data = _json(path)
    if not isinstance(data, dict):
        raise CheckError(f"--calibration {path}: a JSON {type(data).__name__}, neither a `hums "
                         "calibrate` file nor a Monte-Carlo result")
    fmt = data.get("format")
    if fmt == "hums-calibration":
        return "baseline"
    like = sorted(CALIBRATION_KEYS & set(data))
    if like:
        raise CheckError(
            f"--calibration {path}: has a calibration's keys ({', '.join(like[:4])}) but format "
            f"{fmt!r}, not 'hums-calibration': refused (it would fly the bank uncalibrated); "
            "remake it with hums calibrate, or give a Monte-Carlo result with only p_fa / p_d")
    return "design"


def check_design(path: str, fault: str, target_p_fa: float, target_p_d: float):
    """The ground station's (p_fa, p_d, source, N, n_D) from ``path``, checked; CheckError."""
    from hums_mmae.nodes import ground_station_store as gs

    try:
        p_fa, p_d, source = gs.read_calibration(path, fault)
    except ValueError as e:
        raise CheckError(f"--calibration: {e}") from None
    for name, v in (("p_fa", p_fa), ("p_d", p_d)):
        if not isinstance(v, (int, float)) or not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise CheckError(f"--calibration {path}: single-run {name} is {v!r}, not a "
                             "probability in [0, 1]")
    try:
        d = gs.make_design(p_fa, p_d, target_p_fa, target_p_d)
    except ValueError as e:
        raise CheckError(f"--calibration {path}: no N-of-n_D design from its p_FA {p_fa:.3g}, "
                         f"p_D {p_d:.3g}: {e}") from None
    return p_fa, p_d, source, d.n_required, d.n_threshold


def hypothesis_labels(setup) -> list:
    """The bank's hypotheses with their damage: 'pitch_link level 3' (a level bank) or
    'pitch_link severity 0.05' (case 3's): what a calibration's provenance records."""
    return ["baseline" if f is None else f"{f.name} level {f.level}" if f.level is not None
            else f"{f.name} severity {f.severity:g}" for f in setup.hypotheses()]


def mismatches(cal_path: str, names, truth: str, aircraft, labels=None) -> list:
    """What the calibration at ``cal_path`` was made for that this flight is not (lines);
    ``labels``: the bank's hypothesis_labels, checked against the provenance's."""
    from hums_mmae.core.calibration import CalibrationSet

    out = []
    for cal in CalibrationSet.load(cal_path).calibrations:
        prov = cal.provenance or {}
        fid, made_on = prov.get("truth_fidelity"), prov.get("aircraft")
        if prov.get("source") == "simulated" and made_on is not None:
            if truth in (None, "", "ideal") and fid not in (None, "ideal"):
                out.append(f"made on the {fid} truth of aircraft {made_on}, flown on the ideal "
                           "truth")
            elif truth not in (None, "", "ideal") and aircraft is not None \
                    and int(made_on) != int(aircraft):
                out.append(f"made for aircraft {made_on}, flown on aircraft {aircraft}")
        made_for = prov.get("hypotheses")
        if made_for and labels is not None and tuple(made_for) != tuple(labels):
            out.append(f"made for the hypotheses {', '.join(made_for)}, the bank has "
                       f"{', '.join(labels)}")
        cells = (cal.monte_carlo or {}).get("cells") or {}
        for cell in cells.values() if isinstance(cells, dict) else ():
            cn = cell.get("names") if isinstance(cell, dict) else None
            if cn and tuple(cn) != tuple(names):
                out.append(f"its Monte-Carlo figures are of a bank of the hypotheses "
                           f"{', '.join(cn)}, this bank has {', '.join(names)}")
                break
    return list(dict.fromkeys(out))
