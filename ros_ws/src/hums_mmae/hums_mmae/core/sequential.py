"""Verdicts over repeated single runs that name the fault (docs/method.md 6.1-6.3, E19, E20).

ROS-free. Three verdict rules over the same stream of single runs:

- ``sequential``: Wald's sequential probability ratio test per fault on each run's evidence,
  the vector of the run's summed log-likelihood ratios l = (l_1 .. l_{J-1}) of the bank's
  hypotheses against the baseline (E19). The raw l_j are not likelihood ratios of the data
  under model error, so their distribution is learnt: one Gaussian per truth class (healthy,
  each fault) fitted on Monte-Carlo runs (or recorded runs) of the same aircraft and bank, and
  the test runs on those learnt densities (E20). Several faults are decided together as
  Armitage's multiple SPRT: fault j is named when its cumulative log ratio against healthy and
  against every other fault exceeds log((1 - beta) / alpha_j); healthy when every fault's
  ratio against healthy is below log(beta / (1 - alpha_j)); alpha_j = alpha / (J - 1)
  (Bonferroni: the false-verdict rate of a healthy aircraft stays below alpha). Wald's
  thresholds hold only if the learnt densities are right; a design learnt with
  ``threshold_folds`` also keeps each run's log ratios under densities fitted without that run
  (cross-fitted on the design's own runs), and the test's thresholds are those that give
  sequences resampled from them at most alpha false and beta missed verdicts, never laxer than
  Wald's (E34).
- ``identity``: an N-of-n_D count per fault of the runs that identified that fault (E11),
  designed by E12/E13 from the bank's confusion matrix on the same aircraft:
  p(identify j | healthy) and p(identify j | j), at the error rates alpha / (J - 1) and beta.
- ``n_of_nd``: the paper's test (E12, E13) on detections, whatever fault a run named.

Everything learnt is in a ``VerdictDesign`` (JSON: format "hums-verdict-design"), which the
ground station reads (parameter ``design_file``) and ``hums study sequential`` writes.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from hums_mmae.core.errors import ParameterError

DESIGN_FORMAT = "hums-verdict-design"
CALIBRATION_FORMAT = "hums-calibration"   # core/calibration.py's files
DESIGN_VERSION = 2
READABLE_VERSIONS = (1, 2)   # version 1: no cross-fitted log ratios, Wald's thresholds (E20)
RESAMPLED_SEQUENCES = 4000   # run sequences per class that set E34's thresholds
RESAMPLING_SEED = 34         # fixed: one design and (alpha, beta) give one pair of thresholds
RESAMPLED_MAX_RUNS = 200     # E34's sequences are followed this far at most (max_runs beyond)
MODES = ("sequential", "identity", "n_of_nd")
HEALTHY = "healthy"
CONTINUE = "continue"
UNDECIDED = "undecided"  # the run budget (max_runs) ran out first


# ------------------------------------------------------------------ per-run evidence (E19)

def run_evidence(log_lik, used=None, baseline: int = 0):
    """(L, l, n_used): the run's summed log-likelihoods L_j = sum_i ln f_j(t_i) over its accepted
    samples and their ratios l_j = L_j - L_baseline (E19).

    log_lik: (..., samples, J) per-sample ln f_j (E8; NaN or any value on rejected samples);
    used: (..., samples) bool, the samples that updated the bank (default: finite rows)."""
    ll = np.asarray(log_lik, dtype=float)
    ok = np.isfinite(ll).all(axis=-1) if used is None else \
        (np.asarray(used, bool) & np.isfinite(ll).all(axis=-1))
    total = np.where(ok[..., None], ll, 0.0).sum(axis=-2)
    return total, total - total[..., baseline:baseline + 1], ok.sum(axis=-1)


# ------------------------------------------------------------------ learnt densities (E20)

@dataclasses.dataclass(frozen=True)
class GaussianClass:
    """A Gaussian fit of the per-run evidence vector of one truth class."""

    mean: np.ndarray    # (d,)
    cov: np.ndarray     # (d, d), regularised
    n_runs: int

    @classmethod
    def fit(cls, x, ridge: float = 1e-3) -> GaussianClass:
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[0] < 2 or not np.isfinite(x).all():
            raise ParameterError(f"a Gaussian fit needs >= 2 finite runs of evidence, got shape "
                                 f"{x.shape}")
        mean = x.mean(axis=0)
        c = np.atleast_2d(np.cov(x, rowvar=False))
        var = np.diag(c).copy()
        floor = 1e-9 * max(1.0, float(np.max(np.abs(mean))) ** 2)
        var = np.maximum(var, floor)
        # shrink toward the diagonal (ridge on the correlations): keeps the fit invertible with
        # few runs and strongly correlated ratios, the variances kept
        c = (1.0 - ridge) * c + ridge * np.diag(var)
        c[np.diag_indices_from(c)] = np.maximum(np.diag(c), floor)
        return cls(mean, c, int(x.shape[0]))

    def logpdf(self, x) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        L = np.linalg.cholesky(self.cov)
        w = np.linalg.solve(L, (x - self.mean).T)
        return -0.5 * ((w * w).sum(axis=0) + 2.0 * np.log(np.diag(L)).sum()
                       + len(self.mean) * math.log(2.0 * math.pi))

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "cov": self.cov.tolist(), "n_runs": self.n_runs}

    @classmethod
    def from_dict(cls, d) -> GaussianClass:
        return cls(np.asarray(d["mean"], float), np.asarray(d["cov"], float), int(d["n_runs"]))


def wald_thresholds(alpha: float, beta: float) -> tuple[float, float]:
    """(A, B) of Wald's SPRT: accept H1 when Lambda >= A = ln((1 - beta) / alpha), accept H0
    when Lambda <= B = ln(beta / (1 - alpha)) (E20)."""
    if not (0 < alpha < 1 and 0 < beta < 1 and alpha + beta < 1):
        raise ParameterError(f"need 0 < alpha, beta and alpha + beta < 1, got {alpha}, {beta}")
    return math.log((1 - beta) / alpha), math.log(beta / (1 - alpha))


def _resampled_paths(lam, rng, sequences: int, runs: int):
    """(margin, top), each (sequences, runs): along run sequences drawn with replacement from
    the per-run log ratios lam (runs, F), the best fault's cumulative Lambda over healthy and
    every other fault (E20's naming margin) and the largest Lambda (E20's healthy test)."""
    cum = np.cumsum(lam[rng.integers(len(lam), size=(sequences, runs))], axis=1)
    ordered = np.sort(cum, axis=-1)
    top = ordered[..., -1]
    second = ordered[..., -2] if cum.shape[-1] > 1 else np.zeros_like(top)
    return top - np.maximum(0.0, second), top


def _not_stopped_before(stop):
    """(S, R) bool: the runs of each sequence at which no earlier run met ``stop``."""
    return (np.cumsum(stop, axis=1) - stop) == 0


def resampled_thresholds(pool: dict, faults: list, alpha: float, beta: float, max_runs: int,
                         sequences: int = RESAMPLED_SEQUENCES, seed: int = RESAMPLING_SEED):
    """E34: (A, B) of the multiple SPRT set on resampled sequences of cross-fitted log ratios.

    pool: truth ('baseline' and each of ``faults``) -> (runs, F) log ratios lambda (E20) of that
    class's design runs, each under densities fitted without it. A is the smallest threshold
    at which at most alpha of the healthy sequences name a fault, B the largest at which at
    most beta of each fault's sequences are accepted healthy, both never laxer than Wald's
    (A >= ln((1 - beta) / alpha_j), B <= ln(beta / (1 - alpha_j))): Wald's bounds hold when
    the densities are right, and the resampling tightens them where the design's own runs show
    they are not. A and B depend on each other (a lower B prolongs healthy sequences, a higher
    A fault ones); both only move away from Wald's, so alternating converges."""
    missing = [t for t in ["baseline", *faults] if t not in pool]
    if missing:
        raise ParameterError(f"E34's thresholds need the cross-fitted log ratios of every class; "
                             f"missing {', '.join(missing)}")
    a_wald, b_wald = wald_thresholds(alpha / len(faults), beta)
    rng = np.random.default_rng(seed)
    runs = int(min(max_runs, RESAMPLED_MAX_RUNS))
    paths = {t: _resampled_paths(np.asarray(pool[t], float), rng, int(sequences), runs)
             for t in ["baseline", *faults]}
    k_false, k_miss = int(math.floor(alpha * sequences)), int(math.floor(beta * sequences))
    upper, lower = a_wald, b_wald
    for _ in range(50):
        margin, top = paths["baseline"]   # a fault named before healthy is accepted at B
        best = np.where(_not_stopped_before(top <= lower), margin, -np.inf).max(axis=1)
        kth = np.sort(best)[::-1][k_false]   # at most k_false sequences may reach A
        new_upper = max(a_wald, float(np.nextafter(kth, np.inf))) if np.isfinite(kth) \
            else a_wald
        new_lower = b_wald
        for f in faults:   # healthy accepted before the fault is named at A
            margin, top = paths[f]
            low = np.where(_not_stopped_before(margin >= new_upper), top, np.inf).min(axis=1)
            kth = np.sort(low)[k_miss]
            if np.isfinite(kth):
                new_lower = min(new_lower, float(np.nextafter(kth, -np.inf)))
        if new_upper == upper and new_lower == lower:
            break
        upper, lower = new_upper, new_lower
    return upper, lower


def wald_asn(alpha: float, beta: float, d_prime: float) -> tuple[float, float]:
    """Wald's approximate average sample numbers (under H0, under H1) of a test between two
    unit-variance Gaussians d' apart (a run's log ratio has mean -+d'^2/2)."""
    a, b = wald_thresholds(alpha, beta)
    m = d_prime ** 2 / 2.0
    return (((1 - alpha) * b + alpha * a) / -m, ((1 - beta) * a + beta * b) / m)


# ------------------------------------------------------------------ the design

@dataclasses.dataclass
class VerdictDesign:
    """What the ground station needs for all three verdict modes, learnt on one aircraft."""

    names: list                # the bank's hypotheses, names[0] the baseline
    classes: dict              # truth name ('baseline' or a fault) -> GaussianClass (E20)
    confusion: dict            # truth name -> identified counts (J,) of its runs (E11)
    revs_per_run: int
    source: str = ""
    # truth -> (runs, F) log ratios lambda (E20) of its design runs, each under classes fitted
    # without its fold (E34); None: Wald's thresholds (a version-1 file, or learnt without)
    cross_fitted: dict | None = None
    threshold_folds: int = 0
    # samples per revolution of the design runs (their length: revs_per_run x this); 0: not
    # kept (a file written before it was), a run then counts when none of its samples was lost
    samples_per_rev: int = 0
    _thresholds: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @property
    def faults(self) -> list:
        return [n for n in self.names[1:] if n in self.classes]

    @property
    def samples_per_run(self) -> int | None:
        """Samples of a design run (every one in its evidence sums), None when not kept."""
        return self.revs_per_run * self.samples_per_rev if self.samples_per_rev > 0 else None

    # -- learning
    @classmethod
    def learn(cls, names, evidence: dict, identified: dict, revs_per_run: int,
              source: str = "", threshold_folds: int = 0, seed: int = 0,
              samples_per_rev: int = 0) -> VerdictDesign:
        """evidence: truth -> (runs, J) ratios l (E19) of its runs; identified: truth -> (runs,)
        identified indices (E11). 'baseline' (healthy runs) is required.

        threshold_folds >= 2: each class's runs are also split in that many folds (seeded), and
        every run's log ratios are kept under classes fitted without its fold, from which the
        sequential test sets its thresholds (E34); 0: Wald's thresholds (E20)."""
        names = list(names)
        if "baseline" not in evidence:
            raise ParameterError("a verdict design needs the healthy ('baseline') runs")
        ratios = {t: np.asarray(v, float) for t, v in evidence.items()}
        classes = {t: GaussianClass.fit(lr[:, 1:]) for t, lr in ratios.items()}
        confusion = {t: np.bincount(np.asarray(identified[t], int), minlength=len(names)).tolist()
                     for t in ratios}
        design = cls(names, classes, confusion, int(revs_per_run), source,
                     samples_per_rev=int(samples_per_rev))
        k = int(threshold_folds)
        if k == 0:
            return design
        few = {t: len(lr) for t, lr in ratios.items() if len(lr) < 2 * k}
        if k < 2 or few:
            raise ParameterError(
                f"threshold_folds {k}: 0 (Wald's thresholds) or >= 2 with >= 2 runs per fold "
                f"in every class" + (f"; runs: {few}" if few else ""))
        rng = np.random.default_rng([int(seed), 34])
        folds = {t: rng.permutation(np.arange(len(lr)) % k) for t, lr in sorted(ratios.items())}
        crossed = {t: np.zeros((len(lr), len(design.faults))) for t, lr in ratios.items()}
        for f in range(k):
            part = cls(names, {t: GaussianClass.fit(lr[folds[t] != f, 1:])
                               for t, lr in ratios.items()}, confusion, int(revs_per_run))
            for t, lr in ratios.items():
                crossed[t][folds[t] == f] = part.log_ratios(lr[folds[t] == f])
        design.cross_fitted, design.threshold_folds = crossed, k
        return design

    def thresholds(self, alpha: float, beta: float, max_runs: int) -> tuple[float, float, str]:
        """(A, B, how) of the sequential test at these error rates: E34's resampled thresholds
        when the design kept cross-fitted log ratios, else Wald's (E20); computed once per
        (alpha, beta, max_runs)."""
        key = (float(alpha), float(beta), int(max_runs))
        if key not in self._thresholds:
            if self.cross_fitted is None:
                a, b = wald_thresholds(alpha / len(self.faults), beta)
                self._thresholds[key] = (a, b, "wald")
            else:
                a, b = resampled_thresholds(self.cross_fitted, self.faults, alpha, beta,
                                            max_runs)
                self._thresholds[key] = (a, b, f"resampled ({self.threshold_folds}-fold "
                                                 "cross-fitted, E34)")
        return self._thresholds[key]

    # -- the sequential test's per-run log ratios (E20)
    def log_ratios(self, lr) -> np.ndarray:
        """(runs, F): lambda_j(l) = ln N(l; fault j) - ln N(l; healthy) for each fault of
        ``faults`` (lr: (runs, J) or (J,) evidence vectors, E19)."""
        x = np.atleast_2d(np.asarray(lr, float))[:, 1:]
        h = self.classes["baseline"].logpdf(x)
        return np.stack([self.classes[f].logpdf(x) - h for f in self.faults], axis=-1)

    # -- identity and n_of_nd figures
    def rate(self, truth: str, identified: str | None = None) -> float:
        """P(identify ``identified`` | truth), or P(detect | truth) for None, smoothed as
        (count + 1/2) / (n + 1) so that 0 of 100 is not taken for impossible."""
        c = np.asarray(self.confusion[truth], float)
        n = c.sum()
        k = c[1:].sum() if identified is None else c[self.names.index(identified)]
        return float((k + 0.5) / (n + 1.0))

    def to_dict(self) -> dict:
        d = {"format": DESIGN_FORMAT, "version": DESIGN_VERSION, "names": list(self.names),
             "revs_per_run": self.revs_per_run, "source": self.source,
             "classes": {k: v.to_dict() for k, v in self.classes.items()},
             "confusion": {k: list(map(int, v)) for k, v in self.confusion.items()},
             "threshold_folds": self.threshold_folds}
        if self.samples_per_rev > 0:   # absent: not kept (read back as 0)
            d["samples_per_rev"] = self.samples_per_rev
        if self.cross_fitted is not None:
            d["cross_fitted_log_ratios"] = {k: np.asarray(v).tolist()
                                            for k, v in self.cross_fitted.items()}
        return d

    @classmethod
    def from_dict(cls, d) -> VerdictDesign:
        if not isinstance(d, dict) or d.get("format") != DESIGN_FORMAT:
            raise ParameterError(f"not a verdict design (format {DESIGN_FORMAT!r})")
        version = d.get("version", 0)
        if version not in READABLE_VERSIONS:
            raise ParameterError(f"verdict design version {version}; this reads "
                                 f"{', '.join(map(str, READABLE_VERSIONS))} (hums study "
                                 "sequential writes a current one)")
        try:
            design = cls(list(d["names"]),
                         {k: GaussianClass.from_dict(v) for k, v in d["classes"].items()},
                         {k: list(v) for k, v in d["confusion"].items()}, int(d["revs_per_run"]),
                         str(d.get("source", "")))
            crossed = d.get("cross_fitted_log_ratios")   # absent in version 1: Wald's (E20)
            if crossed is not None:
                design.cross_fitted = {k: np.asarray(v, float).reshape(len(v), -1)
                                       for k, v in crossed.items()}
                design.threshold_folds = int(d.get("threshold_folds", 0))
            design.samples_per_rev = int(d.get("samples_per_rev", 0))   # absent: not kept
        except (KeyError, TypeError, ValueError) as e:
            raise ParameterError(f"verdict design version {version}: malformed ({e!r})") from None
        if design.samples_per_rev < 0:
            raise ParameterError(f"verdict design: samples_per_rev {design.samples_per_rev} "
                                 "(>= 1, or absent)")
        bad = [k for k, v in (design.cross_fitted or {}).items()
               if v.shape[1] != len(design.faults) or not np.isfinite(v).all()]
        if bad:
            raise ParameterError(f"verdict design: cross-fitted log ratios of {', '.join(bad)} "
                                 f"are not finite rows of {len(design.faults)} faults")
        return design

    def save(self, path) -> Path:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path) -> VerdictDesign:
        """A verdict design file, or a `hums calibrate BAGS` calibration carrying one (its
        healthy statistics, learnt from the recorded runs: ``embedded_design``)."""
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ParameterError(f"verdict design {path}: cannot be read ({e})") from None
        if isinstance(data, dict) and data.get("format") == CALIBRATION_FORMAT:
            data = embedded_design(data)
            if data is None:
                raise ParameterError(
                    f"verdict design {path}: a calibration without healthy statistics (hums "
                    "calibrate BAGS learns them from the recorded runs; or give hums study "
                    "sequential's design_<bank>.json)")
        try:
            return cls.from_dict(data)
        except ParameterError as e:
            raise ParameterError(f"verdict design {path}: {e}") from None


def embedded_design(calibration: dict) -> dict | None:
    """The verdict design (a ``VerdictDesign.to_dict``) a calibration file carries with its
    healthy statistics (``monte_carlo.verdict_design``, written by `hums calibrate BAGS`), or
    None."""
    mc = calibration.get("monte_carlo") if isinstance(calibration, dict) else None
    design = mc.get("verdict_design") if isinstance(mc, dict) else None
    return design if isinstance(design, dict) else None


# ------------------------------------------------------------------ which runs count

@dataclasses.dataclass(frozen=True)
class RunCoverage:
    """Whether a run's evidence covers the run length its design was learnt on."""

    samples_used: int       # samples in the run's sums (E19)
    samples_expected: int   # the design runs' samples (or, not kept, the run's own)
    counted: bool

    def text(self, run: int) -> str:
        return (f"run {run}: evidence over {self.samples_used} of {self.samples_expected} "
                "samples: " + ("counted" if self.counted else "not counted"))


def run_coverage(design: VerdictDesign, samples_used: int,
                 samples_rejected: int = 0) -> RunCoverage:
    """A run's evidence counts in the sequential and identity verdicts only when it sums all
    the samples of a design run (docs/method.md 6.2): the classes of E20 are densities of
    full-length sums, and a sum over fewer samples has another mean and spread (a healthy run
    without its first revolution reads as moisture on the demo's bank). Without the design's
    samples per revolution, the run's own length (used + rejected) stands in for it."""
    used, rejected = int(samples_used), int(samples_rejected)
    expected = design.samples_per_run or used + rejected
    return RunCoverage(used, expected, used == expected)


# ------------------------------------------------------------------ the tests, run by run

@dataclasses.dataclass
class VerdictState:
    """The verdict after some runs: outcome HEALTHY, a fault's name, CONTINUE or UNDECIDED."""

    mode: str
    outcome: str
    runs: int
    alpha: float
    beta: float
    detail: dict

    @property
    def complete(self) -> bool:
        return self.outcome not in (CONTINUE,)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class SequentialTest:
    """Armitage's multiple SPRT on the learnt per-run densities (E20)."""

    mode = "sequential"

    def __init__(self, design: VerdictDesign, alpha: float = 0.01, beta: float = 0.01,
                 max_runs: int = 100):
        self.design, self.alpha, self.beta, self.max_runs = design, alpha, beta, int(max_runs)
        self.faults = design.faults
        if not self.faults:
            raise ParameterError("the verdict design has no fault class")
        self.alpha_j = alpha / len(self.faults)
        # Wald's (E20), or E34's when the design kept its cross-fitted log ratios
        self.upper, self.lower, self.threshold_method = design.thresholds(alpha, beta,
                                                                          self.max_runs)
        self.Lambda = np.zeros(len(self.faults))
        self.runs = 0
        self.outcome = CONTINUE

    def update(self, lr, identified: int | None = None, log_ratios=None) -> VerdictState:
        """One more run: its evidence lr = l (E19; or its log_ratios lambda(l), E20, precomputed)."""
        if self.outcome == CONTINUE:
            lam = self.design.log_ratios(lr)[0] if log_ratios is None else log_ratios
            self.Lambda = self.Lambda + lam
            self.runs += 1
            self.outcome = self._decide()
        return self.state()

    def _decide(self) -> str:
        lam = self.Lambda
        j = int(np.argmax(lam))
        others = np.delete(lam, j)
        rival = max(0.0, float(others.max())) if len(others) else 0.0
        if lam[j] - rival >= self.upper:   # beats healthy and every other fault (E20)
            return self.faults[j]
        if (lam <= self.lower).all():
            return HEALTHY
        return UNDECIDED if self.runs >= self.max_runs else CONTINUE

    def state(self) -> VerdictState:
        return VerdictState(self.mode, self.outcome, self.runs, self.alpha, self.beta, {
            "log_ratio_sums": dict(zip(self.faults, map(float, self.Lambda))),
            "accept_fault_above": self.upper, "accept_healthy_below": self.lower,
            "thresholds": self.threshold_method, "alpha_per_fault": self.alpha_j,
            "max_runs": self.max_runs})


def _nd_design(p0: float, p1: float, alpha: float, beta: float):
    from hums_mmae.core.experiment import design

    if not p1 > p0:
        return None
    d = design(p0, p1, alpha, 1.0 - beta)
    return (int(d.n_total), int(d.n_threshold), float(d.P_FA), float(d.P_D)) if d.achievable \
        else None


class CountTest:
    """N-of-n_D counts (E12, E13): ``identity`` one per fault on the runs naming it, or
    ``n_of_nd`` one on the detections (the paper's test)."""

    def __init__(self, design: VerdictDesign, mode: str, alpha: float = 0.01, beta: float = 0.01,
                 tests: dict | None = None):
        if mode not in ("identity", "n_of_nd"):
            raise ParameterError(f"count test mode {mode!r}")
        self.design, self.mode, self.alpha, self.beta = design, mode, alpha, beta
        self.names = design.names
        if tests is not None:   # the designs of another test of the same design and rates
            self.tests = dict(tests)
        elif mode == "identity":
            faults = design.faults
            a = alpha / len(faults)
            self.tests = {f: _nd_design(design.rate("baseline", f), design.rate(f, f), a, beta)
                          for f in faults}
        else:
            p0 = design.rate("baseline")
            p1 = min(design.rate(f) for f in design.faults)
            self.tests = {"damage": _nd_design(p0, p1, alpha, beta)}
        self.counts = dict.fromkeys(self.tests, 0)
        self.detected_names: list = []
        self.runs = 0
        self.outcome = CONTINUE

    @property
    def n_required(self) -> int | None:
        ns = [t[0] for t in self.tests.values() if t is not None]
        return max(ns) if ns and all(t is not None for t in self.tests.values()) else None

    def update(self, lr=None, identified: int | None = None, log_ratios=None) -> VerdictState:
        if self.outcome == CONTINUE:
            self.runs += 1
            name = self.names[int(identified)]
            for key, t in self.tests.items():
                hit = (name == key) if self.mode == "identity" else int(identified) != 0
                if t is not None and hit and self.runs <= t[0]:
                    self.counts[key] += 1
            if int(identified) != 0:
                self.detected_names.append(name)
            self.outcome = self._decide()
        return self.state()

    def _decide(self) -> str:
        # a fault whose identification rate under healthy is not below its own (no design)
        # cannot be counted: it is left out, and named in state().detail as untestable
        tests = {k: t for k, t in self.tests.items() if t is not None}
        if not tests:
            return UNDECIDED
        for key, (_n, nd, _, _) in tests.items():
            if self.counts[key] >= nd:
                if self.mode == "identity":
                    return key
                names = self.detected_names
                return max(set(names), key=names.count) if names else "damage"
        if all(self.counts[k] + max(0, n - self.runs) < nd for k, (n, nd, _, _) in tests.items()):
            return HEALTHY
        return CONTINUE

    def state(self) -> VerdictState:
        return VerdictState(self.mode, self.outcome, self.runs, self.alpha, self.beta, {
            "counts": dict(self.counts),
            "untestable": [k for k, t in self.tests.items() if t is None],
            "designs": {k: (None if t is None else {"N": t[0], "n_D": t[1], "P_FA": t[2],
                                                    "P_D": t[3]})
                        for k, t in self.tests.items()}})


def make_test(design: VerdictDesign, mode: str, alpha: float, beta: float, max_runs: int = 100):
    if mode == "sequential":
        return SequentialTest(design, alpha, beta, max_runs)
    if mode in ("identity", "n_of_nd"):
        return CountTest(design, mode, alpha, beta)
    raise ParameterError(f"verdict mode {mode!r}: one of {', '.join(MODES)}")


# ------------------------------------------------------------------ OC / ASN by resampling

def operating_characteristic(design: VerdictDesign, evidence: dict, identified: dict, mode: str,
                             alpha: float, beta: float, n_sequences: int = 1000, seed: int = 0,
                             max_runs: int = 100) -> dict:
    """Per truth class: the verdicts of ``n_sequences`` run sequences resampled (with
    replacement, seeded) from that class's runs (evidence: truth -> (runs, J) l, identified:
    truth -> (runs,) indices; runs held out of the design's fit for an honest figure), and the
    number of runs each used: the measured OC and ASN."""
    rng = np.random.default_rng(seed)
    proto = None if mode == "sequential" else make_test(design, mode, alpha, beta, max_runs)
    out = {}
    for truth, ratios in evidence.items():
        lr = np.asarray(ratios, float)
        ident = np.asarray(identified[truth], int)
        lam = design.log_ratios(lr)   # every pooled run's log ratios once (E20)
        want = HEALTHY if truth == "baseline" else truth
        outcomes, runs = [], []
        for _ in range(int(n_sequences)):
            test = make_test(design, mode, alpha, beta, max_runs) if proto is None else \
                CountTest(design, mode, alpha, beta, proto.tests)
            s = test.state()
            while not s.complete:
                if test.runs >= max_runs:
                    s = dataclasses.replace(s, outcome=UNDECIDED)
                    break
                i = int(rng.integers(len(lr)))
                s = test.update(lr[i:i + 1], ident[i], log_ratios=lam[i])
            outcomes.append(s.outcome)
            runs.append(s.runs)
        runs = np.asarray(runs, float)
        n = len(outcomes)
        correct = sum(o == want for o in outcomes) / n
        wrong = sum(o not in (want, UNDECIDED) for o in outcomes) / n
        counts = {o: outcomes.count(o) for o in sorted(set(outcomes))}
        out[truth] = {"sequences": n, "correct": correct, "wrong": wrong,
                      "wrong_se": math.sqrt(max(wrong * (1 - wrong), 1.0 / n) / n),
                      "undecided": outcomes.count(UNDECIDED) / n, "outcomes": counts,
                      "asn": float(runs.mean()), "asn_sd": float(runs.std(ddof=1)) if n > 1 else 0.0,
                      "runs_p95": float(np.percentile(runs, 95)), "runs_max": int(runs.max()),
                      "pool_runs": int(len(lr))}
    return out
