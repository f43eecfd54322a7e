"""Calibrated baseline: learn the aircraft's own healthy periodic output from healthy runs.

The bank's hypotheses predict their own trimmed periodic output y*_j (E2, E6). On a real rotor
the healthy output differs from the nominal model's y*_0 by more than a fault signature
(docs/rotor.md, truth fidelity: 1-13 sigma of model error against 0.001-1.3 sigma of
signatures). A calibration measures the aircraft's own healthy output from tacho-aligned
healthy runs and the bank then watches the change from it (docs/calibration.md):

    y*_j,cal[k] = y_cal[k] + (y*_j[k] - y*_0[k])            hypothesis j, phase k

with y_cal the time-synchronous average (TSA) of the healthy runs per phase k mod N, projected
on the first H harmonics of the rotor speed: only its difference from the nominal y*_0 is
projected (the correction, aircraft - model, is smooth in azimuth; the model's own higher
harmonics are kept), so the projection cuts the noise of the average by sqrt((2H+1)/N) without
biasing the part of the output the model already knows.

It also fits the scales of the filters' Q_w and R (bank_setup: process_noise_scale,
measurement_noise_scale) that make the healthy innovations of the calibrated baseline filter
white with unit variance (E6, E7: normalised innovation squared per channel 1, lag-1
autocorrelation 0), and flags outlier runs by a robust (median / MAD) Mahalanobis distance of
their own harmonic average to the others'; flagged runs are left out of everything, unless
they are more than MAX_OUTLIER_FRACTION of the runs (a population, not outliers: kept).

ROS-free (numpy). The caller injects the nominal baseline model and a factory of baseline models
for given noise scales (core/bank_setup.py), so this module knows no rotor.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import ConvergenceError, DimensionError, ParameterError
from hums_mmae.core.regimes import EVERY_FLIGHT_STATE, Regime, RegimeError, check_regimes, select_regime

# Version 2: a file holds one baseline per flight regime (`regimes`, core/regimes.py); version 1
# (one baseline for every flight state, e.g. the shipped demo calibration) is still read, as a
# file of one regime that matches every flight state.
CALIBRATION_VERSION = 2
READABLE_VERSIONS = (1, 2)
# Harmonics of the rotor speed kept in the correction (aircraft - model): 0..H per rev. Chosen
# from the signal content (docs/calibration.md "Choice of H", measured on the realistic truth,
# aircraft 0 and 1, noise-free 3-run averages): 0-2/rev carry 97.9-99.7 % of the correction's
# energy (a two-bladed rotor), H = 8 carries 99.3-99.9 %, and above it the spectrum is flat
# (~1e-4 of the energy per harmonic: the unaveraged random response, not periodic content), so
# more harmonics add noise, not signal. A full TSA keeps all N = 128 real coefficients per
# channel instead of 2H + 1 = 17: 2.74x the noise amplitude of the baseline.
DEFAULT_HARMONICS = 8
MIN_RUNS = 1                  # a calibration needs at least this many complete healthy runs
MIN_RUNS_FOR_OUTLIERS = 5     # the robust spread (MAD) of fewer runs says nothing
OUTLIER_Z = 6.0               # a run is an outlier when its distance is this many robust sd out
# An outlier is a rare run (a damaged or disturbed flight in a healthy set). When more than this
# share of the runs lies beyond the threshold they are a population the healthy aircraft flies,
# not outliers: on the realistic truth a whole flight condition of an aircraft (aircraft 72's
# tip sensors over 50 revolutions in light turbulence: its third condition, 10 of 30 runs;
# 570's in calm air: its first, 8 of 30), which the robust median and MAD of the other two
# conditions' runs put beyond 6 robust sd once 50 revolutions average the noise away. Left out,
# the baseline and the decisions learnt on the kept runs never see that condition, and every
# later flight in it is a false alarm (E37 at p_FA 0.32 = its third of the runs). Then none is
# left out (provenance 'outlier_population': how many were beyond the threshold), and the
# command says so.
MAX_OUTLIER_FRACTION = 0.15
_MAD_TO_SD = 1.4826           # MAD of a normal sample -> its standard deviation
NOISE_SCALE_GRID = (1.0, 1.5, 2.0, 3.0, 5.0, 8.0)   # candidate Q_w sigma scales
# The gust's search (E18's fit) and the noise search (E6, E7) run the filters over the healthy
# runs for every candidate: with K = 100 runs of 50 revolutions they were 12 of a calibration's
# 14 s. They estimate four scalars (sigma_w, L_w, the Q and R scales) from means over every
# sample of the runs, which 30 runs already give to a small part of what those scalars move
# (measured in docs/calibration.md step 2), so they take at most this many of the kept runs,
# evenly spread over them: a calibration of runs flown or recorded condition by condition keeps
# each condition's share. The baseline, the outliers and the decisions' statistics use every run.
NOISE_FIT_RUNS = 30
NOISE_SCALE_BOUNDS = (0.5, 50.0)
# the search's filters: periodic gains converged to 1e-6 relative (the bank's own are 1e-10):
# NIS and lag-1 to ~1e-6, at a fraction of the periods of the Riccati recursion
SEARCH_RICCATI_RTOL = 1e-6


class CalibrationError(ParameterError):
    """The healthy data cannot give a calibration (too few complete runs, no tacho, NaNs)."""


class CalibrationMismatchError(ParameterError):
    """A calibration file does not match the bank it is loaded for (channels, sensors,
    samples per revolution, rotor parameters) or is not a calibration of this version."""


@dataclasses.dataclass(frozen=True)
class Calibration:
    """What `hums calibrate` writes and a calibrated bank reads (see the module docstring)."""

    channels: tuple
    sensors: tuple               # sensor group names, e.g. ('hub',)
    sensor_sigma: np.ndarray     # (m,) the channels' noise sigma the bank assumed
    samples_per_rev: int
    rotor_params_hash: str
    baseline: np.ndarray         # (N, m) the aircraft's healthy periodic output y_cal
    baseline_se: np.ndarray      # (N, m) its standard error
    nominal_baseline: np.ndarray  # (N, m) the nominal model's y*_0 it was made against
    harmonics: int | None        # H of the correction's projection (None: full TSA)
    process_noise_scale: float   # Q_w sigma scale that whitens the healthy innovations
    measurement_noise_scale: float
    whiteness: dict              # before / after: NIS per channel, lag-1 autocorrelation
    outliers: list               # indices (into the input runs) flagged and left out
    outlier_distance: list       # every input run's distance (robust sd units), None if < 5 runs
    provenance: dict             # source (bags or simulated seeds), runs used, time
    version: int = CALIBRATION_VERSION
    monte_carlo: dict | None = None   # optional: single-run cells of the calibrated bank
    # the bin of the measured flight state this baseline was learnt in (core/regimes.py);
    # EVERY_FLIGHT_STATE: one baseline for every flight (a version-1 file)
    regime: Regime = EVERY_FLIGHT_STATE
    # the gust the filters' shaping states model (E18, core/gust.py): its intensity and scale
    # learnt from these healthy runs, with the search; None for a bank without gust states
    gust: dict | None = None
    # the evidence decision's healthy statistics (E31, core/decisions.EvidenceDecision): each
    # fault's run log-likelihood ratio's mean and sd over these healthy runs; None without
    evidence_decision: dict | None = None

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict:
        """The version-2 file of this one regime (CalibrationSet.to_dict)."""
        return CalibrationSet((self,)).to_dict()

    def save(self, path) -> Path:
        """Write atomically (a temporary file renamed), so a failed write leaves nothing."""
        return CalibrationSet((self,)).save(path)

    @classmethod
    def from_dict(cls, doc: dict, source: str = 'calibration') -> Calibration:
        """The calibration of a file of one regime; a file of several regimes is refused (its
        baseline depends on the run's flight state: CalibrationSet, BankSetup(regime=...))."""
        cal_set = CalibrationSet.from_dict(doc, source)
        if len(cal_set.calibrations) != 1:
            raise CalibrationMismatchError(
                f'{source} holds {len(cal_set.calibrations)} flight regimes '
                f'({", ".join(cal_set.regime_names)}): a run\'s baseline is its regime\'s; '
                'name the regime (BankSetup regime) or select it from the flight state')
        return cal_set.calibrations[0]

    @classmethod
    def load(cls, path) -> Calibration:
        return cls.from_dict(_read_json(path), str(path))

    # ------------------------------------------------------------------ use
    def check_matches(self, channels, sensor_sigma, samples_per_rev: int,
                      rotor_params_hash: str, source: str = 'calibration') -> None:
        """Raise CalibrationMismatchError naming the first thing that differs from the bank."""
        if int(samples_per_rev) != self.samples_per_rev:
            raise CalibrationMismatchError(
                f'{source} is for {self.samples_per_rev} samples per rev, the bank has '
                f'{samples_per_rev}')
        if tuple(channels) != self.channels:
            raise CalibrationMismatchError(
                f'{source} is for channels {", ".join(self.channels)}; the bank has '
                f'{", ".join(channels)}')
        sigma = np.asarray(sensor_sigma, dtype=float)
        if sigma.shape != self.sensor_sigma.shape or not np.allclose(sigma, self.sensor_sigma,
                                                                      rtol=1e-9, atol=0.0):
            raise CalibrationMismatchError(
                f'{source} is for sensor sigma {self.sensor_sigma.tolist()}, the bank assumes '
                f'{sigma.tolist()}: other sensors')
        if rotor_params_hash != self.rotor_params_hash:
            raise CalibrationMismatchError(
                f'{source} was made for rotor parameters {self.rotor_params_hash}, the bank uses '
                f'{rotor_params_hash}: a different rotor')

    def calibrated_y0(self, y0_hypothesis: np.ndarray, y0_nominal: np.ndarray) -> np.ndarray:
        """y*_j,cal = y_cal + (y*_j - y*_0): the hypothesis's model-predicted change from the
        nominal baseline, added to the aircraft's own baseline."""
        return self.baseline + (np.asarray(y0_hypothesis) - np.asarray(y0_nominal))

    def summary(self) -> dict:
        return {'runs_used': self.provenance.get('runs_used'),
                'outliers': list(self.outliers), 'harmonics': self.harmonics,
                'process_noise_scale': self.process_noise_scale,
                'measurement_noise_scale': self.measurement_noise_scale,
                'whiteness': self.whiteness,
                # E18: the learnt gust; at_search_edge: the gust states absorb a model error
                # that is not turbulence (gust.on_search_edge)
                'gust': (None if self.gust is None
                         else {k: v for k, v in self.gust.items() if k != 'search'}),
                'correction_rms_over_sigma': float(np.sqrt(np.mean(
                    ((self.baseline - self.nominal_baseline) / self.sensor_sigma) ** 2))),
                'baseline_se_rms_over_sigma': float(np.sqrt(np.mean(
                    (self.baseline_se / self.sensor_sigma) ** 2)))}


# ---------------------------------------------------------------------------------- file of regimes
_REGIME_KEYS = ('harmonics', 'process_noise_scale', 'measurement_noise_scale', 'whiteness',
                'outliers', 'outlier_distance', 'provenance', 'monte_carlo', 'gust',
                'evidence_decision')
_BANK_KEYS = ('channels', 'sensors', 'sensor_sigma', 'samples_per_rev', 'rotor_params_hash')


def _read_json(path) -> dict:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CalibrationMismatchError(f'calibration {path}: cannot be read ({exc})') from None


def _one_regime(bank: dict, entry: dict, source: str, version: int) -> Calibration:
    """A Calibration from the bank's fields of a file and one regime's entry."""
    n, channels = int(bank['samples_per_rev']), tuple(bank['channels'])
    arrays = {k: np.asarray(entry[k] if k in entry else bank[k], dtype=float)
              for k in ('baseline', 'baseline_se', 'nominal_baseline')}
    for k, a in arrays.items():
        if a.shape != (n, len(channels)):
            raise CalibrationMismatchError(
                f'{source}: {k} has shape {a.shape}, expected ({n}, {len(channels)})')
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))
            raise CalibrationMismatchError(
                f'{source}: {k} has {len(bad)} values that are not finite (NaN or inf; the '
                f'first at phase {bad[0][0]}, channel {channels[bad[0][1]]})')
    return Calibration(channels=channels, sensors=tuple(bank['sensors']),
                       sensor_sigma=np.asarray(bank['sensor_sigma'], dtype=float),
                       samples_per_rev=n, rotor_params_hash=str(bank['rotor_params_hash']),
                       harmonics=entry['harmonics'],
                       process_noise_scale=float(entry['process_noise_scale']),
                       measurement_noise_scale=float(entry['measurement_noise_scale']),
                       whiteness=entry['whiteness'], outliers=list(entry['outliers']),
                       outlier_distance=entry['outlier_distance'], provenance=entry['provenance'],
                       monte_carlo=entry.get('monte_carlo'), version=version,
                       regime=Regime.from_dict(entry.get('regime')), gust=entry.get('gust'),
                       evidence_decision=entry.get('evidence_decision'), **arrays)


@dataclasses.dataclass(frozen=True)
class CalibrationSet:
    """One calibration file: a baseline (a Calibration) per flight regime, all for one bank.

    Version 2 of the file: the bank's fields (channels, sensors, sigma, N, rotor hash, nominal
    y*_0) once, then `regimes`, one entry per regime (its bin, baseline, noise scales, whiteness,
    outliers, provenance, Monte-Carlo figures). A version-1 file is one regime that matches
    every flight state."""

    calibrations: tuple

    def __post_init__(self):
        cals = tuple(self.calibrations)
        object.__setattr__(self, 'calibrations', cals)
        try:
            check_regimes([c.regime for c in cals])
        except RegimeError as exc:
            raise CalibrationMismatchError(f'calibration regimes: {exc}') from None
        first = cals[0]
        for c in cals[1:]:
            if (c.channels != first.channels or c.sensors != first.sensors
                    or c.samples_per_rev != first.samples_per_rev
                    or c.rotor_params_hash != first.rotor_params_hash
                    or not np.array_equal(c.sensor_sigma, first.sensor_sigma)
                    or not np.array_equal(c.nominal_baseline, first.nominal_baseline)):
                raise CalibrationMismatchError(
                    f'calibration regimes {first.regime.name} and {c.regime.name} are for '
                    'different banks: one file holds the regimes of one bank')

    @property
    def regimes(self) -> tuple:
        return tuple(c.regime for c in self.calibrations)

    @property
    def regime_names(self) -> tuple:
        return tuple(r.name for r in self.regimes)

    def for_regime(self, name: str) -> Calibration:
        for c in self.calibrations:
            if c.regime.name == name:
                return c
        raise CalibrationMismatchError(f'calibration has no regime {name!r}; its regimes: '
                                       f'{", ".join(self.regime_names)}')

    def select(self, state):
        """(the regime's Calibration or None, RegimeSelection with the reason when none)."""
        sel = select_regime(self.regimes, state)
        return (self.calibrations[sel.index] if sel.found else None), sel

    def check_matches(self, *args, **kwargs) -> None:
        self.calibrations[0].check_matches(*args, **kwargs)

    def to_dict(self) -> dict:
        first = self.calibrations[0]
        return {'format': 'hums-calibration', 'version': CALIBRATION_VERSION,
                'channels': list(first.channels), 'sensors': list(first.sensors),
                'sensor_sigma': first.sensor_sigma.tolist(),
                'samples_per_rev': first.samples_per_rev,
                'rotor_params_hash': first.rotor_params_hash,
                'nominal_baseline': first.nominal_baseline.tolist(),
                'regimes': [{'regime': c.regime.to_dict(),
                             **{k: getattr(c, k) for k in _REGIME_KEYS},
                             'outliers': list(c.outliers),
                             'baseline': c.baseline.tolist(),
                             'baseline_se': c.baseline_se.tolist()} for c in self.calibrations],
                # the ground station's design figures (nodes/ground_station_store.py reads them
                # here): a single regime's; with several, each regime has its own and none is
                # the flight's
                'monte_carlo': first.monte_carlo if len(self.calibrations) == 1 else None}

    def save(self, path) -> Path:
        """Write atomically (a temporary file renamed), so a failed write leaves nothing."""
        path = Path(path)
        tmp = path.with_name(path.name + '.tmp')
        tmp.write_text(json.dumps(self.to_dict(), indent=1))
        tmp.replace(path)
        return path

    @classmethod
    def from_dict(cls, doc: dict, source: str = 'calibration') -> CalibrationSet:
        if not isinstance(doc, dict) or doc.get('format') != 'hums-calibration':
            raise CalibrationMismatchError(f'{source}: not a hums calibration file')
        version = doc.get('version')
        if version not in READABLE_VERSIONS:
            raise CalibrationMismatchError(
                f'{source}: calibration version {version!r}, this code reads versions '
                f'{", ".join(map(str, READABLE_VERSIONS))}: regenerate it with `hums calibrate`')
        try:
            bank = {k: doc[k] for k in _BANK_KEYS}
            if version == 1:    # one baseline, its fields at the top: every flight state
                entries = [dict(doc, regime=None)]
            else:
                bank['nominal_baseline'] = doc['nominal_baseline']
                entries = doc['regimes']
                if not isinstance(entries, list) or not entries:
                    raise CalibrationMismatchError(f'{source}: no regimes')
            return cls(tuple(_one_regime(bank, e, source, version) for e in entries))
        except (KeyError, TypeError, ValueError, RegimeError) as exc:
            if isinstance(exc, CalibrationMismatchError):
                raise
            raise CalibrationMismatchError(f'{source}: malformed calibration ({exc!r})') from None

    @classmethod
    def load(cls, path) -> CalibrationSet:
        return cls.from_dict(_read_json(path), str(path))


# ---------------------------------------------------------------------------------- pieces
def revolutions(z: np.ndarray, phase: np.ndarray, samples_per_rev: int) -> np.ndarray:
    """(runs, samples, m) tacho-aligned runs -> (runs, revs, N, m) complete revolutions.

    A run must start at phase 0 and its phases must count up by one (phase 0 = tacho pulse)."""
    z = np.asarray(z, dtype=float)
    n = int(samples_per_rev)
    if z.ndim != 3:
        raise DimensionError(f'healthy runs must be (runs, samples, channels), got shape {z.shape}')
    phase = np.asarray(phase)
    if phase.shape != (z.shape[1],):
        raise DimensionError(f'phase must be (samples,) = ({z.shape[1]},), got {phase.shape}')
    if not np.array_equal(phase, np.arange(z.shape[1]) % n):
        raise CalibrationError('the runs are not tacho-aligned: phase must start at 0 (the tacho '
                               f'pulse) and count 0..{n - 1} per revolution')
    revs = z.shape[1] // n
    if revs < 1:
        raise CalibrationError(f'a run has {z.shape[1]} samples: less than one revolution of {n}')
    if not np.all(np.isfinite(z[:, :revs * n])):
        raise CalibrationError('the healthy runs have missing (NaN) samples: use complete runs')
    return z[:, :revs * n].reshape(z.shape[0], revs, n, z.shape[2])


def project_harmonics(y: np.ndarray, harmonics: int | None) -> np.ndarray:
    """Project (N, ...) periodic data on the harmonics 0..H of the rotor speed (axis 0)."""
    if harmonics is None:
        return np.array(y, dtype=float)
    n = y.shape[0]
    spectrum = np.fft.rfft(y, axis=0)
    spectrum[int(harmonics) + 1:] = 0.0
    return np.fft.irfft(spectrum, n=n, axis=0)


def harmonic_content(y: np.ndarray) -> np.ndarray:
    """(N, m) -> (N/2+1,) energy per harmonic summed over channels (y in sigma units)."""
    spectrum = np.abs(np.fft.rfft(y, axis=0)) ** 2
    spectrum[1:] *= 2.0
    return spectrum.sum(axis=1) / y.shape[0] ** 2


def time_synchronous_average(revs: np.ndarray):
    """(runs, revs, N, m) -> (mean (N, m), standard error (N, m)).

    The standard error comes from the spread of the runs' own averages (between-run variation
    included); a single run uses the spread of its revolutions."""
    run_means = revs.mean(axis=1)
    mean = run_means.mean(axis=0)
    k = run_means.shape[0]
    if k >= 2:
        se = run_means.std(axis=0, ddof=1) / np.sqrt(k)
    elif revs.shape[1] >= 2:
        se = revs[0].std(axis=0, ddof=1) / np.sqrt(revs.shape[1])
    else:
        se = np.full_like(mean, np.nan)
    return mean, se


def outlier_distances(revs: np.ndarray, sigma: np.ndarray, harmonics: int | None):
    """Robust Mahalanobis distance of every run's harmonic average to the others'.

    Features: the run's TSA on harmonics 0..H per channel (real, imaginary), in sigma units.
    Centre: the median over runs; scale: 1.4826 MAD over runs (the robust diagonal covariance;
    floored at the within-run spread of the feature, so noise-free identical runs do not divide
    by zero). Distance: sqrt of the mean squared standardised feature (1 for a typical run).
    Returns (distances (runs,), threshold)."""
    run_means = revs.mean(axis=1) / sigma                       # (runs, N, m)
    spectrum = np.fft.rfft(run_means, axis=1)
    keep = spectrum.shape[1] if harmonics is None else int(harmonics) + 1
    spectrum = spectrum[:, :keep]
    feats = np.concatenate([spectrum.real, spectrum.imag[:, 1:]], axis=1).reshape(revs.shape[0], -1)
    centre = np.median(feats, axis=0)
    mad = _MAD_TO_SD * np.median(np.abs(feats - centre), axis=0)
    if revs.shape[1] >= 2:   # within-run noise of a feature: its spread over a run's revolutions
        rev_spec = np.fft.rfft(revs / sigma, axis=2)[:, :, :keep]
        rev_feats = np.concatenate([rev_spec.real, rev_spec.imag[:, :, 1:]], axis=2)
        within = np.sqrt(np.mean(rev_feats.reshape(*revs.shape[:2], -1).var(axis=1, ddof=1),
                                 axis=0) / revs.shape[1])
    else:
        within = np.zeros_like(mad)
    scale = np.maximum(np.maximum(mad, within), 1e-9)
    d = np.sqrt(np.mean(((feats - centre) / scale) ** 2, axis=1))
    # threshold: the distances' own robust spread (median + OUTLIER_Z MAD): correlated features
    # widen the distribution of d beyond any chi-square law, so it is measured, not assumed
    d_med = np.median(d)
    d_mad = _MAD_TO_SD * np.median(np.abs(d - d_med))
    threshold = d_med + OUTLIER_Z * max(d_mad, 0.05 * d_med, 1e-6)
    return d, float(threshold)


def whiteness(models, z: np.ndarray, skip_samples: int, u=None, u_history=None) -> list:
    """Whiteness of the innovations of each filter on healthy runs (E6, E7): per channel the mean
    normalised innovation squared (1 if A_j is right) and the lag-1 autocorrelation of the
    whitened innovations L^-1 r (0 if white); the first skip_samples are left out (start).
    All models run as one bank: their periodic Riccati solutions are solved as one batch."""
    hist = FilterBank(list(models), p_min=0.0, riccati_rtol=SEARCH_RICCATI_RTOL).run(
        z, u=u, u_history=u_history)
    out = []
    for j in range(len(models)):
        w = hist.norm_residual[:, skip_samples:, j, :]             # (runs, samples, m)
        nis = np.mean(w ** 2, axis=(0, 1))
        wc = w - w.mean(axis=1, keepdims=True)
        rho1 = np.sum(wc[:, 1:] * wc[:, :-1], axis=(0, 1)) / np.maximum(
            np.sum(wc ** 2, axis=(0, 1)), 1e-300)
        n_eff = w.shape[0] * w.shape[1]
        out.append({'nis_per_channel': nis.tolist(), 'nis_mean': float(nis.mean()),
                    'lag1_autocorrelation': rho1.tolist(),
                    'lag1_max_abs': float(np.max(np.abs(rho1))), 'samples': int(n_eff),
                    # 3-sigma bands of a white unit-variance sequence of this length
                    'nis_band': float(3.0 * np.sqrt(2.0 / n_eff)),
                    'lag1_band': float(3.0 / np.sqrt(n_eff))})
    return out


def _is_white(stats: dict) -> bool:
    return (abs(stats['nis_mean'] - 1.0) <= max(stats['nis_band'], 0.05)
            and stats['lag1_max_abs'] <= max(stats['lag1_band'], 0.05))


def candidate_whiteness(model_for, candidates, z: np.ndarray, skip_samples: int, step: int,
                        skipped: list, u=None, u_history=None) -> list:
    """whiteness() of the search's (Q scale, R scale) candidates, None for a candidate whose
    filter cannot be built: its model or its periodic Riccati solution does not converge
    (ConvergenceError, e.g. a solve that stalls just above the search's 1e-6 tolerance). Such a
    candidate is appended to `skipped` with the reason, and the search goes on without it. The
    candidates are solved as one batch; only when the batch fails is each solved alone, to tell
    which one failed (the batch cannot say: every candidate is the same baseline)."""
    models, out = {}, [None] * len(candidates)

    def skip(i, exc):
        q, r = candidates[i]
        skipped.append({'step': int(step), 'process_noise_scale': float(q),
                        'measurement_noise_scale': float(r), 'reason': str(exc)})

    for i, (q, r) in enumerate(candidates):
        try:
            models[i] = model_for(q, r)
        except ConvergenceError as exc:
            skip(i, exc)
    if not models:
        return out
    try:
        for i, stats in zip(models, whiteness(list(models.values()), z, skip_samples, u, u_history)):
            out[i] = stats
    except ConvergenceError:
        for i, model in models.items():
            try:
                out[i] = whiteness([model], z, skip_samples, u, u_history)[0]
            except ConvergenceError as exc:
                skip(i, exc)
    return out


def fit_noise_scales(model_for, z: np.ndarray, skip_samples: int, u=None, u_history=None):
    """The (Q_w sigma scale, R sigma scale) that make the healthy innovations white with unit
    variance. The nominal (1, 1) is kept when its innovations already pass (NIS within 5 % or
    its 3-sigma band, |lag-1| within 0.05 or its band): with the ideal truth the calibrated bank
    keeps the nominal noise. Otherwise, for each Q scale of NOISE_SCALE_GRID the R scale that
    gives a mean NIS of 1 is found: a first step r1 = sqrt(NIS(q, 1)) (the innovations are
    dominated by R-like terms), then the secant of log NIS over log r, checked at its r*. The first
    Q scale (smallest first) whose innovations then pass is taken (Q and R trade against each
    other in the NIS: the least change of Q that whitens wins); when none passes, Q stays nominal
    and R alone gives NIS 1 (see below). Three batched Riccati solves in all.

    A candidate whose filter does not converge (candidate_whiteness) is skipped: its Q scale
    drops out of the later steps, and the nominal-Q fallback takes the smallest Q scale left.
    Returns (q, r, nominal stats or None when the nominal candidate was skipped, chosen stats,
    tried, skipped); CalibrationError when every candidate is skipped."""
    low, high = NOISE_SCALE_BOUNDS
    skipped = []
    first = candidate_whiteness(model_for, [(q, 1.0) for q in NOISE_SCALE_GRID], z,
                                skip_samples, 1, skipped, u, u_history)
    nominal = first[0]
    if nominal is not None and _is_white(nominal):
        return 1.0, 1.0, nominal, nominal, [], skipped
    alive = [i for i, st in enumerate(first) if st is not None]
    r_one = {i: float(np.clip(np.sqrt(first[i]['nis_mean']), low, high)) for i in alive}
    second = candidate_whiteness(model_for, [(NOISE_SCALE_GRID[i], r_one[i]) for i in alive], z,
                                 skip_samples, 2, skipped, u, u_history)
    # secant in log-log: NIS ~ c r^-alpha through (1, NIS_1) and (r_one, NIS_2), then checked
    r_star = {}
    for i, b in zip(alive, second):
        if b is None:
            continue
        r1, a = r_one[i], first[i]
        if abs(np.log(r1)) < 1e-9 or a['nis_mean'] <= 0 or b['nis_mean'] <= 0:
            r_star[i] = r1
            continue
        alpha = -np.log(b['nis_mean'] / a['nis_mean']) / np.log(r1)
        alpha = alpha if np.isfinite(alpha) and alpha > 0.2 else 2.0
        r_star[i] = float(np.clip(np.exp(np.log(a['nis_mean']) / alpha), low, high))
    alive = list(r_star)
    third = candidate_whiteness(model_for, [(NOISE_SCALE_GRID[i], r_star[i]) for i in alive], z,
                                skip_samples, 3, skipped, u, u_history)
    found = [(NOISE_SCALE_GRID[i], r_star[i], st) for i, st in zip(alive, third) if st is not None]
    if not found:
        raise CalibrationError(
            f'noise search: no (Q, R) scale candidate gives a filter that converges '
            f'({len(skipped)} skipped; first: Q x{skipped[0]["process_noise_scale"]:g}, '
            f'R x{skipped[0]["measurement_noise_scale"]:.3g}: {skipped[0]["reason"]}); '
            'calibrate with --no-noise-fit or check the healthy runs')
    tried = [{'process_noise_scale': q, 'measurement_noise_scale': r, 'nis_mean': st['nis_mean'],
              'lag1_max_abs': st['lag1_max_abs'], 'white': _is_white(st)}
             for q, r, st in found]
    for q, r, st in found:
        if _is_white(st):
            return q, r, nominal, st, tried, skipped
    # No Q scale whitens the innovations: their correlation is a model error that white held
    # loads cannot represent (a deterministic or slow one). Inflating Q then only changes the
    # filters' dynamics (and the log|A| balance between the hypotheses) without whitening, so
    # Q stays nominal (or as near it as the skipped candidates allow) and R alone matches the
    # variance (NIS 1); the file says they are not white.
    q, r, st = found[0]
    return q, r, nominal, st, tried, skipped


# ---------------------------------------------------------------------------------- calibrate
def noise_fit_runs(n_runs: int, at_most: int = NOISE_FIT_RUNS) -> np.ndarray:
    """Indices of the runs (of n_runs kept ones) the gust and noise searches take: every run up
    to `at_most`, else `at_most` of them evenly spread from the first to the last."""
    if n_runs <= at_most:
        return np.arange(n_runs)
    return np.round(np.linspace(0, n_runs - 1, at_most)).astype(int)


def calibrate(z: np.ndarray, phase: np.ndarray, nominal_model, model_for, *, sensors,
              sensor_sigma, rotor_params_hash: str, provenance: dict,
              harmonics: int | None = DEFAULT_HARMONICS, fit_noise: bool = True,
              min_runs: int = MIN_RUNS, u=None, fit_gust: bool = False,
              u_history=None) -> Calibration:
    """A Calibration from healthy tacho-aligned runs z (runs, samples, m) at phases `phase`;
    u (runs, samples, p): the runs' known inputs (E16) for models that take them; u_history
    (runs, H N, p): their inputs over the H revolutions before each run, for filters that start
    from the warm start (E30, core/warm_start.py; None: from x0). With
    fit_gust, model_for(q, r, gust) takes a core.gust.GustModel too: the gust of the largest
    healthy likelihood (E18, gust.fit_gust) is learnt first, at nominal noise, and the noise
    scales are then fitted for the filters with it.

    nominal_model: the nominal baseline DiscreteModel (its y0 is y*_0, its channels the bank's);
    model_for(q_scale, r_scale) -> the baseline DiscreteModel with those noise scales (its y0 is
    replaced by the calibrated baseline here)."""
    t0 = time.perf_counter()
    n = nominal_model.n_phases if hasattr(nominal_model, 'n_phases') else nominal_model.y0.shape[0]
    sigma = np.asarray(sensor_sigma, dtype=float)
    if z.ndim == 3 and z.shape[2] != len(nominal_model.channels):
        raise DimensionError(f'healthy runs have {z.shape[2]} channels, the bank '
                             f'{len(nominal_model.channels)} ({", ".join(nominal_model.channels)})')
    if harmonics is not None and not (isinstance(harmonics, (int, np.integer))
                                      and 0 <= harmonics <= n // 2):
        raise ParameterError(f'harmonics = {harmonics!r}: an integer in 0..{n // 2} (N/2), or None')
    revs = revolutions(z, phase, n)
    if revs.shape[0] < min_runs:
        raise CalibrationError(f'{revs.shape[0]} complete healthy runs: at least {min_runs} needed')
    population = 0   # runs beyond the outlier threshold kept as a population of their own
    if revs.shape[0] >= MIN_RUNS_FOR_OUTLIERS:
        dist, threshold = outlier_distances(revs, sigma, harmonics)
        outliers = [int(i) for i in np.flatnonzero(dist > threshold)]
        if len(outliers) > MAX_OUTLIER_FRACTION * revs.shape[0]:
            population, outliers = len(outliers), []
        distances = [float(d) for d in dist]
    else:
        outliers, distances, threshold = [], None, None
    keep = np.setdiff1d(np.arange(revs.shape[0]), outliers)
    if keep.size < min_runs:
        raise CalibrationError(f'{keep.size} healthy runs left after {len(outliers)} outliers: at '
                               f'least {min_runs} needed')
    mean, se = time_synchronous_average(revs[keep])
    y_nominal = np.asarray(nominal_model.y0)
    correction = project_harmonics(mean - y_nominal, harmonics)
    baseline = y_nominal + correction
    if harmonics is not None:   # a projection on 2H+1 of N coefficients cuts the error variance
        se = se * np.sqrt(min(2 * harmonics + 1, n) / n)

    z_keep = revs[keep].reshape(keep.size, -1, revs.shape[3])
    u_keep = None if u is None else np.asarray(u, dtype=float)[keep, :z_keep.shape[1]]
    uh_keep = None if u_history is None else np.asarray(u_history, dtype=float)[keep]
    # the searches' runs (NOISE_FIT_RUNS): all of them up to that many, else evenly spread
    fit = noise_fit_runs(keep.size)
    z_fit = z_keep[fit]
    u_fit = None if u_keep is None else u_keep[fit]
    uh_fit = None if uh_keep is None else uh_keep[fit]
    skip = n   # the first revolution: the filter's state settles from its trim start
    learnt_gust = None
    if fit_gust:
        from hums_mmae.core import gust as gusts
        best, search = gusts.fit_gust(
            lambda g: dataclasses.replace(model_for(1.0, 1.0, g), y0=baseline), z_fit, skip,
            u_fit, SEARCH_RICCATI_RTOL, uh_fit)
        learnt_gust = {**best.to_dict(), 'at_search_edge': gusts.on_search_edge(best),
                       'search': search}

    def calibrated_model(q, r):
        if learnt_gust is not None:
            return dataclasses.replace(model_for(q, r, best), y0=baseline)
        return dataclasses.replace(model_for(q, r), y0=baseline)
    if fit_noise:
        q, r, before, after, tried, skipped = fit_noise_scales(calibrated_model, z_fit, skip,
                                                               u_fit, uh_fit)
    else:
        q, r, tried, skipped = 1.0, 1.0, [], []
        before = after = candidate_whiteness(calibrated_model, [(1.0, 1.0)], z_fit, skip, 1,
                                             skipped, u_fit, uh_fit)[0]
        if after is None:
            raise CalibrationError(f'the nominal-noise filter does not converge: '
                                   f'{skipped[0]["reason"]}')
    prov = dict(provenance)
    prov.update({'runs_in': int(revs.shape[0]), 'runs_used': int(keep.size),
                 'revolutions_per_run': int(revs.shape[1]), 'samples_per_rev': int(n),
                 'channels': list(nominal_model.channels),
                 'outlier_threshold': threshold, 'outlier_population': int(population),
                 'noise_fit_runs': int(fit.size),
                 'calibration_time_s': time.perf_counter() - t0,
                 'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())})
    return Calibration(channels=tuple(nominal_model.channels), sensors=tuple(sensors),
                       sensor_sigma=sigma, samples_per_rev=int(n),
                       rotor_params_hash=rotor_params_hash, baseline=baseline, baseline_se=se,
                       nominal_baseline=y_nominal, harmonics=harmonics,
                       process_noise_scale=float(q), measurement_noise_scale=float(r),
                       whiteness={'nominal_noise': before, 'calibrated': after, 'search': tried,
                                  'skipped': skipped, 'white': _is_white(after)},
                       outliers=outliers, outlier_distance=distances, provenance=prov,
                       gust=learnt_gust)
