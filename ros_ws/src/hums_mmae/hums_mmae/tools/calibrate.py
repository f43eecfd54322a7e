"""`hums calibrate`: a calibrated baseline from healthy flights (docs/calibration.md).

Sources of the healthy runs:
- recorded flights (`hums calibrate BAG_OR_FLIGHT_DIR... --out cal.json`): each bag's sensor
  streams and tacho go through the MMAE node's own aligner (tools/offline.stream_offline), and
  every complete single run (all samples, every channel, from a tacho pulse) is a healthy run;
  a bank with known inputs (E16) takes each run's u from the bag's tacho pulses and sample
  stamps as the node does (BankSetup.inputs_from_stamps), and with gust states (E18) the
  calibration learns their intensity and scale from those runs as from simulated ones; a bank
  with the warm start (E30) takes each run's history from the bag's tacho before the run, as
  the node does (BankSetup.history_from_stamps: a recording's first run has none and starts
  from x0, a run with less than H revolutions before it from rest at the recording's first
  pulse); a bank with the evidence decision (E31) gets its healthy statistics from the runs
  held out of the cross-validation's calibrations (``healthy_statistics``, --folds);
- simulated flights (`--simulate --truth realistic --aircraft SEED --runs K`): the truth of
  hums_truth, undamaged.
The bank the calibration is for comes from the same options as `hums run` (sensors, noise,
samples per rev, rotor parameters); core/calibration.calibrate does the rest. Bad input (no
tacho, too few complete runs, a damaged or other-rotor flight) raises CalibrationError: one line,
exit 2, and nothing is written.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hums_mmae.core.calibration import CalibrationError, calibrate
from hums_truth.acquisition import DEFAULT_RUN_REVS


def _bag_runs(bag, setup, revs_per_run: int, rotor_hash: str):
    """(z, u, u_history, provenance) of one recorded flight: z (runs, samples, m) its complete
    healthy runs; u (runs, samples, 2) their known inputs for a bank with them (E16), else None;
    u_history (runs, H N, 2) their inputs before each run for a bank with the warm start (E30,
    the node's: BankSetup.history_from_stamps), else None. u is
    what the MMAE node computes from the flight's tacho pulses and sample stamps
    (BankSetup.inputs_from_stamps through offline.flight_inputs); a run with a sample without
    its inputs (the flight's first revolution, a lost pulse) is not complete for such a bank."""
    from hums_mmae.tools import bagio, offline
    from hums_runtime import system_topics

    try:
        info = bagio.bag_info(bag)
    except bagio.BagError as exc:
        raise CalibrationError(f'{bag}: {exc}') from None
    topics = [t for t in info.topics if t != system_topics.DIAG_TOPIC]
    if system_topics.TACHO_TOPIC not in topics or not info.counts.get(system_topics.TACHO_TOPIC):
        raise CalibrationError(f'{info.path}: no tacho ({system_topics.TACHO_TOPIC}): the runs '
                               'cannot be aligned to the rotor phase')
    msgs = bagio.load_messages(bag, topics)
    truth = offline.recorded_config(msgs, system_topics.TRUTH_CONFIG_TOPIC) or {}
    if truth.get('fault') not in (None, 'none'):
        raise CalibrationError(f'{info.path}: flown with fault {truth.get("fault_label") or truth["fault"]}: '
                               'a calibration needs healthy flights')
    mmae = offline.recorded_config(msgs, system_topics.MMAE_CONFIG_TOPIC) or {}
    recorded_hash = mmae.get('rotor_params_hash')
    if recorded_hash is not None and recorded_hash != rotor_hash:
        raise CalibrationError(f'{info.path}: recorded with rotor parameters {recorded_hash}, the '
                               f'bank uses {rotor_hash}: a different rotor')
    n = setup.samples_per_rev
    recorded_n = (mmae.get('params') or {}).get('samples_per_rev', truth.get('samples_per_rev'))
    if recorded_n is not None and int(recorded_n) != n:
        raise CalibrationError(f'{info.path}: recorded at {recorded_n} samples per rev, the bank '
                               f'has {n} (--samples-per-rev)')
    flight = {'info': info, 'msgs': msgs,
              'mmae': {'params': {'samples_per_rev': n, 'revs_per_run': revs_per_run}}}
    from hums_mmae.core.bank import FilterBank
    nominal, _ = setup.baseline_model_factory()
    bank = FilterBank([nominal], p_min=0.0)
    off = offline.stream_offline(flight, setup, bank)
    runs = offline.batch_runs(off, setup, bank, n * revs_per_run)
    complete = [r for r in runs.values() if np.all(np.isfinite(r['z']))]
    u, without_inputs = None, 0
    if setup.known_inputs != 'none':
        # E16: u of each run from the bag's own tacho and stamps, exactly as the node had it
        u_all = offline.flight_inputs(off, setup, [r['stamps'] for r in complete]) \
            if complete else np.empty((0, n * revs_per_run, 2))
        have = np.isfinite(u_all).all(axis=(1, 2))
        without_inputs = int(np.count_nonzero(~have))
        complete = [r for r, ok in zip(complete, have) if ok]
        u = u_all[have]
    u_history, history_revs = None, None
    if setup.warm_start_revs:   # E30: each run's history from the bag's tacho before it
        u_history, history_revs = setup.history_from_stamps(
            off['pulses_ns'], [r['stamps'][0] for r in complete])
    prov = {'bag': str(info.path), 'runs_complete': len(complete),
            'runs_incomplete': len(runs) - len(complete),
            'truth': {k: truth.get(k) for k in ('fault', 'seed', 'truth_fidelity', 'aircraft')
                      if k in truth}}
    if setup.known_inputs != 'none':
        prov['runs_without_inputs'] = without_inputs   # counted in runs_incomplete
        prov['known_inputs_from'] = 'the bag\'s tacho pulses and sample stamps'
    if history_revs is not None:   # runs short of H revolutions of tacho before them
        prov['warm_start_history_revs'] = history_revs.tolist()
    m = len(setup.sensors.channels)
    z = np.stack([r['z'] for r in complete]) if complete else np.empty((0, n * revs_per_run, m))
    return z, u, u_history, prov


def simulated_runs(setup, fidelity, aircraft: int, runs: int, seed: int,
                   revs_per_run: int = DEFAULT_RUN_REVS,
                   with_inputs: bool = False, with_history: bool = False, flights=None):
    """(runs, samples, m) healthy simulated runs of an aircraft and their provenance; with
    with_inputs, (z, u, provenance) with u their tacho-measured known inputs (E16, None for a
    bank without). flights: a hums_truth.flights.FlightCache the runs are flown through (the
    same runs for every sensor set and bank: integrated once, bit for bit)."""
    from hums_truth.rigid.truth import simulate_truth
    rec = simulate_truth(setup.params(), None, setup.sensors, n_runs=runs, n_revs=revs_per_run,
                         samples_per_rev=setup.samples_per_rev, seed=seed, fidelity=fidelity,
                         aircraft=aircraft, flights=flights)
    provenance = {'source': 'simulated', 'truth_fidelity': fidelity.label,
                   'fidelity': fidelity.as_dict() if not fidelity.ideal else None,
                   'aircraft': int(aircraft), 'seed': int(seed), 'runs': int(runs),
                   'revs_per_run': int(revs_per_run)}
    if with_history:   # and the inputs before each run, for the warm start (E30)
        return rec.z, setup.inputs_from_record(rec), setup.history_from_record(rec), provenance
    if with_inputs:
        return rec.z, setup.inputs_from_record(rec), provenance
    return rec.z, provenance


def calibrate_runs(setup, z, provenance, harmonics, min_runs: int = 1, fit_noise: bool = True,
                   u=None, u_history=None, learn_evidence: bool = True):
    """core.calibration.calibrate for the bank of `setup` on healthy runs z (known inputs u;
    u_history their inputs before each run, for a bank with the warm start E30); for a bank
    with E31's evidence decision (and learn_evidence), its healthy statistics learnt on the
    same runs by the calibrated bank itself (in-sample; healthy_statistics learns them on
    held-out runs instead)."""
    from hums_mmae.core.bank_setup import rotor_params_hash
    params = setup.params()
    nominal, model_for = setup.baseline_model_factory(params)
    provenance = dict(provenance)
    provenance['rotor_params_path'] = setup.params_path or 'packaged articulated.yaml'
    provenance['process_noise_scale_base'] = setup.process_noise_scale
    provenance['measurement_noise_scale_base'] = setup.measurement_noise_scale
    provenance['known_inputs'] = setup.known_inputs   # its noise scales are for such a bank
    provenance['gust_model'] = setup.gust_model        # and for its gust states (E18)
    if setup.warm_start_revs:                           # and its start (E30)
        if u_history is None:
            raise CalibrationError('a bank with the warm start (E30) is calibrated with the '
                                   'inputs before each run: none were given')
        provenance['warm_start_revs'] = setup.warm_start_revs
    from hums_mmae.tools.flight_checks import hypothesis_labels
    provenance['hypotheses'] = hypothesis_labels(setup)  # the bank it was made with (28.7)
    # the gust's intensity and scale are learnt unless the set-up gives them
    learn_gust = setup.gust_model != 'none' and setup.gust_sigma_w is None
    cal = calibrate(z, np.arange(z.shape[1]) % setup.samples_per_rev, nominal, model_for,
                    sensors=setup.sensors.names, sensor_sigma=setup.sensors.sigma,
                    rotor_params_hash=rotor_params_hash(params), provenance=provenance,
                    harmonics=harmonics, fit_noise=fit_noise, min_runs=min_runs, u=u,
                    fit_gust=learn_gust, u_history=u_history)
    if setup.decision == 'argmax' or not learn_evidence:
        return cal
    # E31: the calibrated bank on the runs it was calibrated on (the outliers left out)
    import dataclasses as _dc

    from hums_mmae.core.bank import FilterBank
    from hums_mmae.core.decisions import EvidenceDecision
    keep = np.setdiff1d(np.arange(z.shape[0]), cal.outliers)
    innovations = setup.decision == 'innovation_tsa'   # E36 averages the baseline's innovations
    bank = FilterBank(setup.models(calibration=cal), p_min=setup.p_min)
    hist = bank.run(z[keep], store_residuals=innovations, u=None if u is None else u[keep],
                    u_history=None if u_history is None else u_history[keep])
    if innovations:   # E36, E37: on the same runs, in-sample (the threshold leave-one-out)
        from hums_mmae.core.innovation_decision import InnovationTSADecision, innovation_signatures
        signatures = innovation_signatures(bank, setup.samples_per_rev,
                                           z.shape[1] // setup.samples_per_rev,
                                           warm_start_revs=setup.warm_start_revs)
        learnt = InnovationTSADecision.learn(hist.log_lik, hist.norm_residual[:, :, 0, :],
                                             hist.phase, setup.samples_per_rev, signatures,
                                             setup.design_p_fa, hist.rejected == 0)
        return _dc.replace(cal, evidence_decision=learnt.to_dict())
    learnt = EvidenceDecision.learn(hist.log_lik, setup.design_p_fa, 0, hist.rejected == 0)
    return _dc.replace(cal, evidence_decision=learnt.to_dict())


def calibrate_command(setup, sources, *, simulate: bool, truth: str, aircraft: int, runs: int,
                      seed: int, harmonics, min_runs: int, revs_per_run: int = DEFAULT_RUN_REVS,
                      fit_noise: bool = True, folds: int = 0, out=None):
    """The Calibration of `hums calibrate` (not written: the caller writes it); from recorded
    flights with ``folds`` >= 2, with the healthy statistics of its runs, cross-validated
    (``healthy_statistics``: the ground station's design)."""
    from hums_mmae.core.bank_setup import rotor_params_hash
    params = setup.params()
    rotor_hash = rotor_params_hash(params)
    if simulate:
        if sources:
            raise CalibrationError('--simulate takes no bags: give either bags or --simulate')
        if runs < 1:
            raise CalibrationError(f'--runs {runs}: at least 1 simulated run')
        from hums_truth.fidelity import truth_spec
        fidelity = truth_spec(truth, setup.params_path)
        u_history = None
        if setup.warm_start_revs:   # E30: the inputs of each run's pre-run tacho too
            z, u, u_history, provenance = simulated_runs(setup, fidelity, aircraft, runs, seed,
                                                         revs_per_run, with_history=True)
        else:
            z, u, provenance = simulated_runs(setup, fidelity, aircraft, runs, seed,
                                              revs_per_run, with_inputs=True)
    else:
        if not sources:
            raise CalibrationError('no healthy flights: give bags / flight directories or --simulate')
        parts, inputs, histories, bags = [], [], [], []
        for bag in sources:
            z_bag, u_bag, h_bag, prov = _bag_runs(bag, setup, revs_per_run, rotor_hash)
            parts.append(z_bag)
            inputs.append(u_bag)
            histories.append(h_bag)
            bags.append(prov)
        z = np.concatenate(parts)
        # E16: each bag's runs with the inputs the node had on them (None: a bank without)
        u = None if setup.known_inputs == 'none' else np.concatenate(inputs)
        # E30: and the inputs before each run, as the node had them (None: no warm start)
        u_history = np.concatenate(histories) if setup.warm_start_revs else None
        provenance = {'source': 'recorded', 'bags': bags, 'revs_per_run': int(revs_per_run)}
    if z.shape[0] < min_runs:
        raise CalibrationError(f'{z.shape[0]} complete healthy runs, at least {min_runs} needed '
                               '(--min-runs)')
    held_out = not simulate and folds >= 2   # E31's statistics then from the held-out runs
    # E37's are learnt on every run (its threshold is already each run's leave-one-out
    # projection), the held-out runs then decided by it for the ground station's design
    cal = calibrate_runs(setup, z, provenance, harmonics, min_runs, fit_noise, u, u_history,
                         learn_evidence=not held_out or setup.decision == 'innovation_tsa')
    if not held_out:   # simulated: --monte-carlo gives the ground station's figures
        return cal
    cal = healthy_statistics(cal, setup, z, u, provenance, harmonics, min_runs, fit_noise,
                             folds, revs_per_run, out, u_history=u_history)
    if setup.decision == 'evidence' and cal.evidence_decision is None:
        raise CalibrationError(f'--decision evidence: {z.shape[0]} complete healthy runs, the '
                               'held-out statistics of E31 need at least 4 (two folds of 2; '
                               'record more healthy runs, or --folds 0 for in-sample ones)')
    return cal


def monte_carlo_figures(cal, setup, out, *, truth: str, aircraft: int, runs: int, seed: int,
                        revs_per_run: int = DEFAULT_RUN_REVS):
    """The single-run p_FA / p_D of the calibrated bank on the truth it was calibrated on
    (undamaged and every damaged hypothesis, `runs` runs each of `revs_per_run` revolutions,
    the calibration runs' length): the ground station's design figures (docs/calibration.md;
    the ground station checks their run length against its own). Returns the calibration with
    them."""
    import dataclasses

    from hums_mmae.study.rigid import study_cell
    tmp = Path(out).with_name(Path(out).name + '.mc.tmp')
    cal.save(tmp)
    try:
        calibrated = dataclasses.replace(setup, calibration_path=str(tmp))
        cells = {}
        for name in calibrated.names:
            fault = 'none' if name == 'baseline' else name
            severity = None if fault == 'none' or setup.severities is None else setup.severities[fault]
            r = study_cell(calibrated, fault, runs=runs, seed=seed + 7, severity=severity,
                           min_runs=runs, truth=truth, aircraft=aircraft, revs=revs_per_run)
            cells[fault] = {k: r[k] for k in ('names', 'true_index', 'n_runs', 'p_fa', 'p_d',
                                              'p_i', 'identified_counts', 'revs_per_run')
                            if k in r}
    finally:
        tmp.unlink(missing_ok=True)
    desc = (f'truth {truth}, aircraft {aircraft}, {runs} runs per cell of {revs_per_run} '
            'revolutions')
    return dataclasses.replace(cal, monte_carlo={'description': desc, 'cells': cells,
                                                 'revs_per_run': int(revs_per_run)})


def check_out_file(out) -> Path:
    """A --out the calibration can be written to, checked before the work (issue 28.12: a
    read-only folder failed after the calibration was made); CalibrationError otherwise."""
    import os
    import tempfile
    out = Path(out)
    if out.is_dir():
        raise CalibrationError(f'--out {out} is a directory: give the calibration file name')
    if not out.parent.is_dir():
        raise CalibrationError(f'--out {out}: directory {out.parent} does not exist')
    try:  # a real probe: permissions, a read-only file system, a full disk
        fd, probe = tempfile.mkstemp(prefix='.hums-write-probe-', dir=out.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise CalibrationError(f'--out {out}: cannot write in {out.parent} '
                               f'({e.strerror or e})') from None
    return out


def write_calibration(cal, out) -> Path:
    """Write the calibration to `out` (atomically); a bad --out is a CalibrationError."""
    return cal.save(check_out_file(out))


def calibrate_by_flight_state(setup, *, truth: str, aircraft: int, runs: int, seed: int,
                              harmonics, min_runs: int, revs_per_run: int = 5,
                              fit_noise: bool = True, airspeed_gap_kt: float | None = None,
                              weight_gap_fraction: float | None = None):
    """`hums calibrate --simulate --regimes flight_state`: a CalibrationSet with one baseline
    per flight regime of the aircraft's healthy runs (core/regimes.py). The runs are grouped
    by their *measured* flight state (the record's indicated airspeed and gross-weight
    estimate, never the truth's flight index), each group's bin learnt from its runs, and each
    group calibrated alone (core.calibration.calibrate). A group with fewer than `min_runs`
    runs is a CalibrationError naming it: fly more runs."""
    from hums_mmae.core import regimes as R
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    if runs < 1:
        raise CalibrationError(f'--runs {runs}: at least 1 simulated run')
    gaps = {'airspeed_gap_kt': R.DEFAULT_AIRSPEED_GAP_KT if airspeed_gap_kt is None else airspeed_gap_kt,
            'weight_gap_fraction': (R.DEFAULT_WEIGHT_GAP_FRACTION if weight_gap_fraction is None
                                    else weight_gap_fraction)}
    fidelity = truth_spec(truth, setup.params_path)
    rec = simulate_truth(setup.params(), None, setup.sensors, n_runs=runs, n_revs=revs_per_run,
                         samples_per_rev=setup.samples_per_rev, seed=seed, fidelity=fidelity,
                         aircraft=aircraft)
    provenance = {'source': 'simulated', 'truth_fidelity': fidelity.label,
                  'fidelity': fidelity.as_dict() if not fidelity.ideal else None,
                  'aircraft': int(aircraft), 'seed': int(seed), 'runs': int(runs)}
    return calibrate_record_by_flight_state(setup, rec, provenance, harmonics, min_runs, gaps,
                                            fit_noise)


def calibrate_record_by_flight_state(setup, rec, provenance: dict, harmonics, min_runs: int,
                                     gaps: dict, fit_noise: bool = True):
    """A CalibrationSet with one baseline per flight regime of a truth record's healthy runs
    (docs/method.md 4.1): the runs grouped by their *measured* flight state (core/regimes.py
    group_flight_states at `gaps`; the truth's flight index is never read, only recorded in the
    provenance), each group calibrated alone with its runs' known inputs and, for a bank with
    the warm start, their pre-run histories (E16, E30). A group of fewer than `min_runs` runs
    is a CalibrationError naming it. `hums calibrate --simulate --regimes flight_state` and the
    onset study's regime cells (study/onset.regime_calibration) both take it."""
    import dataclasses

    from hums_mmae.core import regimes as R
    from hums_mmae.core.calibration import CalibrationSet
    u, u_history = setup.inputs_from_record(rec), setup.history_from_record(rec)
    regimes, labels = R.regimes_from_groups(
        rec.airspeed_kt, rec.gross_weight_kg,
        R.group_flight_states(rec.airspeed_kt, rec.gross_weight_kg, **gaps), **gaps)
    cals = []
    for k, regime in enumerate(regimes):
        sel = np.flatnonzero(labels == k)
        if sel.size < min_runs:
            raise CalibrationError(f'regime {regime.describe()}: {sel.size} healthy runs, at least '
                                   f'{min_runs} needed (fly more runs)')
        regime_provenance = {**provenance, 'regime_runs': sel.tolist(), 'regime_grouping': gaps,
                             # what the truth flew in them (the grouping never saw it)
                             'truth_flight_conditions':
                                 sorted(set(rec.flight_condition[sel].tolist())),
                             'measured_airspeed_kt_mean': float(rec.airspeed_kt[sel].mean()),
                             'measured_gross_weight_kg_mean':
                                 float(rec.gross_weight_kg[sel].mean())}
        cal = calibrate_runs(setup, rec.z[sel], regime_provenance, harmonics, min_runs, fit_noise,
                             None if u is None else u[sel],
                             None if u_history is None else u_history[sel])
        cals.append(dataclasses.replace(cal, regime=regime))
    return CalibrationSet(tuple(cals))


DEFAULT_FOLDS = 5   # hums calibrate BAGS --folds: k of the cross-validation of the healthy statistics


def fold_labels(n_runs: int, folds: int, seed: int = 0) -> np.ndarray:
    """The fold (0..k-1) of each run: a seeded permutation dealt round-robin, so every fold has
    n/k runs (+-1) and no fold is one flight's runs in a row."""
    perm = np.random.default_rng([int(seed), 28]).permutation(n_runs)
    labels = np.empty(n_runs, dtype=int)
    labels[perm] = np.arange(n_runs) % folds
    return labels


def healthy_statistics(cal, setup, z, u, provenance, harmonics, min_runs: int, fit_noise: bool,
                       folds: int = DEFAULT_FOLDS, revs_per_run: int = DEFAULT_RUN_REVS,
                       out=None, seed: int = 0, u_history=None):
    """The healthy per-run statistics the ground station designs its test from, learnt from
    the recorded runs themselves, each run held out of the baseline that scores it (issue 28.9).

    k-fold cross-validation: the runs are dealt into k folds; for each fold a calibration is
    made as ``cal`` was (same options) from the other folds' runs, and the bank it calibrates
    decides the fold's runs. So every run is scored as a future flight will be, against a
    baseline learnt without it (scored by the final calibration itself, learnt on all runs,
    the healthy p_FA would be optimistic). Per held-out run: its evidence l (E19) and its
    identified hypothesis (E11). The fault classes cannot be flown by an operator: each
    held-out run is scored once more with each damaged hypothesis's model change added,
    z + (y*_j,cal - y*_0,cal) per phase (the calibrated bank's own prediction of what fault j
    changes; its dynamics and known-input response are the healthy run's: an approximation).

    A bank with the evidence decision (E31) takes its healthy statistics mu, s from the
    held-out healthy runs' evidence (the calibration's in-sample ones understate the spread,
    docs/method.md section 8, case 10), and every held-out run of every class is identified
    by that decision (its statistics include the healthy run being scored: 1/n of them). A
    bank with the innovation-average decision (E37) keeps the one ``cal`` learnt on every run
    (its threshold the runs' leave-one-out projections) and identifies each held-out run by it
    on the innovations of the fold's bank.
    u_history: the runs' inputs before them, for a bank with the warm start (E30).

    Returns ``cal`` with ``monte_carlo``: the single-run cells (the healthy cell's p_FA, each
    fault cell's p_D and p_I: what the n_of_nd / identity designs read) and ``verdict_design``
    (core/sequential.VerdictDesign: the Gaussian per truth class of E20 and the confusion
    matrix), which the ground station's sequential test reads from the calibration file."""
    import dataclasses
    import os
    import tempfile

    from hums_mmae.core.decisions import single_run_decision
    from hums_mmae.core.sequential import VerdictDesign, run_evidence
    n = int(z.shape[0])
    if int(folds) < 2:
        raise CalibrationError(f'--folds {folds}: at least 2 (0: no healthy statistics)')
    k = min(int(folds), n // 2)   # at least 2 runs a fold: a class's Gaussian needs 2 runs
    if k < 2:   # none written: hums fly then refuses to design from the defaults (said there)
        return cal
    labels = fold_labels(n, k, seed)
    names = list(setup.names)
    N = setup.samples_per_rev
    evidence = {name: np.full((n, len(names)), np.nan) for name in names}
    identified = {name: np.zeros(n, dtype=int) for name in names}
    tmp_dir = Path(out).parent if out is not None else None
    innovation_rule = None
    if setup.decision == 'innovation_tsa':   # E37, learnt on every run by calibrate_runs
        innovation_rule = setup.evidence_decision(cal)
    for f in range(k):
        test, train = np.flatnonzero(labels == f), np.flatnonzero(labels != f)
        cal_f = calibrate_runs(setup, z[train], provenance, harmonics, min(min_runs, len(train)),
                               fit_noise, None if u is None else u[train],
                               None if u_history is None else u_history[train],
                               learn_evidence=False)   # E31: from the held-out runs below
        fd, tmp = tempfile.mkstemp(prefix='.hums-fold-', suffix='.json', dir=tmp_dir)
        os.close(fd)
        try:
            cal_f.save(tmp)
            bank = dataclasses.replace(setup, calibration_path=tmp).bank()
        finally:
            Path(tmp).unlink(missing_ok=True)
        y0 = np.stack([m.y0 for m in bank.models])       # (J, N, m): y*_j,cal per phase
        phase = np.arange(z.shape[1]) % N
        for j, name in enumerate(names):
            zj = z[test] + (y0[j] - y0[0])[phase][None]   # NaN (missing) stays missing
            hist = bank.run(zj, phase0=0, store_residuals=innovation_rule is not None,
                            u=None if u is None else u[test],
                            u_history=None if u_history is None else u_history[test])
            ok = (hist.rejected == 0) & ~hist.missing.all(axis=-1)
            _, lr, _ = run_evidence(hist.log_lik, ok)
            evidence[name][test] = lr
            if innovation_rule is not None:   # E37: as the node decides the run (every channel)
                identified[name][test] = innovation_rule.decide(
                    hist.log_lik, hist.norm_residual[:, :, 0, :], hist.phase,
                    ok & ~hist.missing.any(axis=-1))
            else:
                identified[name][test] = single_run_decision(hist.prob, N, 0,
                                                             revs_per_run).identified
    source = (f'hums calibrate BAGS: {k}-fold cross-validation on {n} recorded healthy runs '
              '(each scored by a baseline learnt without its fold); fault classes: the held-out '
              'runs plus each hypothesis\'s calibrated model change')
    if setup.decision == 'evidence':   # E31 from the held-out healthy runs' evidence
        from hums_mmae.core.decisions import EvidenceDecision
        learnt = EvidenceDecision.from_ratios(evidence[names[0]], setup.design_p_fa, 0)
        for name in names:
            identified[name] = learnt.decide_sums(evidence[name])
        cal = dataclasses.replace(cal, evidence_decision={
            **learnt.to_dict(), 'learnt_on': f'{n} healthy runs held out of {k}-fold '
                                             'cross-validated calibrations'})
        source += f'; decisions: E31 at design p_FA {setup.design_p_fa:g}'
    elif innovation_rule is not None:
        source += (f'; decisions: E37 at design p_FA {innovation_rule.design_p_fa:g} (learnt on '
                   'every run, its threshold their leave-one-out projections)')
        spread = innovation_rule.realized_p_fa_interval()
        if spread is not None:   # E48: what K calibration runs leave of that design
            source += (f'; with K = {innovation_rule.calibration_runs} this aircraft\'s p_FA '
                       f'lies in {spread[0]:.3f}-{spread[1]:.3f} (90 %, E48)')
    design = VerdictDesign.learn(names, evidence, identified, revs_per_run, source,
                                 samples_per_rev=N)
    cells = {}
    for j, name in enumerate(names):
        ident = identified[name]
        cell = {'names': names, 'true_index': j, 'n_runs': n, 'revs_per_run': int(revs_per_run),
                'identified_counts': np.bincount(ident, minlength=len(names)).tolist(),
                'p_i': float(np.mean(ident == j))}
        cell['p_fa' if j == 0 else 'p_d'] = float(np.mean(ident != 0))
        cells['none' if j == 0 else name] = cell
    mc = {'description': source, 'method': 'cross_validated_recorded_runs', 'folds': k,
          'cells': cells, 'revs_per_run': int(revs_per_run),
          'verdict_design': design.to_dict()}
    return dataclasses.replace(cal, monte_carlo=mc)
