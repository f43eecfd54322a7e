"""`hums study onset` (issue 32 item 4, docs/method.md 4.4 and 8 case 11): how soon the bank
notices a fault that starts during a flight, and what that costs in false alarms per flight
hour, for settings of the transition model (E27) and for the CUSUM (E28, E29).

Per truth (ideal; realistic of a fresh aircraft) and sensor set, the case-3 bank (on the
realistic truth calibrated on 30 healthy runs of the aircraft, once as today's bank and once as
the disturbance-aware bank the project ships, on the same flights: ``cell_setup``) runs
continuously (no reset between revolutions) with each setting:

- onset runs: per fault, runs of ``onset_revs`` revolutions whose fault (the bank's own
  change) starts at the start of revolution ``onset_rev`` (hums_truth rigid/onset.py), as a
  step or a ramp of ``ramp_revs`` revolutions (``onset_shape``; E40 its CUSUM's expected
  delay, ``expected_cusum_delay``). The bank's detection delay is n - onset_rev + 1 for the first revolution
  n >= onset_rev whose decision (E10, E11) names a fault (1: the onset revolution's own
  decision); the identification delay the same for the true fault. A run that is not
  detected within the run is censored (its delay > the revolutions left; a percentile that
  lands on one is reported as None, "not reached"). A decision naming a fault before the onset
  is counted apart (early alarms).
- long healthy flights: ``healthy_runs`` runs of ``healthy_revs`` revolutions. A false alarm
  is a revolution whose decision names a fault after one that did not (an episode); per flight
  hour at the design rotor speed. The first ``skip_revs`` revolutions of every run (the filters'
  start from x = 0) are left out of both, and a flight's false alarms are counted from its
  first revolution after them without an alarm (alarm_episodes: a wrong belief left by the
  start is not a false alarm of the flight).
- the CUSUM of E28 on the revolutions' log-likelihood ratios (the bank's E8 sums: the same
  for every setting): its per-fault drift (E28's delta_j, ``cusum_drift``: max(0, mean + k sd) of the
  healthy increments) and its threshold designed for ``design_rate`` false alarms per flight
  hour (core/onset.design_threshold: Brook-Evans on a Gaussian fit of the drifted healthy
  increments) on half the healthy runs (even indices); its false alarms counted on the other
  half (restarted
  after each alarm), and the design's extrapolation checked there: at lower thresholds, where
  alarms occur within the simulated hours, the predicted count against the counted one.
- beside them (docs/method.md 4.4, E41), on the same runs and flights: the classical HUMS
  detector one revolution at a time (core/classical_onset.py; 5.1's harmonics 0-2 of each
  revolution, fitted on the revolutions of the bank's own calibration runs,
  ``classical_onset_detector``), its CUSUM on the revolutions' Gaussian log-likelihood ratios
  with the bank's CUSUM's drift and threshold design (``design_cusum``, ``cusum_onset_row``),
  and E41's separability bound per fault, the optimal CUSUM's delay with the known shift on
  independent revolutions at the design rate, with the healthy ratios' and features' lag-1
  autocorrelation beside it.

Every run-to-run draw is seeded: the onset cells by SeedSequence([seed, truth, fault]), the
healthy flights by SeedSequence([seed, truth, 99]); the realistic truth's draws are the
aircraft's own (hums_truth fidelity.aircraft_run_seed).
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from hums_mmae.core import onset as onset_core
from hums_mmae.core.classical_onset import (
    ClassicalOnsetDetector,
    arl_threshold,
    lag1_autocorrelation,
    onset_delay_bound,
    revolution_features,
    revolution_rotor_speeds,
)
from hums_mmae.core.decisions import fitness_per_revolution
from hums_mmae.core.onset import expected_cusum_delay, ramp_fractions  # noqa: F401  (E40)
from hums_mmae.core.switching import Switching
from hums_truth.acquisition import DEFAULT_RUN_REVS

FAULTS = ('pitch_link', 'lag_damper', 'pitch_bearing', 'moisture')
SENSORS = ('tip', 'hub')
TRUTHS = ('ideal', 'realistic')
AIRCRAFT = 93          # fresh: no other case, test or doc flies it (case 11's first: 91)
SEED = 9300
# name -> (p_min of E9, the transition model of E27): today's floor alone, and two Markov
# priors whose per-revolution onset probability sets the switch's threshold (about log 1/pi
# nats of evidence, 4.6 and 11.5), the per-sample floor lowered out of their way
SETTINGS = {
    'floor': (5e-4, None),
    'markov_1e-2': (1e-9, Switching(1e-2)),
    'markov_1e-5': (1e-9, Switching(1e-5)),
}
BATCH = 8
BOOTSTRAP = 400
# The bank's false alarms at its own settings are too rare to count in the flights a study can
# fly; the scan flies the same healthy flights through banks whose threshold is lower, the
# floor's family (p_min, no transition) and the transition model's (pi per revolution, p_min
# 1e-9), counts their false alarms, fits log(rate) linear in the effective threshold (the
# CUSUM-like exponential tail, core/onset.py) on the points with counts, checks the fit on the
# held-out point nearest to the settings, and extrapolates to the settings.
SCAN = {'floor': (0.15, 0.1, 0.05, 0.02, 0.01, 0.005),
        'markov': (0.15, 0.1, 0.05, 0.02, 0.01, 0.003)}
SCAN_MIN_COUNT = 3
SCAN_TAIL = 3
# the realistic truth's banks (cell_setup): today's calibrated bank and the disturbance-aware one
REALISTIC_BANKS = ('calibrated', 'disturbance_aware')
DRIFT_SD_FRACTION = 0.5   # the drift's k (E28): the drifted healthy increments' mean at most -k sd
# the onset's shape (hums_truth rigid/onset.py): a step, or a ramp of ramp_revs one-revolution
# steps c (i + 1) / M from the onset revolution on (the delay is counted from the ramp's start)
ONSET_SHAPES = ('step', 'ramp')
# the realistic bank's baselines: one for every flight state (the calibration's single regime),
# or one per regime of the measured flight state (docs/method.md 4.1, core/regimes.py)
REGIME_MODES = ('none', 'flight_state')
# the grouping's airspeed gap (core/regimes.py group_flight_states): 4.1's default links runs
# whose measured airspeeds are within 3 kt, which merges the realistic aircraft's flight
# conditions (3 flights, +-3 % airspeed: 1.4-3 kt apart measured) into one regime
REGIME_AIRSPEED_GAP_KT = 3.0
MIN_REGIME_RUNS = 2          # healthy runs a regime's baseline is learnt from, at least
CALIBRATION_REVS = DEFAULT_RUN_REVS   # the calibration's run length by default (the paper's)


@dataclasses.dataclass(frozen=True)
class OnsetStudy:
    sensors: tuple = SENSORS
    faults: tuple = FAULTS
    truths: tuple = TRUTHS
    settings: tuple = tuple(SETTINGS)
    aircraft: int = AIRCRAFT
    seed: int = SEED
    onset_runs: int = 24
    onset_revs: int = 12
    onset_rev: int = 4
    healthy_runs: int = 16
    healthy_revs: int = 100
    skip_revs: int = 2
    design_rate: float = 0.1      # CUSUM design false alarms per flight hour (1 per 10 h)
    calibration_runs: int = 30    # the realistic truth's bank: its calibration's healthy runs
    realistic_banks: tuple = REALISTIC_BANKS   # the realistic truth flown with each
    drift_sd_fraction: float = DRIFT_SD_FRACTION   # the drift's k (E28, cusum_drift)
    onset_shape: str = 'step'     # ONSET_SHAPES
    ramp_revs: int = 4            # a ramp's one-revolution steps M
    # the realistic bank against causes (1)-(2) of case 11: its filters' warm start (E30, the
    # disturbance-aware bank only: it takes the rotor speed as a known input), the length of
    # its calibration's healthy runs, and its baselines per flight regime (REGIME_MODES)
    warm_start_revs: int = 0
    calibration_revs: int = CALIBRATION_REVS
    regimes: str = 'none'
    regime_airspeed_gap_kt: float = REGIME_AIRSPEED_GAP_KT   # the grouping's airspeed gap

    def __post_init__(self):
        if not 0 <= self.skip_revs < self.onset_rev < self.onset_revs:
            raise ValueError('need 0 <= skip_revs < onset_rev < onset_revs')
        if self.healthy_runs < 2 or self.healthy_revs <= self.skip_revs:
            raise ValueError('need >= 2 healthy runs longer than skip_revs')
        bad = [s for s in self.settings if s not in SETTINGS]
        if bad:
            raise ValueError(f'unknown settings {bad}: {list(SETTINGS)}')
        bad = [b for b in self.realistic_banks if b not in REALISTIC_BANKS]
        if bad or not self.realistic_banks:
            raise ValueError(f'realistic banks {list(self.realistic_banks)}: from '
                             f'{", ".join(REALISTIC_BANKS)}')
        if not (math.isfinite(self.drift_sd_fraction) and self.drift_sd_fraction >= 0):
            raise ValueError(f'drift_sd_fraction = {self.drift_sd_fraction!r}: finite, >= 0')
        if self.onset_shape not in ONSET_SHAPES:
            raise ValueError(f'onset_shape {self.onset_shape!r}: one of {", ".join(ONSET_SHAPES)}')
        if not _whole(self.ramp_revs, 1):
            raise ValueError(f'ramp_revs = {self.ramp_revs!r}: a whole number of revolutions >= 1')
        if not _whole(self.warm_start_revs, 0):
            raise ValueError(f'warm_start_revs = {self.warm_start_revs!r}: a whole number >= 0')
        if self.warm_start_revs and 'realistic' in self.truths \
                and 'calibrated' in self.realistic_banks:
            raise ValueError('warm_start_revs (E30) needs the rotor speed as a known input: the '
                             'disturbance_aware bank only (realistic_banks disturbance_aware)')
        from hums_truth.acquisition import check_run_revs
        check_run_revs(self.calibration_revs, 'calibration_revs')
        if self.regimes not in REGIME_MODES:
            raise ValueError(f'regimes {self.regimes!r}: one of {", ".join(REGIME_MODES)}')
        if not (isinstance(self.regime_airspeed_gap_kt, (int, float))
                and math.isfinite(self.regime_airspeed_gap_kt) and self.regime_airspeed_gap_kt > 0):
            raise ValueError(f'regime_airspeed_gap_kt = {self.regime_airspeed_gap_kt!r}: a finite '
                             'airspeed gap > 0 kt')

    def onset(self, rev_s: float):
        """The truth's FaultOnset at the start of revolution onset_rev (rev_s the revolution's
        period): a step, or a ramp of ramp_revs revolutions."""
        from hums_truth.rigid.onset import FaultOnset
        ramp_s = self.ramp_revs * rev_s if self.onset_shape == 'ramp' else 0.0
        return FaultOnset(self.onset_rev * rev_s, ramp_s)


def _whole(value, low: int) -> bool:
    return not isinstance(value, (bool, float)) and hasattr(value, '__index__') \
        and int(value) >= low


def cell_setup(sensors: str, truth: str, aircraft: int, calibration_runs: int,
               bank: str = 'calibrated', warm_start_revs: int = 0,
               calibration_revs: int = CALIBRATION_REVS, regimes: str = 'none',
               regime_airspeed_gap_kt: float = REGIME_AIRSPEED_GAP_KT):
    """The case-3 bank; on a realistic truth calibrated on calibration_runs healthy runs of the
    aircraft by case 10's calibration path (study/cells.cell_calibration): `bank` 'calibrated'
    is case 10's second column (today's bank: no known inputs, no gust states),
    'disturbance_aware' its third (study/bank_variants.disturbance_aware_setup: the tacho's
    rotor speed a known input, E16; the gust's shaping states, E18), the bank the project
    ships. warm_start_revs: its filters start from their response to the rotor speed of that
    many revolutions before the run (E30; the calibration learns with the same start);
    calibration_revs: the calibration runs' length; regimes 'flight_state': a baseline per
    regime of the runs' measured flight state (regime_calibration, runs linked within
    regime_airspeed_gap_kt)."""
    from hums_mmae.study.cells import CellSpec, cell_calibration
    if truth == 'ideal':
        return CellSpec(sensors=sensors, severities='case3', level=None).bank_setup()
    if bank not in REALISTIC_BANKS:
        raise ValueError(f'bank {bank!r}: one of {", ".join(REALISTIC_BANKS)}')
    spec = CellSpec(sensors=sensors, severities='case3', level=None, truth_model=truth,
                    aircraft=aircraft, calibration_runs=calibration_runs,
                    bank='standard' if bank == 'calibrated' else bank, revs=calibration_revs)
    setup = spec.bank_setup()
    if warm_start_revs:     # a field of the set-up: its calibration has its own cache key
        setup = dataclasses.replace(setup, warm_start_revs=int(warm_start_revs))
    path = regime_calibration(spec, setup, regime_airspeed_gap_kt) \
        if regimes == 'flight_state' else cell_calibration(spec, setup)
    return dataclasses.replace(setup, calibration_path=str(path))


def regime_calibration(spec, setup, airspeed_gap_kt: float = REGIME_AIRSPEED_GAP_KT) -> Path:
    """cell_calibration with a baseline per flight regime (docs/method.md 4.1): the same healthy
    runs (case 9's seed stream, the cell's run length) grouped by their *measured* flight state
    (core/regimes.py group_flight_states and regimes_from_groups: runs linked within
    airspeed_gap_kt and 4.1's default weight gap, each bin widened by half a gap; the
    truth's flight index is never read), each group calibrated alone with its runs' known
    inputs and pre-run histories (E16, E30), by the code of `hums calibrate --simulate --regimes
    flight_state` (tools/calibrate.calibrate_record_by_flight_state). Cached under
    <cache>/calibrations; a group of fewer than MIN_REGIME_RUNS runs is a CalibrationError
    naming it (fly more calibration runs)."""
    import hashlib

    from hums_mmae.core import regimes as R
    from hums_mmae.core.calibration import DEFAULT_HARMONICS
    from hums_mmae.study import cells
    from hums_mmae.study.calibrated import CALIBRATION_SEED
    from hums_mmae.tools.calibrate import calibrate_record_by_flight_state
    from hums_truth.cache import cache_dir
    from hums_truth.fidelity import truth_spec
    from hums_truth.rigid.truth import simulate_truth
    gaps = {'airspeed_gap_kt': float(airspeed_gap_kt),
            'weight_gap_fraction': R.DEFAULT_WEIGHT_GAP_FRACTION}
    parts = [cells.STUDY_VERSION, cells._source_hash(), cells.setup_key(setup), spec.truth_model,
             spec.aircraft, spec.calibration_runs, spec.revs, cells.calibration_rule_key(),
             cells.fidelity_key(), 'regimes', gaps]
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:20]
    folder = cache_dir() / 'calibrations'
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'onset-regimes-{key}.json'
    with cells._file_lock(path):
        if path.exists():
            return path
        fidelity = truth_spec(spec.truth_model, setup.params_path)
        seed = CALIBRATION_SEED + spec.aircraft
        rec = simulate_truth(setup.params(), None, setup.sensors, n_runs=spec.calibration_runs,
                             n_revs=spec.revs, samples_per_rev=setup.samples_per_rev, seed=seed,
                             fidelity=fidelity, aircraft=spec.aircraft)
        provenance = {'source': 'simulated', 'truth_fidelity': fidelity.label,
                      'fidelity': fidelity.as_dict(), 'aircraft': int(spec.aircraft),
                      'seed': int(seed), 'runs': int(spec.calibration_runs),
                      'revs_per_run': int(spec.revs)}
        cal_set = calibrate_record_by_flight_state(setup, rec, provenance, DEFAULT_HARMONICS,
                                                   MIN_REGIME_RUNS, gaps)
        tmp = path.with_suffix('.tmp')
        cal_set.save(tmp)
        tmp.replace(path)
    return path


def cusum_drift(increments: np.ndarray, sd_fraction: float) -> np.ndarray:
    """(faults,) the drift delta_j of E28 designed from healthy increments (runs, revs, faults)
    (docs/method.md 4.4, the drift of E28): delta_j = max(0, m_j + k s_j), m_j and s_j their
    mean and standard deviation, k = sd_fraction. Page's CUSUM needs the healthy mean of
    lambda_j - delta_j below 0; the drift puts it at -k s_j at most, and is 0 where the healthy
    mean is already that far below 0 (the plain likelihood-ratio CUSUM, the ideal truth's
    strong faults)."""
    flat = np.asarray(increments, float).reshape(-1, np.shape(increments)[-1])
    means, sds = flat.mean(axis=0), flat.std(axis=0, ddof=1)
    return np.maximum(0.0, means + float(sd_fraction) * sds)


def _cell_seed(seed: int, *parts) -> int:
    return int(np.random.SeedSequence([int(seed), *[int(p) for p in parts]]).generate_state(1)[0])


def alarm_episodes(alarm: np.ndarray, skip: int = 0) -> np.ndarray:
    """(runs,) false-alarm episodes of alarm (runs, revs) bool: the rising edges at revolutions
    n >= skip after the run's first revolution >= skip without an alarm (an alarm at
    revolution 0 is one when skip is 0). A wrong belief the filters' start left (an alarm still
    on at `skip`) is not a false alarm of the flight, nor its flicker on and off before the bank
    has once decided for the baseline: with p_min 1e-9 a weakly separated fault needs tens of
    revolutions to lose what it gained in the start."""
    prev = np.concatenate([np.zeros((alarm.shape[0], 1), bool), alarm[:, :-1]], axis=1)
    edges = (alarm & ~prev)[:, skip:]
    if skip == 0:
        return edges.sum(axis=1)
    quiet = ~alarm[:, skip:]
    first_quiet = np.where(quiet.any(axis=1), np.argmax(quiet, axis=1), quiet.shape[1])
    after = np.arange(edges.shape[1])[None, :] > first_quiet[:, None]
    return (edges & after).sum(axis=1)


def cusum_alarms(increments: np.ndarray, threshold: float) -> int:
    """Alarms of E28 over increments (runs, revs, faults), the statistics restarted at 0 after
    each alarm (a false alarm is acknowledged and the monitor goes on)."""
    g = np.zeros(increments.shape[::2])
    count = 0
    for n in range(increments.shape[1]):
        g = np.maximum(0.0, g + increments[:, n])
        hit = (g >= threshold).any(axis=1)
        count += int(hit.sum())
        g[hit] = 0.0
    return count


def delay_stats(delays: np.ndarray, left: int, rng) -> dict:
    """Median and 95th percentile of delays (inf = censored: not within the `left` revolutions
    after the onset), each with its bootstrap standard error; a percentile on a censored run is
    None."""
    d = np.asarray(delays, float)
    n = d.size

    def pct(x, q):
        v = np.quantile(x, q, method='inverted_cdf')
        return float(v) if np.isfinite(v) else None

    out = {'runs': int(n), 'detected': float(np.isfinite(d).mean()), 'left_revs': int(left)}
    for name, q in (('median', 0.5), ('p95', 0.95)):
        out[name] = pct(d, q)
        boot = np.quantile(d[rng.integers(0, n, (BOOTSTRAP, n))], q, axis=1,
                           method='inverted_cdf')
        finite = boot[np.isfinite(boot)]
        out[f'{name}_se'] = float(finite.std()) if finite.size == BOOTSTRAP else None
    out['mean_finite'] = float(d[np.isfinite(d)].mean()) if np.isfinite(d).any() else None
    return out


def _first_at_or_after(flags: np.ndarray, start: int) -> np.ndarray:
    """(runs,) first revolution >= start where flags (runs, revs) holds, else inf."""
    sub = flags[:, start:]
    return np.where(sub.any(axis=1), start + np.argmax(sub, axis=1), np.inf)


def _banks(setup, settings, scan=False):
    from hums_mmae.core.bank import FilterBank
    models = setup.models()
    banks = {s: FilterBank(models, p_min=SETTINGS[s][0], switching=SETTINGS[s][1])
             for s in settings}
    if scan:
        for p in SCAN['floor']:
            banks[('floor', p)] = FilterBank(models, p_min=p)
        for p in SCAN['markov']:
            banks[('markov', p)] = FilterBank(models, p_min=1e-9, switching=Switching(p))
    return banks


def scan_threshold(family: str, p: float, n_hypotheses: int) -> float:
    """effective_threshold of a scan bank: log((1 - (J - 1) p) / p)."""
    return float(math.log((1.0 - (n_hypotheses - 1) * p) / p))


def scan_fit(points: list, targets: dict) -> dict:
    """points [(h, count, hours)]; the tail of log(rate) against h, fitted locally: the scan
    point of largest h with >= SCAN_MIN_COUNT false alarms is held out, log(count / hours) =
    a - b h is fitted (Poisson maximum likelihood) on the SCAN_TAIL usable points below it
    and checked on it (its predicted count against its counted one); the rates at the target
    thresholds come from the same fit on the SCAN_TAIL largest usable points, the held-out one
    included. Where log(rate) is concave in h (a tail that falls faster than exponentially,
    as a Gaussian's), the extrapolation over-predicts: it is conservative."""
    from scipy import optimize
    usable = sorted([p for p in points if p[1] >= SCAN_MIN_COUNT], key=lambda p: p[0])
    out = {'points': [{'threshold': h, 'false_alarms': c, 'hours': t} for h, c, t in points],
           'tail_points': SCAN_TAIL}
    if len(usable) < 3:
        out['error'] = f'{len(usable)} scan points with >= {SCAN_MIN_COUNT} false alarms: no fit'
        return out

    def nll(ab, pts):
        a, b = ab
        return sum(t * math.exp(a - b * h) - c * (a - b * h) for h, c, t in pts)

    def fit(pts):
        h0, c0, t0 = pts[-1]
        res = optimize.minimize(nll, [math.log(c0 / t0) + h0, 1.0], args=(pts,),
                                method='Nelder-Mead',
                                options={'xatol': 1e-8, 'fatol': 1e-10, 'maxiter': 4000})
        return res.x
    held = usable[-1]
    a, b = fit(usable[:-1][-SCAN_TAIL:])
    h, c, t = held
    out['check'] = {'threshold': h, 'counted': c, 'predicted': float(t * math.exp(a - b * h)),
                    'slope': float(b)}
    a, b = fit(usable[-SCAN_TAIL:])
    out.update(intercept=float(a), slope=float(b), rates_per_hour={
        k: float(math.exp(a - b * v)) for k, v in targets.items()})
    return out


def refit_scans(result) -> dict:
    """scan_fit again on a result's saved scan points (the settings' extrapolated rates)."""
    for tr in result['truths'].values():
        for cell in tr['sensors'].values():
            n_hyp = len(cell['cusum']['increment_mean']) + 1
            for fam, sc in cell.get('scan', {}).items():
                targets = {k: effective_threshold(k, n_hyp) for k in cell['healthy']
                           if (fam == 'floor') == (SETTINGS[k][1] is None)}
                pts = [(p['threshold'], p['false_alarms'], p['hours']) for p in sc['points']]
                cell['scan'][fam] = scan_fit(pts, targets)
                for k in targets:
                    cell['healthy'][k]['scan_per_hour'] = \
                        cell['scan'][fam].get('rates_per_hour', {}).get(k)
    return result


def _regime_setups(setup, params) -> list:
    """[(Regime or None, set-up)]: a set-up per flight regime of the bank's calibration
    (docs/method.md 4.1), or [(None, setup)] for one baseline for every flight state."""
    from hums_mmae.study.regime_cell import needs_regimes
    cal_set = setup.calibration_set(params)
    if not needs_regimes(cal_set):
        return [(None, setup)]
    return [(r, dataclasses.replace(setup, regime=r.name)) for r in cal_set.regimes]


def calibration_summary(setup, params) -> list:
    """Per regime of the bank's calibration (one for a single baseline), what it learnt to
    whiten the model error (case 11's cause 1): the noise scales (Q, R: times the set-up's
    base), the gust's intensity and scale (E18; at_search_edge when it is at its search's
    bound) and the runs it learnt from."""
    out = []
    for cal in setup.calibration_set(params).calibrations:
        gust = cal.gust or {}
        pv = cal.provenance or {}
        out.append({'regime': None if cal.regime is None else cal.regime.name,
                    'process_noise_scale': float(cal.process_noise_scale),
                    'measurement_noise_scale': float(cal.measurement_noise_scale),
                    'gust_sigma_w_m_s': gust.get('sigma_w_m_s'),
                    'gust_length_m': gust.get('length_m'),
                    'gust_at_search_edge': gust.get('at_search_edge'),
                    'runs': pv.get('runs'), 'revs_per_run': pv.get('revs_per_run'),
                    'regime_runs': None if pv.get('regime_runs') is None
                    else len(pv['regime_runs'])})
    return out


def regime_of_runs(regimes, airspeed_kt, gross_weight_kg) -> np.ndarray:
    """(runs,) the index of the regime each run's measured flight state falls in, -1 in none
    (core/regimes.select_regimes); all 0 for regimes [None] (one baseline for every state)."""
    if regimes[0] is None:
        return np.zeros(len(airspeed_kt), dtype=int)
    from hums_mmae.core.regimes import select_regimes
    return np.array([-1 if sel.index is None else sel.index
                     for sel in select_regimes(regimes, airspeed_kt, gross_weight_kg)], dtype=int)


def _run_banks(regime_banks, setup, rec, params):
    """regime_banks [(Regime or None, {setting: bank})]. Per setting (runs, revs) identified
    index per revolution, and the revolutions' summed log-likelihoods (runs, revs, J) (the
    first bank's: E8 does not depend on the setting), of the runs that have a baseline; and the
    (runs,) mask of the runs kept. A run is filtered by its measured flight state's regime's
    banks (regime_of_runs); one in no regime is left out (4.1: not decided), never decided
    against another condition's baseline. The filters start from the warm start (E30) when the
    set-up has one."""
    u = None if setup.known_inputs == 'none' else setup.inputs_from_record(rec, params)
    u_history = setup.history_from_record(rec, params)     # None without the warm start
    n_runs, n_samples = rec.z.shape[:2]
    n = setup.samples_per_rev
    which = regime_of_runs([r for r, _ in regime_banks], rec.airspeed_kt, rec.gross_weight_kg)
    ident = {k: np.full((n_runs, n_samples // n), -1) for k in regime_banks[0][1]}
    rev_ll = np.full((n_runs, n_samples // n, len(setup.names)), np.nan)
    for r, (_, banks) in enumerate(regime_banks):
        runs = np.flatnonzero(which == r)
        if runs.size == 0:
            continue
        first = True
        for name, bank in banks.items():
            hist = bank.run(rec.z[runs], u=None if u is None else u[runs],
                            u_history=None if u_history is None else u_history[runs],
                            store_residuals=False)
            ident[name][runs] = np.argmax(fitness_per_revolution(hist.prob, n), axis=-1)
            if first:
                rev_ll[runs] = onset_core.revolution_log_likelihoods(hist.log_lik, n)
                first = False
    keep = which >= 0
    return {k: v[keep] for k, v in ident.items()}, rev_ll[keep], keep


def classical_onset_detector(setup, params, fidelity, aircraft: int,
                             study: OnsetStudy) -> ClassicalOnsetDetector:
    """The classical detector of a cell, one revolution at a time (core/classical_onset.py,
    docs/method.md 5.1 and 4.4): the filters' own signatures at the bank's level
    (study/classical.model_signatures, as case 10's classical cells), mu and C learnt from the
    revolutions of the healthy runs the bank's calibration learns from (cell_setup: case 9's
    seed stream CALIBRATION_SEED + aircraft, calibration_runs runs of calibration_revs
    revolutions, every revolution one observation; on the ideal truth the same stream of the
    ideal truth), each revolution's tacho-measured rotor speed regressed out."""
    from hums_mmae.study.calibrated import CALIBRATION_SEED
    from hums_mmae.study.classical import model_signatures
    from hums_truth.rigid.truth import simulate_truth
    n = setup.samples_per_rev
    rec = simulate_truth(params, None, setup.sensors, n_runs=study.calibration_runs,
                         n_revs=study.calibration_revs, samples_per_rev=n,
                         seed=CALIBRATION_SEED + int(aircraft), fidelity=fidelity,
                         aircraft=aircraft)
    detector = ClassicalOnsetDetector(model_signatures(setup.models()), n,
                                      channels=setup.sensors.channels,
                                      baseline_name=setup.names[0])
    return detector.fit(rec.z, revolution_rotor_speeds(rec.sample_times(), n))


def design_cusum(inc, study: OnsetStudy, rph: float, hours_per_rev: float, faults,
                 airspeed_kt) -> dict:
    """E28 on healthy increments inc (runs, revs, faults), the bank's or the classical
    detector's: the per-fault drift (cusum_drift) and the threshold for study.design_rate
    (core/onset.design_threshold on the Gaussian fit of the drifted increments) from the design
    half (even flights), the false alarms of the drifted statistic counted on the check half
    (odd flights, restarted after each alarm) and the design's extrapolation checked there."""
    design, check = inc[0::2], inc[1::2]
    flat = design.reshape(-1, inc.shape[-1])
    means, sds = flat.mean(axis=0), flat.std(axis=0, ddof=1)
    drift = cusum_drift(design, study.drift_sd_fraction)
    check = check - drift
    try:
        h = onset_core.design_threshold(means - drift, sds, study.design_rate,
                                        revs_per_hour=rph)
    except Exception as exc:   # noqa: BLE001  (reported, not hidden)
        h, design_error = None, str(exc)
    else:
        design_error = None
    faults = list(faults)
    check_hours = check.shape[0] * check.shape[1] * hours_per_rev
    cusum = {'threshold': h, 'design_error': design_error, 'design_rate_per_hour':
             study.design_rate, 'increment_mean': dict(zip(faults, means.tolist())),
             'increment_sd': dict(zip(faults, sds.tolist())),
             'drift_sd_fraction': study.drift_sd_fraction,
             'drift': dict(zip(faults, drift.tolist())),
             'lag1_autocorrelation': dict(zip(faults, _lag1(design).tolist())),
             'check_hours': check_hours,
             # cause (2) of case 11: a flight's mean increment against its airspeed
             'flight_means': flight_mean_stats(inc, airspeed_kt, faults)}
    if h is not None:
        count = cusum_alarms(check, h)
        cusum.update(false_alarms=count, per_hour=count / check_hours,
                     per_hour_upper95=(3.0 if count == 0 else _poisson_upper(count))
                     / check_hours)
        cusum['extrapolation_check'] = _extrapolation_check(check, means - drift, sds,
                                                            check_hours, rph)
    return cusum


def cusum_onset_row(rev_ll, cusum: dict, study: OnsetStudy, j_true: int, rng) -> dict:
    """E28 at a designed cusum (design_cusum) on onset runs' per-revolution log-likelihoods
    rev_ll (runs, revs, J; index 0 healthy) from revolution skip_revs on: the delay n - onset_rev
    + 1 of the first alarm n >= onset_rev (censored without one), the runs alarmed before the
    onset, the fraction of the alarms after it naming the true fault j_true (the first alarming
    fault) and E29's onset error."""
    left = study.onset_revs - study.onset_rev
    drift = np.array(list(cusum['drift'].values()))
    shifted = rev_ll[:, study.skip_revs:].copy()
    shifted[:, :, 1:] -= drift        # E28's per-fault drift, then delta 0
    path = onset_core.cusum_path(shifted, 0, cusum['threshold'])
    alarm = np.where(path.alarm_revolution >= 0, path.alarm_revolution + study.skip_revs, -1)
    onset_rev = np.where(path.onset_revolution >= 0,
                         path.onset_revolution + study.skip_revs, -1)
    valid = alarm >= study.onset_rev
    delay = np.where(valid, alarm - study.onset_rev + 1, np.inf)
    hyp = np.where(path.hypothesis >= 0, path.hypothesis + 1, -1)
    return {'detection': delay_stats(delay, left, rng),
            'early_alarm_runs': float(((alarm >= 0) & ~valid).mean()),
            'identified_true': float(np.mean(hyp[valid] == j_true)) if valid.any() else None,
            'onset_error_revs': _counts(onset_rev[valid] - study.onset_rev)}


def truth_study(study: OnsetStudy, truth: str, log=print, bank: str = 'calibrated') -> dict:
    """Every sensor set and fault of one truth (module docstring); a realistic truth with the
    bank `bank` (cell_setup; the flights are the same for every bank)."""
    from hums_truth.fidelity import truth_spec
    from hums_truth.flights import FlightCache
    from hums_truth.rigid.faults import CASE3_SEVERITY, Fault
    from hums_truth.rigid.truth import simulate_truth

    t_start = time.perf_counter()
    aircraft = study.aircraft if truth != 'ideal' else 0
    setups = {}
    realistic = {} if truth == 'ideal' else {
        'warm_start_revs': study.warm_start_revs, 'calibration_revs': study.calibration_revs,
        'regimes': study.regimes, 'regime_airspeed_gap_kt': study.regime_airspeed_gap_kt}
    for s in study.sensors:
        t = time.perf_counter()
        setups[s] = cell_setup(s, truth, aircraft, study.calibration_runs, bank, **realistic)
        log(f'[onset] {truth} {bank} {s}: bank set up in {time.perf_counter() - t:.0f} s')
    first = setups[study.sensors[0]]
    params = first.params()
    fidelity = truth_spec(truth, first.params_path)
    n = first.samples_per_rev
    regime_setups = {s: _regime_setups(setups[s], params) for s in study.sensors}
    banks = {s: [(r, _banks(rs, study.settings)) for r, rs in regime_setups[s]]
             for s in study.sensors}
    scan_banks = {s: [(r, _banks(rs, study.settings, scan=True)) for r, rs in regime_setups[s]]
                  for s in study.sensors}
    names = first.names
    t_i = TRUTHS.index(truth) if truth in TRUTHS else 9
    timing = {'truth': 0.0, 'filters': 0.0, 'classical': 0.0}
    t = time.perf_counter()
    classical = {s: classical_onset_detector(setups[s], params, fidelity, aircraft, study)
                 for s in study.sensors}
    timing['classical'] += time.perf_counter() - t

    def fly(fault, runs, revs, seed, onset=None, bank_sets=banks, features=False):
        """Per sensor set (identified per setting, rev_ll), the flights shared by the sets; per
        sensor set the runs left out for want of their regime's baseline, the kept runs'
        true airspeed (the truth's flight condition, for the diagnosis alone), the classical
        detector's ratios l_j,n of the same kept runs (runs, revs, faults) and, with
        `features`, their per-revolution features (else None)."""
        flights = FlightCache()
        ident = {s: {k: [] for k in bank_sets[s][0][1]} for s in study.sensors}
        rll = {s: [] for s in study.sensors}
        cll = {s: [] for s in study.sensors}
        feats = {s: [] for s in study.sensors}
        flagged = {s: 0 for s in study.sensors}
        airspeed = {s: [] for s in study.sensors}    # the kept runs' true airspeed [kt]
        for r0 in range(0, runs, BATCH):
            size = min(BATCH, runs - r0)
            for s in study.sensors:
                t = time.perf_counter()
                rec = simulate_truth(params, fault, setups[s].sensors, n_runs=size, n_revs=revs,
                                     samples_per_rev=n, seed=seed, first_run=r0,
                                     fidelity=fidelity, aircraft=aircraft, flights=flights,
                                     onset=onset)
                timing['truth'] += time.perf_counter() - t
                t = time.perf_counter()
                got, ll, kept = _run_banks(bank_sets[s], setups[s], rec, params)
                timing['filters'] += time.perf_counter() - t
                for k in got:
                    ident[s][k].append(got[k])
                rll[s].append(ll)
                t = time.perf_counter()
                speeds = revolution_rotor_speeds(rec.sample_times(), n)
                cll[s].append(classical[s].log_likelihood_ratios(rec.z, speeds)[kept])
                if features:
                    feats[s].append(revolution_features(rec.z[kept], n))
                timing['classical'] += time.perf_counter() - t
                flagged[s] += int((~kept).sum())
                airspeed[s].append(np.full(int(kept.sum()), np.nan)
                                   if rec.true_airspeed_kt is None
                                   else np.asarray(rec.true_airspeed_kt, float)[kept])
        return ({s: {k: np.concatenate(v) for k, v in ident[s].items()} for s in study.sensors},
                {s: np.concatenate(v) for s, v in rll.items()}, flagged,
                {s: np.concatenate(v) for s, v in airspeed.items()},
                {s: np.concatenate(v) for s, v in cll.items()},
                {s: np.concatenate(v) if features else None for s, v in feats.items()})

    rev_s = 2 * math.pi / params.rotor_speed
    hours_per_rev = rev_s / 3600.0
    rph = 1.0 / hours_per_rev
    rng = np.random.default_rng(_cell_seed(study.seed, t_i, 7))
    rng_classical = np.random.default_rng(_cell_seed(study.seed, t_i, 8))  # the bank's unchanged
    out = {'truth': truth, 'aircraft': aircraft if truth != 'ideal' else None,
           'bank': 'standard' if truth == 'ideal' else bank, 'sensors': {}}

    # long healthy flights
    h_ident, h_ll, h_flagged, h_airspeed, h_cll, h_feats = fly(
        None, study.healthy_runs, study.healthy_revs, _cell_seed(study.seed, t_i, 99),
        bank_sets=scan_banks, features=True)
    log(f"[onset] {truth}: healthy flights {study.healthy_runs} x {study.healthy_revs} revs "
        f"({time.perf_counter() - t_start:.0f} s)")
    for s in study.sensors:
        if h_ll[s].shape[0] < 2:
            raise ValueError(f'{truth} {bank} {s}: {h_flagged[s]} of {study.healthy_runs} '
                             'healthy flights in no calibrated flight regime: fewer than 2 left')
        skip = study.skip_revs
        revs_used = study.healthy_revs - skip
        hours = h_ll[s].shape[0] * revs_used * hours_per_rev
        healthy = {}
        for k in study.settings:
            alarm = h_ident[s][k][:, skip:] != 0
            episodes = int(alarm_episodes(h_ident[s][k] != 0, skip).sum())
            healthy[k] = {'false_alarms': episodes, 'hours': hours,
                          'per_hour': episodes / hours,
                          'per_hour_upper95': (3.0 if episodes == 0 else
                                               _poisson_upper(episodes)) / hours,
                          'alarmed_revolutions': float(alarm.mean()),
                          'alarmed_by_revolution': alarmed_by_revolution(h_ident[s][k] != 0,
                                                                         skip),
                          # which fault the healthy revolutions' decisions name
                          'named': {f: float(np.mean(h_ident[s][k][:, skip:] == j))
                                    for j, f in enumerate(names) if j}}
        n_hyp = len(names)
        points = {fam: [] for fam in SCAN}
        for key, got in h_ident[s].items():
            if isinstance(key, tuple):
                fam, p = key
                count = int(alarm_episodes(got != 0, skip).sum())
                points[fam].append((scan_threshold(fam, p, n_hyp), count, hours))
        targets = {k: effective_threshold(k, n_hyp) for k in study.settings}
        scan = {fam: scan_fit(points[fam], {k: v for k, v in targets.items()
                                            if (fam == 'floor') == (SETTINGS[k][1] is None)})
                for fam in SCAN}
        for k in study.settings:
            fam = 'floor' if SETTINGS[k][1] is None else 'markov'
            healthy[k]['scan_per_hour'] = scan[fam].get('rates_per_hour', {}).get(k)
        inc = h_ll[s][:, skip:, 1:] - h_ll[s][:, skip:, :1]   # faults - baseline (E28)
        cusum = design_cusum(inc, study, rph, hours_per_rev, names[1:], h_airspeed[s])
        c_inc = h_cll[s][:, skip:]                # the classical detector's l_j,n (E28)
        c_cusum = design_cusum(c_inc, study, rph, hours_per_rev, names[1:], h_airspeed[s])
        d_prime = classical[s].separability()
        feature_lag1 = lag1_autocorrelation(h_feats[s][:, skip:])
        feature_lag1_within = lag1_autocorrelation(h_feats[s][:, skip:], within_runs=True)
        bound = {'rate_per_hour': study.design_rate,
                 'threshold': arl_threshold(study.design_rate, rph),
                 'd_prime': d_prime,
                 'divergence': {f: 0.5 * d ** 2 for f, d in d_prime.items()},
                 'assumption': 'independent revolutions',
                 # the assumption measured on the healthy flights (all of them, after skip)
                 'lag1_autocorrelation': dict(zip(names[1:], _lag1(c_inc).tolist())),
                 # each flight about its own mean: without the flight-constant offsets
                 'lag1_autocorrelation_within_flights': dict(zip(names[1:], lag1_autocorrelation(
                     c_inc, within_runs=True).tolist())),
                 'feature_lag1': {'median': float(np.median(feature_lag1)),
                                  'min': float(feature_lag1.min()),
                                  'max': float(feature_lag1.max()),
                                  'features': int(feature_lag1.size)},
                 'feature_lag1_within_flights': {
                     'median': float(np.median(feature_lag1_within)),
                     'min': float(feature_lag1_within.min()),
                     'max': float(feature_lag1_within.max())}}
        out['sensors'][s] = {'label': setups[s].sensors.label, 'healthy': healthy,
                             'cusum': cusum, 'scan': scan, 'faults': {},
                             'classical': {'detector': classical[s].summary(),
                                           'cusum': c_cusum},
                             'bound': bound,
                             'regimes': [None if r is None else r.to_dict()
                                         for r, _ in regime_setups[s]],
                             'calibration': None if truth == 'ideal'
                             else calibration_summary(setups[s], params),
                             'healthy_runs_without_regime': h_flagged[s],
                             'onset_runs_without_regime': {}}

    # onset runs
    for f_i, fault_name in enumerate(study.faults):
        fault = Fault(fault_name, severity=CASE3_SEVERITY[fault_name])
        onset = study.onset(rev_s)
        o_ident, o_ll, o_flagged, _, o_cll, _ = fly(fault, study.onset_runs, study.onset_revs,
                                                    _cell_seed(study.seed, t_i, f_i), onset)
        left = study.onset_revs - study.onset_rev
        out['onset'] = {**onset.as_dict(), 'shape': study.onset_shape,
                        'onset_rev': study.onset_rev,
                        'ramp_revs': study.ramp_revs if study.onset_shape == 'ramp' else 0}
        for s in study.sensors:
            if o_ll[s].shape[0] == 0:
                raise ValueError(f'{truth} {bank} {s} {fault_name}: every onset run in no '
                                 'calibrated flight regime')
            j_true = names.index(fault_name)
            row = {}
            for k in study.settings:
                ident = o_ident[s][k]
                detect = _first_at_or_after(ident != 0, study.onset_rev) - study.onset_rev + 1
                identify = _first_at_or_after(ident == j_true, study.onset_rev) \
                    - study.onset_rev + 1
                early = alarm_episodes(ident[:, :study.onset_rev] != 0, study.skip_revs) > 0
                row[k] = {'detection': delay_stats(detect, left, rng),
                          'identification': delay_stats(identify, left, rng),
                          'early_alarm_runs': float(early.mean())}
            ramp = study.ramp_revs if study.onset_shape == 'ramp' else 1
            cusum = out['sensors'][s]['cusum']
            if cusum['threshold'] is not None:
                row['cusum'] = cusum_onset_row(o_ll[s], cusum, study, j_true, rng)
                m_j = cusum['increment_mean'][fault_name]
                # the mean path of E40 on the ideal truth, the bank's own model (D = -m_j)
                row['cusum']['expected_delay_e40'] = expected_cusum_delay(
                    -m_j, cusum['drift'][fault_name], cusum['threshold'], ramp, left) \
                    if truth == 'ideal' and m_j < 0 else None
            c_cusum = out['sensors'][s]['classical']['cusum']
            if c_cusum['threshold'] is not None:    # the same runs' classical l_j,n, healthy 0
                c_ll = np.concatenate([np.zeros(o_cll[s].shape[:2] + (1,)), o_cll[s]], axis=2)
                row['classical'] = cusum_onset_row(c_ll, c_cusum, study, j_true, rng_classical)
            d_j = out['sensors'][s]['bound']['d_prime'][fault_name]
            row['bound'] = {                                                         # E41
                'delay': onset_delay_bound(d_j, study.design_rate, rph, ramp, left),
                'delay_uncensored': onset_delay_bound(d_j, study.design_rate, rph, ramp, None),
                'd_prime': d_j}
            out['sensors'][s]['faults'][fault_name] = row
            out['sensors'][s]['onset_runs_without_regime'][fault_name] = o_flagged[s]
            pl = row[study.settings[0]]['detection']
            log(f"[onset] {truth} {out['bank']} {s} {fault_name}: {study.settings[0]} median "
                f"{pl['median']} p95 {pl['p95']} ({time.perf_counter() - t_start:.0f} s)")
    out['timing_s'] = {**timing, 'total': time.perf_counter() - t_start}
    return out


# revolution bands of a healthy flight: the first 5 (the calibration runs' length by default)
# against later ones, where a model error that the calibration never saw grows
ALARM_BANDS = (5, 20, 50)


def alarmed_by_revolution(alarm: np.ndarray, skip: int) -> dict:
    """The fraction of the healthy flights' revolutions in alarm (runs, revs) per band of
    revolutions since the flight's start ('2-4', '5-19', '20-49', '50-149' for skip 2 and 150
    revolutions; bands past the flight's end left out)."""
    n = alarm.shape[1]
    edges = [skip] + [b for b in ALARM_BANDS if skip < b < n] + [n]
    return {f'{a}-{b - 1}': float(alarm[:, a:b].mean()) for a, b in zip(edges[:-1], edges[1:])}


def flight_mean_stats(increments, airspeed_kt, faults) -> dict:
    """Per fault, the healthy flights' mean increments (E28's lambda_j over each flight) against
    the flights' true airspeed (runs,): their correlation (None for a constant airspeed, the
    ideal truth's one condition), their spread between flights and the spread the within-flight
    scatter alone would give (sd / sqrt(revolutions), independent revolutions): a flight
    condition the bank does not know shows as flight means spread far beyond it and following
    the airspeed (docs/method.md case 11, cause 2)."""
    x = np.asarray(increments, float)
    a = np.asarray(airspeed_kt, float)
    means = x.mean(axis=1)                                       # (runs, faults)
    out = {}
    for j, f in enumerate(faults):
        m = means[:, j]
        corr = None if not np.all(np.isfinite(a)) or a.std() == 0 or m.std() == 0 \
            else float(np.corrcoef(m, a)[0, 1])
        out[f] = {'corr_airspeed': corr, 'sd_between_flights': float(m.std(ddof=1)),
                  'sd_from_within': float(x[:, :, j].std(axis=1, ddof=1).mean()
                                          / math.sqrt(x.shape[1]))}
    return out


def _lag1(inc):
    """Lag-1 autocorrelation of the increments over revolutions, per fault (pooled runs)."""
    return lag1_autocorrelation(inc)


def _counts(values) -> dict:
    v, c = np.unique(np.asarray(values, int), return_counts=True)
    return {str(int(a)): int(b) for a, b in zip(v, c)}


def _poisson_upper(k: int, level: float = 0.95) -> float:
    """The exact (Garwood) upper confidence bound of a Poisson count k."""
    from scipy import stats
    return float(stats.chi2.ppf(level, 2 * (k + 1)) / 2.0)


def _extrapolation_check(check, means, sds, hours, rph) -> list:
    """The design's model against counted alarms at lower thresholds: for thresholds whose
    predicted count over the check hours is 1-30, (h, predicted, counted)."""
    rows = []
    for target in (30.0, 10.0, 3.0, 1.0):
        try:
            h = onset_core.design_threshold(means, sds, target / hours, revs_per_hour=rph)
        except Exception:   # noqa: BLE001
            continue
        predicted = onset_core.false_alarms_per_hour(h, means, sds, revs_per_hour=rph) * hours
        rows.append({'threshold': h, 'predicted': predicted,
                     'counted': cusum_alarms(check, h)})
    return rows


def run_study(study: OnsetStudy, out_dir=None, log=print) -> dict:
    t0 = time.perf_counter()
    result = {'study': dataclasses.asdict(study), 'settings': {
        k: {'p_min': SETTINGS[k][0], 'switching': None if SETTINGS[k][1] is None
            else SETTINGS[k][1].as_dict()} for k in study.settings},
        'revolutions_per_hour': onset_core.revolutions_per_hour(), 'truths': {}}
    for truth in study.truths:
        for bank in (('standard',) if truth == 'ideal' else study.realistic_banks):
            key = truth if truth == 'ideal' else f'{truth}/{bank}'
            result['truths'][key] = truth_study(study, truth, log, bank)
            if out_dir is not None:
                _write(result, out_dir)
    result['timing_s'] = time.perf_counter() - t0
    add_model_rates(result)
    result['goal'] = goal_check(result)
    if out_dir is not None:
        _write(result, out_dir)
        result['figure'] = str(plot(result, Path(out_dir) / 'onset_tradeoff.png'))
        _write(result, out_dir)
    return result


def effective_threshold(setting: str, n_hypotheses: int) -> float:
    """The evidence (nats) a fault needs against the baseline to win E11 from where the
    setting holds it: log((1 - (J - 1) p) / p), p the larger of the floor p_min (per sample)
    and the transition model's pi (per revolution)."""
    p_min, sw = SETTINGS[setting]
    p = max(p_min, 0.0 if sw is None else sw.p_onset)
    return float(math.log((1.0 - (n_hypotheses - 1) * p) / p))


def add_model_rates(result) -> dict:
    """Beside each setting's counted false alarms, the rate the CUSUM model extrapolates to:
    in log-odds the bank's recursion is a CUSUM of the revolutions' ratios whose lower barrier
    is where the setting holds a fault (E9's floor, E27's pi) and whose alarm is E11's switch,
    so its rate is that of E28 at h = effective_threshold, from the Gaussian fit of the healthy
    increments (core/onset.false_alarms_per_hour). An approximation (the floor acts per sample,
    the decision on a revolution's mean probability), checked where false alarms are counted."""
    rph = result['revolutions_per_hour']
    for tr in result['truths'].values():
        for cell in tr['sensors'].values():
            cu = cell['cusum']
            means = np.array(list(cu['increment_mean'].values()))
            sds = np.array(list(cu['increment_sd'].values()))
            for k, fa in cell['healthy'].items():
                h = effective_threshold(k, len(means) + 1)
                fa['model_threshold'] = h
                fa['model_per_hour'] = onset_core.false_alarms_per_hour(h, means, sds,
                                                                        revs_per_hour=rph)
    return result


def _write(result, out_dir):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'onset.json').write_text(json.dumps(result, indent=1, default=float))
    (out / 'onset.md').write_text('\n'.join(summary_lines(result)) + '\n')


def goal_check(result) -> dict:
    """The issue's goal: ideal truth, tip sensors, pitch link, at the bank's level: median delay
    <= 2 revolutions, 95th percentile <= 5, <= 1 false alarm per 10 flight hours; per setting
    (the false alarms counted, with their 95 % upper bound); the bank's CUSUM, the classical
    detector's and, beside them, E41's bound (its delay alone: it is at the design rate)."""
    try:
        cell = result['truths']['ideal']['sensors']['tip']
    except KeyError:
        return {}
    out = {}
    for k, row in cell['faults'].get('pitch_link', {}).items():
        if k == 'bound':
            out[k] = {'delay': row['delay'], 'delay_uncensored': row['delay_uncensored'],
                      'd_prime': row['d_prime']}
            continue
        d = row['detection']
        fa = cell['healthy'][k] if k in cell['healthy'] else \
            cell['classical']['cusum'] if k == 'classical' else cell['cusum']
        designed = k in ('cusum', 'classical')
        out[k] = {'median': d['median'], 'p95': d['p95'],
                  'false_alarms_per_hour': fa.get('per_hour'),
                  'false_alarms_per_hour_upper95': fa.get('per_hour_upper95'),
                  'false_alarms_per_hour_model': fa.get('model_per_hour'),
                  'false_alarms_per_hour_scan': fa.get('scan_per_hour'),
                  'delay_met': d['median'] is not None and d['median'] <= 2
                  and d['p95'] is not None and d['p95'] <= 5,
                  'false_alarms_shown': fa.get('per_hour_upper95') is not None
                  and fa['per_hour_upper95'] <= 0.1,
                  'false_alarms_extrapolated_met': (fa.get('scan_per_hour') if not designed
                                                    else fa.get('design_rate_per_hour'))
                  is not None and (fa.get('scan_per_hour') if not designed
                                   else fa['design_rate_per_hour']) <= 0.1}
    return out


def _fmt(v, nd=1):
    return '-' if v is None else (f'{v:.{nd}f}' if isinstance(v, float) else str(v))


def summary_lines(result) -> list:
    lines = ['Onset study (E27-E29): detection delay in revolutions from the onset (1 = the '
             'onset revolution\'s own decision), median / 95th percentile (bootstrap s.e.), '
             'false alarms per flight hour on long healthy flights', '']
    for truth, tr in result['truths'].items():
        for cell in tr['sensors'].values():
            lines.append(f"## {truth} truth, {cell['label']}")
            lines.append('')
            lines.append('| setting | false alarms / h (counted, 95 % upper; scan fit; model) | ' + ' | '.join(
                cell['faults']) + ' |')
            lines.append('|---|---|' + '---|' * len(cell['faults']))
            for k in list(result['settings']) + ['cusum', 'classical', 'bound']:
                if k == 'bound':
                    if 'bound' in cell:
                        lines.append(bound_line(cell))
                    continue
                if k in ('cusum', 'classical'):
                    fa = cell['cusum'] if k == 'cusum' else cell.get('classical', {}).get('cusum')
                    if fa is None or fa.get('threshold') is None:
                        continue
                    label = f"{'cusum' if k == 'cusum' else 'classical cusum'} " \
                            f"h={fa['threshold']:.3g}"
                else:
                    fa, label = cell['healthy'][k], k
                parts = []
                for row in cell['faults'].values():
                    if k not in row:
                        parts.append('-')
                        continue
                    d = row[k]['detection']
                    parts.append(f"{_fmt(d['median'], 0)} ({_fmt(d['median_se'])}) / "
                                 f"{_fmt(d['p95'], 0)} ({_fmt(d['p95_se'])}), det "
                                 f"{d['detected']:.2f}, early {row[k]['early_alarm_runs']:.2f}")
                model, scan = fa.get('model_per_hour'), fa.get('scan_per_hour')
                if k in ('cusum', 'classical'):
                    scan = fa.get('design_rate_per_hour')
                lines.append(f"| {label} | {fa.get('per_hour', 0):.3g} ({fa.get('false_alarms')}, "
                             f"{fa.get('per_hour_upper95', float('nan')):.3g}; "
                             f"{'-' if scan is None else f'{scan:.2g}'}; "
                             f"{'-' if model is None else f'{model:.2g}'}) | "
                             + ' | '.join(parts) + ' |')
            lines.append('')
    if result.get('goal'):
        lines.append('Goal (ideal, tip, pitch link): ' + json.dumps(result['goal']))
    return lines


def bound_line(cell) -> str:
    """The summary table's row of E41: per fault the bound's delay (median = 95th percentile:
    one number; '>L' beyond the run, its uncensored value after it) and d' per revolution; the
    design rate, log(ARL) and the healthy l_j's lag-1 autocorrelation (the assumption)."""
    b = cell['bound']
    parts = []
    for f, row in cell['faults'].items():
        r = row.get('bound')
        if r is None:
            parts.append('-')
            continue
        left = row[next(iter(row))]['detection']['left_revs']
        delay = f"{r['delay']}" if r['delay'] is not None else f">{left} ({_fmt(r['delay_uncensored'])})"
        parts.append(f"{delay} / {delay}, d' {r['d_prime']:.3g}, lag-1 "
                     f"{b['lag1_autocorrelation'][f]:.2f}")
    return (f"| bound E41 h=log(ARL)={b['threshold']:.3g} | {b['rate_per_hour']:.3g} (design; "
            f"independent revolutions; features' lag-1 median {b['feature_lag1']['median']:.2f}) | "
            + ' | '.join(parts) + ' |')


def plot(result, path) -> Path:
    """The trade-off: median delay (bar: to the 95th percentile) against false alarms per
    flight hour (counted; an open marker at the 95 % upper bound where none was counted), per
    truth (rows) and fault (columns), sensor sets in colour, settings by marker; beside the
    bank's the classical detector's CUSUM and E41's bound (at the design rate: one delay)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    truths = list(result['truths'])
    faults = list(result['study']['faults'])
    fig, axes = plt.subplots(len(truths), len(faults), figsize=(3.6 * len(faults),
                                                                 3.2 * len(truths)),
                             squeeze=False, sharey=True)
    colors = {'tip': 'tab:blue', 'hub': 'tab:orange', 'accel': 'tab:green'}
    markers = {'floor': 'o', 'markov_1e-2': 's', 'markov_1e-5': '^', 'cusum': 'D',
               'classical': 'v', 'bound': '*'}
    # the points at the design rate (none counted) drawn apart in x, so that none hides another
    design_offset = {'cusum': 1.0, 'classical': 1.35, 'bound': 0.74}
    left = result['study']['onset_revs'] - result['study']['onset_rev']
    for i, truth in enumerate(truths):
        for j, fault in enumerate(faults):
            ax = axes[i][j]
            for s, cell in result['truths'][truth]['sensors'].items():
                row = cell['faults'].get(fault, {})
                for k in list(result['settings']) + ['cusum', 'classical', 'bound']:
                    if k not in row:
                        continue
                    if k == 'bound':       # E41: one delay at the design rate, no spread
                        b = row[k]['delay']
                        ax.plot([cell['bound']['rate_per_hour'] * design_offset[k]],
                                [left + 1.5 if b is None else b], markers[k], ms=9,
                                color=colors.get(s, 'k'), zorder=5,
                                label=f'{s} bound (E41)' if (i, j) == (0, 0) else None)
                        continue
                    fa = cell['classical']['cusum'] if k == 'classical' else \
                        cell['cusum'] if k == 'cusum' else cell['healthy'][k]
                    d = row[k]['detection']
                    med = left + 1.5 if d['median'] is None else d['median']
                    p95 = left + 1.5 if d['p95'] is None else d['p95']
                    counted = fa.get('false_alarms', 0) > 0
                    # none counted: the extrapolated rate (the scan's fit; the CUSUM's design),
                    # a thin bar to the count's 95 % upper bound
                    guess = fa.get('design_rate_per_hour') * design_offset[k] \
                        if k in design_offset else fa.get('scan_per_hour')
                    x = fa['per_hour'] if counted else (guess or fa['per_hour_upper95'])
                    if not counted:
                        ax.plot([x, fa['per_hour_upper95']], [med, med], lw=0.6,
                                color=colors.get(s, 'k'), alpha=0.5)
                    ax.errorbar([x], [med], yerr=[[0], [max(p95 - med, 0)]],
                                fmt=markers[k], color=colors.get(s, 'k'), capsize=3,
                                mfc=colors.get(s, 'k') if counted else 'none',
                                label=(f'{s} classical cusum' if k == 'classical' else f'{s} {k}')
                                if (i, j) == (0, 0) else None)
            notes = []   # a bank in alarm on most healthy revolutions: few episodes to count
            for s, cell in result['truths'][truth]['sensors'].items():
                frac = [f.get('alarmed_revolutions', 0.0) for f in cell['healthy'].values()]
                if max(frac) > 0.5:
                    notes.append(f'{s}: {100 * min(frac):.0f}-{100 * max(frac):.0f} % of healthy '
                                 'revolutions in alarm')
            if notes:
                ax.text(0.03, 0.62, '\n'.join(notes), transform=ax.transAxes, fontsize=7,
                        color='dimgrey')
            ax.axvline(0.1, color='grey', ls=':', lw=1)
            ax.axhline(2, color='grey', ls='--', lw=0.8)
            ax.axhline(5, color='grey', ls='-.', lw=0.6)
            ax.set_xscale('log')
            ax.set_ylim(0, left + 2.5)
            ax.set_title(f'{truth}: {fault}', fontsize=9)
            if i == len(truths) - 1:
                ax.set_xlabel('false alarms per flight hour')
            if j == 0:
                ax.set_ylabel('detection delay [rev]\n(median, bar to p95)')
    fig.legend(loc='lower center', ncol=7, fontsize=7, frameon=False)
    study = result['study']
    shape = f"an onset ramped over {study['ramp_revs']} revolutions (from its start)" \
        if study.get('onset_shape') == 'ramp' else 'a step onset'
    fig.suptitle(f'Onset detection: delay after {shape} against false alarms per flight '
                 'hour (filled: counted on the healthy flights; open: none counted, at the '
                 'extrapolated rate,\nthin line to the count\'s 95 % upper bound); dotted: 1 per '
                 f'10 h; dashed / dash-dot: the goal\'s median 2 / p95 5; at {left + 1.5:g}: '
                 'not reached within the run; the CUSUMs (D: bank, v: classical) and the bound '
                 '(*, E41) at the design rate\ndrawn x1, x1.35, x0.74 apart', fontsize=9)
    fig.tight_layout(rect=(0, 0.08, 1, 0.93))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
