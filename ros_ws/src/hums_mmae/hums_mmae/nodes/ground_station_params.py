"""Parameters of the ground-station node (rclpy-free: `hums fly` checks a flight's parameters
before it starts any node, without importing the node or the design's scipy). Documented, with
their defaults, in config/ground_station.params.yaml (checked against ``PARAMS`` by the tests)."""

from __future__ import annotations

import re

from hums_runtime.parameters import Param
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS

NODE_NAME = "hums_ground_station"

# old parameter names -> new ones (issue 30.6): "calibration" is the MMAE node's healthy
# baseline (calibration_path); the ground station's file designs its verdict
RENAMED = {"calibration_file": "design_file", "calibration_fault": "design_fault"}


def check_renamed(names) -> None:
    """A ParameterError naming the new name for any old one in ``names``."""
    from hums_runtime.parameters import ParameterError

    old = [n for n in names if n in RENAMED]
    if old:
        raise ParameterError("; ".join(
            f"parameter {n!r} of the ground station is now {RENAMED[n]!r} (the file designs "
            "the verdict; 'calibration' is the MMAE node's healthy baseline)" for n in old))


def valid_time_constants(v) -> bool:
    """[0.0] (none: the hinge's straight line only), or time constants 0 < tau <= 1e5 h (E39)."""
    if not isinstance(v, (list, tuple)) or not v:
        return False
    if list(v) == [0.0]:
        return True
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) and 0 < x <= 1e5
               for x in v)


_NAMESPACE = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*/?")


def valid_fleet(v) -> bool:
    """[''] (the node's own aircraft), or distinct namespaces ('heli1', '/fleet/heli2')."""
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
        return False
    if list(v) == [""]:
        return True
    names = [x.strip("/") for x in v]
    return all(_NAMESPACE.fullmatch(x) for x in v) and len(set(names)) == len(names)


PARAMS = (
    Param("experiment", "default", "experiment name: runs are counted per experiment in the "
          "store; a new name starts a new count", lambda v: bool(v.strip()), "non-empty"),
    Param("aircraft", "", "tail number of the aircraft whose runs these are: several aircraft "
          "share one store, each keyed apart (empty: the store's unnamed aircraft)",
          lambda v: "/" not in v, "no '/'"),
    Param("fleet", [""], "namespaces of the aircraft this ground station serves, e.g. ['heli1', "
          "'heli2']: each one's decisions or evidence read from /<ns>/hums/mmae/..., its "
          "verdict published on /<ns>/hums/ground_station/verdict, its runs keyed by the "
          "namespace in the store (aircraft must then be empty); [''] = the one aircraft of the "
          "node's own namespace", valid_fleet, "'' alone, or distinct ROS namespaces"),
    Param("db_path", "", "SQLite store; empty = ground_station.sqlite in $HUMS_DATA_DIR "
          "(default ./bags); a postgresql:// URL: a PostgreSQL store (a fleet server, psycopg)"),
    Param("new_store", False, "db_path may be an existing empty file: start a new store in it "
          "(else an empty or foreign file is an error naming it)"),
    Param("verdict_mode", "sequential", "how runs become a verdict (docs/method.md 6): "
          "sequential = Wald's test per fault on each run's evidence (E19, E20) with the learnt "
          "distributions of a verdict design (design_file); identity = an N-of-n_D count per "
          "fault of the runs naming it (the design's confusion matrix); n_of_nd = the paper's "
          "count of detections (E12, E13)", choices=("sequential", "identity", "n_of_nd")),
    Param("design_file", "", "the verdict's design: for sequential / identity a verdict design "
          "(hums study sequential: design_<bank>.json); for n_of_nd a Monte-Carlo result JSON "
          "(or a hums calibrate file with its Monte Carlo) giving single-run p_fa / p_d; empty = "
          "the p_fa / p_d parameters (n_of_nd only)"),
    Param("design_fault", "", "n_of_nd: damaged cell of the design file whose p_d is used; "
          "empty = the smallest p_d of all damaged cells"),
    Param("alpha", 0.01, "sequential / identity: design probability of a false verdict (a "
          "healthy aircraft declared faulty; alpha / (J - 1) per fault)",
          lambda v: 0 < v < 0.5, "0 < alpha < 0.5"),
    Param("beta", 0.01, "sequential / identity: design probability of missing a fault",
          lambda v: 0 < v < 0.5, "0 < beta < 0.5"),
    Param("max_runs", 100, "sequential: runs after which an undecided test stops (undecided)",
          lambda v: v >= 1, ">= 1"),
    Param("revs_per_run", DEFAULT_RUN_REVS, "revolutions of the single runs whose final decisions "
          "are counted (the MMAE node's revs_per_run); a final decision of another revolution, or "
          "a design file of runs of another length, is refused",
          lambda v: 1 <= v <= MAX_RUN_REVS, f"1..{MAX_RUN_REVS}"),
    Param("p_fa", 0.05, "n_of_nd: single-run false-alarm probability (when no design file)",
          lambda v: 0 <= v <= 1, "0..1"),
    Param("p_d", 0.9, "n_of_nd: single-run detection probability (when no design file)",
          lambda v: 0 <= v <= 1, "0..1"),
    Param("target_p_fa", 0.05, "required experiment false-alarm probability P_FA (E12)",
          lambda v: 0 < v < 1, "0 < P_FA < 1"),
    Param("target_p_d", 0.95, "required experiment detection probability P_D (E13)",
          lambda v: 0 < v < 1, "0 < P_D < 1"),
    Param("n_runs", 0, "N given directly (with n_detect); 0 = design it", lambda v: v >= 0, ">= 0"),
    Param("n_detect", 0, "n_D given directly (with n_runs); 0 = design it", lambda v: v >= 0,
          ">= 0"),
    Param("stop_early", True, "declare the verdict as soon as further runs cannot change it"),
    Param("min_subscribers", 0, "before subscribing to decisions, wait until the verdict topic "
          "has this many subscribers (the recorder: 1)", lambda v: v >= 0, ">= 0"),
    Param("discovery_timeout_s", 30.0, "give up (exit 3) when the verdict subscribers are not "
          "there after this long", lambda v: v > 0, "> 0"),
    Param("diagnostics_period_s", 1.0, "period of the /diagnostics status (s)",
          lambda v: 0.05 <= v <= 60, "0.05..60"),
    Param("summary_path", "", "JSON written at exit: verdict and counted runs"),
    # the severity trend and the maintenance advisory (issue 31; docs/method.md 4.3, E24-E26):
    # each fault's limit in the maintainer's unit (the spec's largest damage level by default)
    Param("limit_pitch_link", 30.0, "pitch-link stiffness loss (%) at which the pitch link must "
          "be replaced: the advisory's limit", lambda v: 0 < v < 95, "0 < loss < 95"),
    Param("limit_lag_damper", 68.0, "lag-damping loss (%) at which the lag damper must be "
          "replaced", lambda v: 0 < v < 95, "0 < loss < 95"),
    Param("limit_pitch_bearing", 8.0, "pitch-bearing friction (pitch damping) factor at which "
          "the bearing must be replaced", lambda v: v > 1, "> 1"),
    Param("limit_moisture", 4.0, "blade mass increase by moisture (%) at which the blade must "
          "be dried or replaced", lambda v: 0 < v < 100, "0 < increase < 100"),
    Param("trend_horizon_h", 70.0, "an advisory is raised when the median predicted flight "
          "hours to a fault's limit are within this many hours (E26)",
          lambda v: 0 < v <= 1e5, "0..1e5"),
    Param("trend_growth_probability", 0.99, "... and the trend's probability that the fault "
          "grows is at least this (E26)", lambda v: 0.5 <= v < 1, "0.5 <= p < 1"),
    Param("trend_min_flights", 5, "no advisory before a fault has this many flights' estimates",
          lambda v: 1 <= v <= 1000, "1..1000"),
    Param("trend_model", "hinge", "the trend's model: hinge (flat flights, then growth from an "
          "estimated onset, E32-E33) or line (one level-and-slope line from the first flight, "
          "E24 alone; it lags a fault's growth after its onset)", choices=("hinge", "line")),
    Param("trend_onset_rate_per_h", 0.005, "the hinge's prior onset rate per flight hour (E33)",
          lambda v: 0 < v <= 1, "0 < rate <= 1"),
    Param("trend_measurement", "posterior", "each flight's measurement for the trend (E25): "
          "posterior (E23's median and the posterior's sd) or likelihood (the flight profile's "
          "own Gaussian fit, E38)", choices=("posterior", "likelihood")),
    Param("trend_flight_sd", "curvature", "each flight's sd for the trend (E25), its estimate "
          "unchanged: curvature (E45, the flight profile's curvature at half the limit, "
          "independent of the estimate) or measurement (the measurement's own: E23's posterior "
          "sd, which follows its estimate)", choices=("curvature", "measurement")),
    Param("trend_flight_sd_scales", [1.0, 0.65, 1.0, 1.0], "with trend_flight_sd curvature: "
          "E45's sd times a scale per fault, in the order pitch_link, lag_damper, pitch_bearing, "
          "moisture (chosen on development aircraft; 1 is E45 alone)",
          lambda v: isinstance(v, (list, tuple)) and len(v) == 4 and all(
              isinstance(x, (int, float)) and not isinstance(x, bool) and 0 < x <= 100
              for x in v), "four scales, each 0 < scale <= 100"),
    Param("trend_growth_time_constants_h", [25.0, 50.0, 100.0, 200.0], "the hinge's exponential "
          "growth laws beside its straight line (E39): their time constants in flight hours; "
          "[0.0] for the straight line only", valid_time_constants,
          "each 0 < tau <= 1e5, or [0.0]"),
    Param("trend_exponential_probability", 0.5, "a growing fault's prior probability of an "
          "exponential law, split evenly over the time constants (E39)",
          lambda v: 0 < v < 1, "0 < p < 1"),
    Param("trend_flight_combination", "sum", "a flight's profile from its runs' (E21, E49): sum "
          "(E21, the runs' profiles summed) or huber (E49: each run tempered by a Huber weight "
          "of its leave-one-out residual against the flight's other runs, robust to one "
          "outlying run)", choices=("sum", "huber")),
    Param("trend_huber_threshold", 2.0, "with trend_flight_combination huber: E49's h, the "
          "residual (in its robust sd) beyond which a run is tempered",
          lambda v: 1 <= v <= 10, "1..10"),
)
