"""`hums analyze BAG --out DIR [--json]`: recorded-flight analysis, no ROS graph needed.

1. Reads the bag (rosbags; cut-off bags too): sensor messages, tacho, the bank set-up that the
   MMAE node published (/hums/mmae/config), the recorded online probabilities and decisions.
2. Re-runs the bank on the recorded measurements twice: (a) the node's own streaming path
   (ros_align.SampleAligner + OnlineMMAE fed in recorded order), which must reproduce the
   recorded probabilities to rounding; (b) the batch path ``FilterBank.run`` on every complete
   run (E6-E9) with ``decisions.fitness_per_revolution`` (E10, E11).
3. Compares both with the recorded probabilities and decisions (max |dp|, agreeing verdicts).
   With a bank of known inputs (E16) both paths take u from the bag's own tacho pulses and
   sample stamps, as the node did (BankSetup.inputs_from_stamps): nothing is asked for.
3b. Sets the flown bank's verdicts beside another bank's on the same runs (``BANKS``: the
   paper's blind bank, the disturbance-aware bank with E16's inputs and E18's gust states; by
   default the other of the two, ``--compare-bank``, with its own ``--compare-calibration``:
   by default one made for it as the flown calibration was, from the same healthy runs).
4. Writes plots: probabilities.png (p_j(t), revolutions marked), fitness.png (q_j per
   revolution), channels.png (measured vs the identified model's one-step prediction over the
   last analysed run), and report.md / report.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from hums_mmae.core.innovation_average import NO_INNOVATION_AVERAGE
from hums_mmae.core.regimes import NO_BASELINE
from hums_mmae.tools import bagio, options
from hums_mmae.tools.offline import (  # noqa: F401 - the node's code offline, shared with calibrate
    batch_runs,
    flight_inputs,
    flown_evidence_decision,
    stream_offline,
)
from hums_mmae.tools.offline import recorded_config as _cfg
from hums_runtime import system_topics


class AnalysisError(RuntimeError):
    pass


def load_flight(bag) -> dict:
    info = bagio.bag_info(bag)
    topics = [t for t in info.topics if t != system_topics.DIAG_TOPIC]
    # one aircraft's bag under the contract names, whatever its namespace (issue 29.2:
    # /heli1/hums/mmae/config is /hums/mmae/config)
    msgs = {system_topics.contract_name(t): m for t, m in bagio.load_messages(bag, topics).items()}
    mmae_cfg = _cfg(msgs, system_topics.MMAE_CONFIG_TOPIC)
    truth_cfg = _cfg(msgs, system_topics.TRUTH_CONFIG_TOPIC)
    if mmae_cfg is None:
        raise AnalysisError(f"{info.path}: no {system_topics.MMAE_CONFIG_TOPIC} in the bag (the bank set-up "
                            "is needed to re-run it)")
    return {"info": info, "msgs": msgs, "mmae": mmae_cfg, "truth": truth_cfg}


def resolve_recorded_paths(flight, bag, flown_calibration=None, rotor_params=None) -> None:
    """The files the recorded configuration names, resolved by tools/recorded_paths (issue 28.3:
    the operator's file, a packaged one, or the same name in the flight's own directory; never
    the recorded path as it is), in place; AnalysisError otherwise."""
    from hums_mmae.tools import recorded_paths

    p = flight["mmae"].setdefault("params", {})
    try:
        p["calibration_path"] = recorded_paths.resolve(
            p.get("calibration_path") or "", bag, "calibration", "--flown-calibration",
            flown_calibration)
        p["rotor_params_path"] = recorded_paths.resolve(
            p.get("rotor_params_path") or "", bag, "rotor parameters", "--rotor-params",
            rotor_params)
    except recorded_paths.RecordedPathError as e:
        raise AnalysisError(str(e)) from None


def rebuild_bank(cfg: dict):
    from hums_mmae.nodes.mmae_params import bank_setup

    p = dict(cfg["params"])
    setup = bank_setup(p)
    return setup, setup.bank(p.get("gains", "periodic"))


def recorded_outputs(flight) -> tuple[dict, list]:
    probs = {}
    for _, m in flight["msgs"].get(system_topics.PROB_TOPIC, []):
        probs[(int(m.run), int(m.sample))] = (bagio_stamp(m), np.asarray(m.probabilities, float),
                                              bool(m.rejected))
    decs = [m for _, m in flight["msgs"].get(system_topics.DECISION_TOPIC, [])]
    return probs, decs


def bagio_stamp(m) -> int:
    return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)


def one_step_predictions(bank, j: int, z: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
    """Predicted measurements h x^- + y0 (+ d u, E16) of hypothesis j over z (samples, m) from
    phase 0, with the bank's periodic steady-state predictor gain (missing channels or inputs:
    no correction; a missing input counts as zero, the regime speed, as in the bank)."""
    model = bank.models[j]
    sol = bank.solutions[j] if getattr(bank, "solutions", None) is not None else None
    x = np.array(model.x0, dtype=float)
    n_ph = model.n_phases
    pred = np.empty_like(z)
    with_u = u is not None and len(model.inputs) > 0
    for i in range(z.shape[0]):
        k = i % n_ph
        uk = np.nan_to_num(u[i], nan=0.0) if with_u else None
        yk = model.h[k] @ x + model.y0[k] + (model.d[k] @ uk if with_u else 0.0)
        pred[i] = yk
        seen = np.isfinite(z[i]) & (not with_u or bool(np.isfinite(u[i]).all()))
        r = np.where(seen, z[i] - yk, 0.0)
        x = (model.phi[k] @ x + model.c[k] + (model.b[k] @ uk if with_u else 0.0)
             + (sol.gain[k] @ r if sol is not None else 0.0))
    return pred


REPLAY_TOLERANCE = 1e-9  # the streaming re-run is the node's own code: bit for bit in practice


def _flown_calibration(cfg: dict) -> str:
    """The calibration file the flight was flown with ("" for none); AnalysisError when it is
    not here or not the same file."""
    from hums_mmae.nodes.mmae_params import file_sha256

    path = (cfg.get("params") or {}).get("calibration_path") or ""
    if not path:
        return ""
    if not Path(path).is_file():
        raise AnalysisError(f"the flight was flown with calibration {path}, which is not here: "
                            "copy it to that path to re-run the flown bank")
    recorded = cfg.get("calibration_sha256")
    if recorded and file_sha256(path) != recorded:
        raise AnalysisError(f"calibration {path} has changed since the flight (sha256 "
                            f"{file_sha256(path)}, flown with {recorded})")
    return path


def calibration_effect(off, setup, batch, names, n_per_run, n_runrev, true_name, other: str):
    """Re-run the batch path with another calibration ('' = none) and compare verdicts."""
    import dataclasses

    setup2 = dataclasses.replace(setup, calibration_path=other or None)
    if not other and setup.gust_model != "none" and setup.gust_sigma_w is None:
        # E18 without a calibration: the gust the flown calibration learnt, held
        g = setup.gust(setup.calibration())
        setup2 = dataclasses.replace(setup2, gust_sigma_w=g.sigma_w, gust_length_m=g.length_m)
    bank2 = setup2.bank()
    batch2 = batch_runs(off, setup2, bank2, n_per_run)

    def verdicts(b):
        return {run: names[int(np.argmax(x["fitness"][n_runrev - 1]))] for run, x in b.items()
                if x["fitness"].shape[0] >= n_runrev}

    flown, alt = verdicts(batch), verdicts(batch2)
    runs = sorted(set(flown) & set(alt))

    def rates(v):
        if not runs:
            return {"identification_rate": None, "detection_rate": None}
        return {"identification_rate": sum(v[r] == true_name for r in runs) / len(runs),
                "detection_rate": sum(v[r] != "baseline" for r in runs) / len(runs)}

    return {"flown_calibration": setup.calibration_path or "none",
            "compared_calibration": other or "none",
            "runs": [{"run": r, "flown": flown[r], "compared": alt[r]} for r in runs],
            "flown": rates(flown), "compared": rates(alt),
            "verdicts_changed": sum(flown[r] != alt[r] for r in runs)}


# The two banks `hums analyze` sets side by side (docs/method.md 2.1, 2.2): the paper's filters,
# blind to the rotor speed and with white gusts, and the disturbance-aware bank (study case 10,
# study/disturbance.disturbance_aware_setup): the tacho-measured rotor speed as known inputs
# (E16) and the gust's shaping states (E17, E18).
BANKS = {"blind": {"known_inputs": "none", "gust_model": "none"},
         "disturbance_aware": {"known_inputs": "rotor_speed", "gust_model": "dryden"}}


def bank_kind(setup) -> str:
    """'blind', 'disturbance_aware' or 'other' (e.g. known inputs without gust states)."""
    for kind, fields in BANKS.items():
        if all(getattr(setup, k) == v for k, v in fields.items()):
            return kind
    return "other"


def describe_bank(setup) -> dict:
    """What a bank is, for the report: its kind, inputs, gust and calibration."""
    gust = None
    if setup.gust_model != "none":
        try:
            gust = setup.gust(setup.calibration()).to_dict()
        except ValueError:
            pass
    return {"kind": bank_kind(setup), "known_inputs": setup.known_inputs,
            "speed_source": setup.speed_source if setup.known_inputs != "none" else None,
            "gust_model": setup.gust_model, "gust": gust,
            "calibration": setup.calibration_path or "none"}


SAME_RUNS = "same_runs"   # --compare-calibration: re-made for the compared bank (below)


def comparison_setup(setup, kind: str, calibration: str | None = None):
    """The flown set-up as the compared bank BANKS[kind] (its own calibration, or none)."""
    import dataclasses

    return dataclasses.replace(setup, calibration_path=calibration or None, gust_sigma_w=None,
                               gust_length_m=None, regime=None, **BANKS[kind])


def same_runs_calibration(setup2, flown_cal, out: Path) -> tuple[str, str]:
    """(path, what it was made from): a calibration for the compared bank made as the flown
    one was, from the same healthy runs (its provenance: the simulated truth, aircraft, seed and
    runs, or the recorded bags), so both banks stand on the same footing; written to
    out/compared_calibration.json. AnalysisError when those runs cannot be had again."""
    from hums_mmae.tools import calibrate as cal_tool

    prov = flown_cal.provenance
    revs = int(prov.get("revs_per_run", 5))
    if prov.get("source") == "simulated":
        from hums_truth.fidelity import truth_spec

        fidelity = truth_spec(prov["truth_fidelity"], setup2.params_path)
        if not fidelity.ideal and fidelity.as_dict() != prov.get("fidelity"):
            raise AnalysisError(f"the flown calibration's truth {prov['truth_fidelity']!r} is "
                                "not this code's any more: its runs cannot be simulated again")
        z, u, made = cal_tool.simulated_runs(setup2, fidelity, prov["aircraft"], prov["runs"],
                                             prov["seed"], revs, with_inputs=True)
        cal = cal_tool.calibrate_runs(setup2, z, made, flown_cal.harmonics, u=u)
        what = (f"simulated truth {prov['truth_fidelity']}, aircraft {prov['aircraft']}, "
                f"{prov['runs']} healthy runs, seed {prov['seed']}")
    elif prov.get("source") == "recorded":
        bags = [b["bag"] for b in prov.get("bags", [])]
        missing = [b for b in bags if not Path(b).exists()]
        if missing or not bags:
            raise AnalysisError(f"the flown calibration's bags {missing or bags} are not here")
        cal = cal_tool.calibrate_command(setup2, bags, simulate=False, truth="", aircraft=0,
                                         runs=0, seed=0, harmonics=flown_cal.harmonics,
                                         min_runs=1, revs_per_run=revs)
        what = "recorded flights " + ", ".join(bags)
    else:
        raise AnalysisError(f"the flown calibration's source {prov.get('source')!r} is unknown")
    path = out / "compared_calibration.json"
    cal.save(path)
    return str(path), f"re-made for this bank from the flown calibration's runs ({what})"


def bank_comparison(off, setup, batch, names, n_per_run, n_runrev, true_name, kind: str,
                    calibration: str, explicit: bool, out: Path | None = None) -> dict:
    """The flown bank's verdicts beside another bank's (BANKS[kind]) on the same recorded runs,
    by the batch path. The compared bank's known inputs (E16) come from the bag's own tacho
    pulses and sample stamps (flight_inputs), whatever the flight's bank took. `calibration`
    ('' = none, SAME_RUNS = same_runs_calibration into `out`) is the compared bank's: a
    calibration is made for one bank, so the flown one is not reused. A compared bank that
    cannot be built (e.g. gust states with no calibration that learnt them) is an AnalysisError
    when asked for (`explicit`), else skipped and said why."""
    made_from = None
    try:
        if calibration == SAME_RUNS:
            calibration, made_from = same_runs_calibration(
                comparison_setup(setup, kind), setup.calibration(), out)
        setup2 = comparison_setup(setup, kind, calibration)
        bank2 = setup2.bank()
    except (ValueError, AnalysisError) as e:   # ParameterError, CalibrationMismatchError
        if explicit:
            raise AnalysisError(f"--compare-bank {kind}: {e}") from None
        return {"flown_bank": describe_bank(setup), "compared_bank": {"kind": kind},
                "skipped": f"{e} (--compare-calibration: a calibration made for the "
                           f"{kind.replace('_', '-')} bank)"}
    if list(bank2.names) != list(names):
        raise AnalysisError(f"--compare-bank {kind}: hypotheses {list(bank2.names)} against the "
                            f"flown {list(names)}")
    batch2 = batch_runs(off, setup2, bank2, n_per_run)

    def final(b):
        return {run: x["fitness"][n_runrev - 1] for run, x in b.items()
                if x["fitness"].shape[0] >= n_runrev}

    flown, alt = final(batch), final(batch2)
    runs = sorted(set(flown) & set(alt))
    v_flown = {r: names[int(np.argmax(flown[r]))] for r in runs}
    v_alt = {r: names[int(np.argmax(alt[r]))] for r in runs}

    def rates(v):
        if not runs:
            return {"identification_rate": None, "detection_rate": None}
        return {"identification_rate": sum(v[r] == true_name for r in runs) / len(runs),
                "detection_rate": sum(v[r] != "baseline" for r in runs) / len(runs)}

    compared = describe_bank(setup2)
    if made_from:
        compared["calibration_made"] = made_from
    return {"flown_bank": describe_bank(setup), "compared_bank": compared,
            "runs": [{"run": r, "flown": v_flown[r], "compared": v_alt[r],
                      "flown_fitness": float(np.max(flown[r])),
                      "compared_fitness": float(np.max(alt[r]))} for r in runs],
            "flown": rates(v_flown), "compared": rates(v_alt),
            "verdicts_changed": sum(v_flown[r] != v_alt[r] for r in runs)}


def analyze(bag, out_dir, plots: bool = True, calibration: str | None = None,
            compare_bank: str | None = None, compare_calibration: str | None = None,
            flown_calibration: str | None = None, rotor_params: str | None = None,
            severity: bool = False) -> dict:
    flight = load_flight(bag)
    info = flight["info"]
    resolve_recorded_paths(flight, bag, flown_calibration, rotor_params)
    flown_cal = _flown_calibration(flight["mmae"])
    setup, bank = rebuild_bank(flight["mmae"])
    names = list(bank.names)
    p = flight["mmae"]["params"]
    n_rev, n_runrev = p["samples_per_rev"], p["revs_per_run"]
    off = stream_offline(flight, setup, bank, as_flown=True)   # E30, E31 as the node flew
    rec_probs, rec_decs = recorded_outputs(flight)

    # (a) streaming re-run vs recorded
    diffs, matched = [], 0
    for so in off["samples"]:
        r = rec_probs.get((so.run, so.sample))
        if r is not None:
            matched += 1
            diffs.append(float(np.max(np.abs(r[1] - so.prob))))
    stream_max = max(diffs) if diffs else None
    # (b) batch re-run
    batch = batch_runs(off, setup, bank, n_rev * n_runrev)
    bdiffs = []
    for run, b in batch.items():
        for k, pr in enumerate(b["prob"]):
            r = rec_probs.get((run, k))
            if r is not None:
                bdiffs.append(float(np.max(np.abs(r[1] - pr))))
    batch_max = max(bdiffs) if bdiffs else None

    rec_final = {int(d.run): str(d.identified_name) for d in rec_decs if d.final}
    off_final = {d.run: (d.flag or NO_BASELINE) if d.flagged else names[d.identified]
                 for d in off["decisions"] if d.final}
    batch_final = {run: names[int(np.argmax(b["fitness"][n_runrev - 1]))]
                   for run, b in batch.items() if b["fitness"].shape[0] >= n_runrev}
    if setup.decision == "evidence":   # E31: the node's final decision by the run's evidence
        rule = flown_evidence_decision(setup)
        batch_final = {run: names[int(rule.decide(b["log_lik"][None], b["used"][None])[0])]
                       for run, b in batch.items() if run in batch_final}
    elif setup.decision == "innovation_tsa":   # E37: by the run's innovation average
        rule = flown_evidence_decision(setup)

        def e37(b):   # the node's rule: a phase missing for a missing channel is not decided
            ok = rule.statistics(b["innovations"][None], b["phase"], b["complete"][None])[2][0]
            if (not ok and (b["used"] & ~b["complete"]).any()) or not b["used"].any():
                return NO_INNOVATION_AVERAGE
            return names[int(rule.decide(b["log_lik"][None], b["innovations"][None],
                                         b["phase"], b["complete"][None])[0])]
        batch_final = {run: e37(b) for run, b in batch.items() if run in batch_final}
    runs = sorted(set(rec_final) | set(off_final))
    per_run = [{"run": r, "recorded": rec_final.get(r), "offline_stream": off_final.get(r),
                "offline_batch": batch_final.get(r)} for r in runs]
    agree = all(x["recorded"] == x["offline_stream"] for x in per_run if x["recorded"])
    truth = flight["truth"] or {}
    true_name = truth.get("fault") if truth.get("fault") not in (None, "none") else "baseline"
    recorded_fp = flight["mmae"].get("bank_fingerprint")
    current_fp = bank.fingerprint()
    warnings, notes = [], []
    if recorded_fp != current_fp and stream_max is not None and stream_max <= REPLAY_TOLERANCE:
        # the fingerprint hashes the models' bytes: the same bank built on another machine
        # (another BLAS kernel, another CPU) differs in the last bits and replays within the
        # tolerance; that is reported, and only a replay outside the tolerance is a warning
        notes.append(f"the bag was recorded by bank {recorded_fp or 'unknown'}, this code builds "
                     f"{current_fp}, and the probabilities replay within {stream_max:.3g} "
                     f"(<= {REPLAY_TOLERANCE:g}): the same bank, its models built with other "
                     "floating-point rounding (another machine or build)")
    if stream_max is None or stream_max > REPLAY_TOLERANCE:
        warnings.append(
            "the re-run does not reproduce the recorded probabilities: max |p_offline - "
            f"p_recorded| = {stream_max if stream_max is None else f'{stream_max:.3g}'} (bit-for-"
            f"bit replay allows {REPLAY_TOLERANCE:g}); the bag was recorded by bank "
            f"{recorded_fp or 'unknown (recorded before banks had a fingerprint)'}, this code "
            f"builds bank {current_fp}: regenerate the bag (bags/README.md) or analyze it with "
            "the code that recorded it")
    result = {
        "warnings": warnings, "notes": notes, "bank_fingerprint_recorded": recorded_fp,
        "bank_fingerprint": current_fp,
        "bag": str(info.path), "bag_complete": info.complete, "topics": info.counts,
        "true_case": truth.get("fault_label", "unknown"), "true_hypothesis": true_name,
        "hypotheses": names, "sensors": flight["mmae"]["sensors"],
        "samples_per_rev": n_rev, "revs_per_run": n_runrev,
        "samples_recorded_probabilities": len(rec_probs),
        "samples_offline": len(off["samples"]), "samples_compared": matched,
        "max_abs_prob_diff_stream": stream_max, "max_abs_prob_diff_batch": batch_max,
        "runs": per_run, "final_decisions_agree": agree,
        "identification_rate": (sum(1 for x in per_run if x["offline_stream"] == true_name)
                                / len(per_run)) if per_run else None,
        "detection_rate": (sum(1 for x in per_run if x["offline_stream"] not in (None, "baseline"))
                           / len(per_run)) if per_run else None,
        "rejected_inputs": off["rejected"],
        "verdicts": [{"runs_counted": int(m.runs_counted), "detections": int(m.detections),
                      "decision": str(m.decision_name), "complete": bool(m.complete)}
                     for _, m in flight["msgs"].get(system_topics.VERDICT_TOPIC, [])][-1:],
    }
    other = None
    if calibration is not None:
        other = "" if calibration == "none" else calibration
    elif flown_cal:
        other = ""        # flown calibrated: show what the nominal bank would have said
    if other is not None and other != flown_cal:
        result["calibration_effect"] = calibration_effect(
            off, setup, batch, names, n_rev * n_runrev, n_runrev, true_name, other)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # the new bank's decisions beside the old (issue 27): by default the other of BANKS, made
    # from the flown calibration's healthy runs when the flight was flown calibrated
    if compare_bank != "none":
        kind = compare_bank or ("disturbance_aware" if bank_kind(setup) == "blind" else "blind")
        if compare_calibration is None:
            cal2 = SAME_RUNS if flown_cal else ""
        else:
            cal2 = "" if compare_calibration == "none" else compare_calibration
        if cal2 == SAME_RUNS and not flown_cal:
            raise AnalysisError(f"--compare-calibration {SAME_RUNS}: the flight was flown "
                                "without a calibration")
        result["bank_comparison"] = bank_comparison(
            off, setup, batch, names, n_rev * n_runrev, n_runrev, true_name, kind, cal2,
            explicit=compare_bank is not None or compare_calibration is not None, out=out)
    result["bank"] = describe_bank(setup)
    recorded_sev = recorded_severities(flight)
    if recorded_sev:
        result["severity_recorded"] = recorded_sev
    if severity:
        result["severity"] = run_severities(setup, batch, batch_final)
    if plots:
        result["plots"] = make_plots(out, off, batch, bank, names, n_rev, n_runrev, truth)
    (out / "report.json").write_text(json.dumps(result, indent=1, default=str))
    (out / "report.md").write_text(report_md(result))
    result["report"] = str(out / "report.md")
    return result


def make_plots(out: Path, off, batch, bank, names, n_rev, n_runrev, truth) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = {}
    ss = off["samples"]
    if not ss:
        return files
    t0 = ss[0].stamp_ns
    t = np.array([(s.stamp_ns - t0) / 1e9 for s in ss])
    P = np.stack([s.prob for s in ss])
    fig, ax = plt.subplots(figsize=(11, 4.5))
    for j, n in enumerate(names):
        ax.plot(t, P[:, j], lw=1.2, label=n)
    for s, tt in zip(ss, t):
        if s.phase == 0:
            ax.axvline(tt, color="k" if s.revolution == 0 else "0.8",
                       lw=1.0 if s.revolution == 0 else 0.5, zorder=0)
    ax.set_xlabel("time since first analysed sample [s]  (grey: revolutions, black: run starts)")
    ax.set_ylabel("hypothesis probability p_j")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"MMAE probabilities (true case: {truth.get('fault_label', '?')})")
    ax.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "probabilities.png", dpi=110)
    plt.close(fig)
    files["probabilities"] = str(out / "probabilities.png")

    decs = off["decisions"]
    if decs:
        Q = np.stack([d.fitness for d in decs])
        fig, ax = plt.subplots(figsize=(11, 3.8))
        x = np.arange(len(decs))
        bottom = np.zeros(len(decs))
        for j, n in enumerate(names):
            ax.bar(x, Q[:, j], bottom=bottom, label=n, width=0.85)
            bottom += Q[:, j]
        ax.set_xticks(x, [f"r{d.run}.{d.revolution + 1}" + ("*" if d.final else "") for d in decs],
                      rotation=90, fontsize=7)
        ax.set_ylabel("fitness q_j: mean probability per revolution")
        ax.set_xlabel("run.revolution  (* = the single-run verdict revolution)")
        ax.set_title("fitness per revolution")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        fig.tight_layout()
        fig.savefig(out / "fitness.png", dpi=110)
        plt.close(fig)
        files["fitness"] = str(out / "fitness.png")

    if batch:
        run = max(batch)
        b = batch[run]
        j = int(np.argmax(b["fitness"][-1]))
        z = b["z"]
        pred = one_step_predictions(bank, j, z, b.get("u"))
        chans = list(bank.channels)
        m = len(chans)
        cols = 3 if m > 6 else 2
        rows = int(np.ceil(m / cols))
        fig, axes = plt.subplots(rows, cols, figsize=(12, 1.9 * rows + 0.8), sharex=True,
                                 squeeze=False)
        tt = np.arange(z.shape[0]) / n_rev
        unit_of = dict(zip((truth or {}).get("channels", []), (truth or {}).get("units", [])))
        for i, c in enumerate(chans):
            ax = axes[i // cols][i % cols]
            ax.plot(tt, z[:, i], ".", ms=1.5, color="0.5", label="measured")
            ax.plot(tt, pred[:, i], lw=1.0, color="C3", label=f"predicted ({names[j]})")
            ax.set_title(c, fontsize=8)
            ax.set_ylabel(f"[{unit_of.get(c, '?')}]", fontsize=7)
            ax.tick_params(labelsize=7)
        for i in range(m, rows * cols):
            axes[i // cols][i % cols].axis("off")
        axes[0][0].legend(fontsize=7)
        fig.supxlabel("revolutions into the run")
        fig.suptitle(f"run {run}: measured vs one-step prediction of the identified model "
                     f"{names[j]}", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / "channels.png", dpi=100)
        plt.close(fig)
        files["channels"] = str(out / "channels.png")
    return files


def run_severities(setup, batch, batch_final) -> list:
    """Per detected run the severity of its identified fault (E21-E23) from the batch re-run's
    data (the node's rule: a sample without its inputs is left out), core/severity.py's
    sub-bank of the flown bank's set-up over 0 .. 2 x the bank's change of the fault."""
    from hums_mmae.core import severity as sv
    estimator = sv.SeverityEstimator(setup, sv.bank_references(setup))
    out = []
    for run, b in sorted(batch.items()):
        name = batch_final.get(run)
        if name in (None, "baseline") or name not in estimator.grids:
            continue
        z, u = b["z"], b["u"]
        if u is not None:
            z = np.where(np.isfinite(u).all(axis=-1)[:, None], z, np.nan)
            u = u[None]
        e = estimator.estimate(name, z[None], u)[0]
        out.append({"run": int(run), **e.to_dict(), "text": e.text()})
    return out


def recorded_severities(flight) -> list:
    """The MMAE node's recorded severity estimates (/hums/mmae/severity, SeverityEstimate:
    E21-E23 per run after its final decision), one dict per message in the bag's order."""
    out = []
    for _, m in flight["msgs"].get(system_topics.SEVERITY_TOPIC, []):
        out.append({"run": int(m.run), "fault": str(m.fault), "identified": bool(m.identified),
                    "value": float(m.estimate), "value_low": float(m.lower),
                    "value_high": float(m.upper), "unit": str(m.unit),
                    "quantity": str(m.quantity), "change": float(m.change),
                    "at_bound": bool(m.at_bound), "flagged": bool(m.flagged),
                    "reason": str(m.reason), "flight_hours": float(m.flight_hours),
                    "first_sample": int(m.first_sample), "text": str(m.text)})
    return out


def severity_md(recorded: list, offline) -> list:
    """The severity table of the report: per run and fault the recorded estimate (the node's,
    in flight) beside the offline recomputation (--severity) where there is one."""
    def cell(x):
        if x is None:
            return "-"
        if x.get("flagged"):
            return f"not estimated ({x['reason']})"
        return x["text"].split(": ", 1)[1] + (" (at the grid's top)" if x["at_bound"] else "")

    rec = {(x["run"], x["fault"]): x for x in recorded}
    off = {(x["run"], x["fault"]): x for x in (offline or [])}
    keys = sorted(set(rec) | set(off))
    head = ("Severity of each run's fault (E21-E23, posterior median and 90 % interval): "
            "recorded by the MMAE node in flight"
            + (", and recomputed offline (--severity)" if offline is not None else "") + ":")
    cols = "| run | fault | recorded |" + (" offline |" if offline is not None else "")
    rule = "|---|---|---|" + ("---|" if offline is not None else "")
    rows = [f"| {r} | {f} | {cell(rec.get((r, f)))} |"
            + (f" {cell(off.get((r, f)))} |" if offline is not None else "") for r, f in keys]
    return [head, "", cols, rule, *rows, ""]


def report_md(r: dict) -> str:
    def f(x):
        return "n/a" if x is None else f"{x:.3g}"

    lines = [f"# Flight analysis: {Path(r['bag']).name}", "",
             *[f"**WARNING: {w}**\n" for w in r.get("warnings", [])],
             *[f"Note: {n}\n" for n in r.get("notes", [])],
             f"- bag: `{r['bag']}` ("
             + ("complete" if r["bag_complete"] else "cut off, read up to its last complete chunk")
             + ")",
             f"- true case: **{r['true_case']}**; bank: {', '.join(r['hypotheses'])} on "
             f"{'+'.join(r['sensors'])}, N={r['samples_per_rev']} samples/rev, "
             f"{r['revs_per_run']} revs/run",
             f"- samples: {r['samples_recorded_probabilities']} recorded probabilities, "
             f"{r['samples_offline']} re-run offline, {r['samples_compared']} compared",
             f"- max |p_offline - p_recorded|: streaming path {f(r['max_abs_prob_diff_stream'])}, "
             f"batch FilterBank.run {f(r['max_abs_prob_diff_batch'])}",
             f"- identification rate {f(r['identification_rate'])}, detection rate "
             f"{f(r['detection_rate'])} over {len(r['runs'])} runs; recorded and re-run final "
             f"decisions {'agree' if r['final_decisions_agree'] else 'DISAGREE'}",
             f"- rejected / repaired inputs: {r['rejected_inputs'] or 'none'}", ""]
    if r["verdicts"]:
        v = r["verdicts"][-1]
        lines += [f"Ground-station verdict: **{v['decision']}** ({v['detections']} of "
                  f"{v['runs_counted']} runs detected damage{', complete' if v['complete'] else ''}).",
                  ""]
    ce = r.get("calibration_effect")
    if ce:
        lines += [f"Calibration effect: flown with `{ce['flown_calibration']}`, compared with "
                  f"`{ce['compared_calibration']}`: {ce['verdicts_changed']} of {len(ce['runs'])} "
                  f"verdicts change; identification rate {f(ce['flown']['identification_rate'])} "
                  f"-> {f(ce['compared']['identification_rate'])}, detection rate "
                  f"{f(ce['flown']['detection_rate'])} -> {f(ce['compared']['detection_rate'])}.",
                  "", "| run | flown bank | compared bank |", "|---|---|---|",
                  *[f"| {x['run']} | {x['flown']} | {x['compared']} |" for x in ce["runs"]], ""]
    bc = r.get("bank_comparison")
    if bc:
        def bank(d):
            if "known_inputs" not in d:
                return d["kind"].replace("_", "-")
            parts = [d["kind"].replace("_", "-") + " bank"]
            parts.append("rotor speed known (E16)" if d["known_inputs"] != "none"
                         else "rotor speed blind")
            g = d.get("gust")
            parts.append("gust states (E18" + (f": sigma_w {g['sigma_w_m_s']:.3g} m/s, L_w "
                                                f"{g['length_m']:.3g} m)" if g else ")")
                         if d["gust_model"] != "none" else "white gusts")
            parts.append(f"calibration `{d['calibration']}`"
                         + (f" ({d['calibration_made']})" if d.get("calibration_made") else ""))
            return ", ".join(parts)

        lines += [f"Bank comparison: flown: {bank(bc['flown_bank'])}; compared: "
                  f"{bank(bc['compared_bank'])}."]
        if "skipped" in bc:
            lines += [f"Not compared: {bc['skipped']}", ""]
        else:
            lines += [f"{bc['verdicts_changed']} of {len(bc['runs'])} verdicts change; "
                      f"identification rate {f(bc['flown']['identification_rate'])} (flown) vs "
                      f"{f(bc['compared']['identification_rate'])} (compared), detection rate "
                      f"{f(bc['flown']['detection_rate'])} vs {f(bc['compared']['detection_rate'])}.",
                      "", "| run | flown bank (q) | compared bank (q) |", "|---|---|---|",
                      *[f"| {x['run']} | {x['flown']} ({x['flown_fitness']:.3f}) | "
                        f"{x['compared']} ({x['compared_fitness']:.3f}) |" for x in bc["runs"]],
                      ""]
    if r.get("severity_recorded") or r.get("severity") is not None:
        lines += severity_md(r.get("severity_recorded") or [], r.get("severity"))
    lines += ["| run | recorded | re-run (stream) | re-run (batch) |", "|---|---|---|---|"]
    for x in r["runs"]:
        lines.append(f"| {x['run']} | {x['recorded']} | {x['offline_stream']} | "
                     f"{x['offline_batch']} |")
    lines.append("")
    for k, pth in (r.get("plots") or {}).items():
        lines.append(f"![{k}]({Path(pth).name})")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    if Path(args.out).exists() and not Path(args.out).is_dir():
        print(f"hums analyze: --out {args.out} is an existing file, not a directory",
              file=sys.stderr)
        return 2
    try:  # before the work (issue 28.12): the report could not be written after it
        import tempfile
        Path(args.out).mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".hums-write-probe-", dir=args.out)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        print(f"hums analyze: --out {args.out}: cannot write there ({e.strerror or e})",
              file=sys.stderr)
        return 2
    try:
        r = analyze(args.bag, args.out, plots=not args.no_plots,
                    calibration=getattr(args, "calibration", None),
                    compare_bank=getattr(args, "compare_bank", None),
                    compare_calibration=getattr(args, "compare_calibration", None),
                    flown_calibration=getattr(args, "flown_calibration", None),
                    rotor_params=getattr(args, "rotor_params", None),
                    severity=getattr(args, "severity", False))
    except (AnalysisError, bagio.BagError, ValueError) as e:
        print(f"hums analyze: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(r, indent=1, default=str))
    else:
        print(Path(r["report"]).read_text())
    for w in r["warnings"]:  # loud, on stderr too (also with --json)
        print(f"hums analyze: WARNING: {w}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="hums analyze", description=__doc__.split("\n\n")[0])
    options.add_analyze_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
