"""Parameters of the MMAE node and the bank they describe (ROS-free: `hums analyze` and the
benchmarks rebuild the node's bank from a recorded /hums/mmae/config without rclpy).

Documented, with their defaults, in config/mmae.params.yaml (checked against ``PARAMS`` by the
tests).
"""

from __future__ import annotations

import hashlib
import os

from hums_runtime.parameters import Param
from hums_sensors.sensors import sensor_set_from_params

NODE_NAME = "hums_mmae"
# core/gust.py's SIGMA_RANGE_M_S and LENGTH_RANGE_M, written out: the launcher validates the
# parameters without importing the estimator core (docs/architecture.md, start-up);
# tests/ros/test_params.py checks they are the same
GUST_SIGMA_RANGE = (1e-3, 5.0)
GUST_LENGTH_RANGE = (3.0, 600.0)

PARAMS = (
    Param("sensors", ["tip"], "sensor groups the bank uses", choices=("tip", "hub", "accel")),
    Param("tip_sigma", 1e-3, "tip response noise sigma the filters assume (m and rad)",
          lambda v: 0 < v < 1, "0 < sigma < 1"),
    Param("hub_sigma", 1000.0, "hub load noise sigma the filters assume (N and N m)",
          lambda v: v > 0, "> 0"),
    Param("accel_sigma_g", 0.007, "accelerometer noise sigma the filters assume (g)",
          lambda v: v > 0, "> 0"),
    Param("hypotheses", "level", "damage of the four damaged hypotheses: 'level' (bank damage "
          "level below) or 'case3' (study case 3/4 severities)", choices=("level", "case3")),
    Param("level", 3, "bank damage level k: every damaged hypothesis takes its k-th level",
          lambda v: 1 <= v <= 5, "1..5"),
    Param("samples_per_rev", 128, "samples per revolution N (must match the tacho)",
          lambda v: 32 <= v <= 512, "32..512"),
    Param("revs_per_run", 5, "revolutions per single run (must match the tacho)",
          lambda v: 1 <= v <= 100, "1..100"),
    Param("p_min", 5e-4, "lower bound of every hypothesis probability (E9); 0 = plain "
          "recursion", lambda v: 0 <= v < 0.2, "0 <= p_min < 1/J"),
    Param("gains", "periodic", "filter gains: cached periodic steady state or the "
          "time-varying Riccati recursion", choices=("periodic", "riccati")),
    Param("process_noise_scale", 1.0, "filters' process noise relative to the truth's",
          lambda v: v > 0, "> 0"),
    Param("discretization", "zoh", "filter model discretization: exact zero-order hold or the "
          "first-order forms (E4, E5)",
          choices=("zoh", "first_order")),
    Param("sensor_timeout_s", 0.5, "a stream silent this long is treated as missing; an "
          "incomplete sample is processed after this long (wall clock s)",
          lambda v: 0.01 <= v <= 60, "0.01..60"),
    Param("intake_period_s", 0.02, "how the sensor streams are read: > 0 = every stream's "
          "queue taken every this many seconds (the default: a wake-up per period, not per "
          "sample; a sample waits up to one period, a ninth of a revolution at 1x; 20 ms: "
          "0.79-0.91 of the 10 ms intake's CPU; docs/mmae.md 'The MMAE node's cost'); 0 = a wake-up per "
          "sample (the sample's last stream executed, the others taken with it: the lowest "
          "latency, more CPU); at most sensor_timeout_s / 5",
          lambda v: v == 0 or 0.0005 <= v <= 0.1, "0 or 0.0005..0.1"),
    Param("wait_for_tacho", False, "hold each revolution's samples until its own tacho pulse "
          "arrives (else the phase is extrapolated from the last pulse and checked when the "
          "pulse comes: no latency from a late pulse)"),
    Param("max_pending", 4096, "samples buffered while waiting for their streams or tacho "
          "(a stream that is only behind, its messages still queued, is waited for beyond it, "
          "up to 10 x sensor_timeout_s)",
          lambda v: 8 <= v <= 100000, "8..100000"),
    Param("max_stamp_ahead_runs", 2.0, "a stamp more than this many single runs ahead of the "
          "latest tacho pulse / processed sample (plus the node-clock time since, at the "
          "stamps' measured rate) is implausible: dropped, moves nothing",
          lambda v: 0.5 <= v <= 1000, "0.5..1000"),
    Param("min_subscribers", 0, "before subscribing to the sensors, wait until every output "
          "topic has this many subscribers (the recorder: 1)", lambda v: v >= 0, ">= 0"),
    Param("discovery_timeout_s", 30.0, "give up (exit 3) when the output subscribers are not "
          "there after this long", lambda v: v > 0, "> 0"),
    Param("publish_probabilities", True, "publish /hums/mmae/probabilities every sample"),
    Param("probabilities_every", 1, "publish /hums/mmae/probabilities for every k-th sample of a "
          "run only (sample % k == 0; 1: every sample, the topic's contract); the bank, the "
          "per-revolution decisions and the diagnostics still take every sample",
          lambda v: 1 <= v <= 1024, "1..1024"),
    Param("rotor_params_path", "", "rotor parameters YAML of the filter models; empty = "
          "default"),
    Param("known_inputs", "none", "E16: 'rotor_speed' = the filters take the tacho-measured "
          "rotor-speed deviation from the flight's regime speed and its rate as known inputs "
          "(the calibration must be made for such a bank; every sample waits for its own "
          "revolution's tacho pulse, and a sample whose pulse is lost is rejected "
          "'input_missing'); 'none' = the filters assume the design speed",
          choices=("none", "rotor_speed")),
    Param("speed_source", "sample_clock", "with known_inputs rotor_speed: the speed and its "
          "rate from the phase-locked sample clock (N / 8-sample blocks, little lag) or the 1/rev "
          "tacho pulses (docs/method.md 2.1)", choices=("sample_clock", "tacho")),
    Param("regime_time_constant_s", 10.0, "with known_inputs rotor_speed: time constant of the "
          "flight's regime speed, the exponential average of the revolution speeds the input is "
          "the deviation from (s)", lambda v: 0.5 <= v <= 3600, "0.5..3600"),
    Param("gust_model", "none", "E17/E18: 'dryden' = every filter is augmented with the gust's "
          "shaping states (the Dryden vertical gust and the disk's fore-aft slope, docs/method.md "
          "2.2), of intensity gust_sigma_w and scale gust_length_m; 'none' = gusts are white "
          "held loads (the paper's filters)", choices=("none", "dryden")),
    Param("gust_sigma_w", 0.0, "with gust_model dryden: the gust's vertical intensity sigma_w "
          "(m/s); 0 = the one the calibration learnt (calibration_path, made with --gust-model "
          "dryden); set together with gust_length_m",
          lambda v: v == 0 or GUST_SIGMA_RANGE[0] <= v <= GUST_SIGMA_RANGE[1],
          f"0 or {GUST_SIGMA_RANGE[0]:g}..{GUST_SIGMA_RANGE[1]:g}"),
    Param("gust_length_m", 0.0, "with gust_model dryden: the gust's Dryden scale L_w (m); 0 = "
          "the calibration's; set together with gust_sigma_w",
          lambda v: v == 0 or GUST_LENGTH_RANGE[0] <= v <= GUST_LENGTH_RANGE[1],
          f"0 or {GUST_LENGTH_RANGE[0]:g}..{GUST_LENGTH_RANGE[1]:g}"),
    Param("warm_start_revs", 0, "E30 (needs known_inputs rotor_speed and a calibration made "
          "with the same value): each run's filters start from their model's forced response "
          "to the tacho-measured rotor speed of this many revolutions before the run; the "
          "flight's first run has no history and starts from x0 (a 'warm start' diagnostic), "
          "a run with less history than this from rest at the flight's first pulse; 0 = every "
          "run from x0, the paper's start; at most the 160 revolutions of tacho history the "
          "node keeps", lambda v: 0 <= v <= 160, "0..160"),
    Param("decision", "argmax", "the single run's verdict (the final decision): 'argmax' = "
          "E11 on the last revolution's fitness (the paper's); 'evidence' = E31, the run's "
          "evidence ratios standardised by the healthy statistics the calibration learnt "
          "(hums calibrate --decision evidence) and thresholded at design_p_fa; "
          "'innovation_tsa' = E37, the largest projection of the time-synchronous average of "
          "the baseline filter's whitened innovations over the run (E36, kept as a running sum "
          "per phase and channel) on the faults' signatures, against the threshold the "
          "calibration learnt (hums calibrate --decision innovation_tsa), the nearest signature "
          "named; a run whose average misses a phase is decided by E31 when every accepted sample "
          "had every channel, else (a sensor lost for the run) not decided: its final decision "
          "flagged 'incomplete_innovation_average'; both counted on /diagnostics ('innovation "
          "average'); the other revolutions' decisions stay E11", choices=("argmax", "evidence", "innovation_tsa")),
    Param("design_p_fa", 0.05, "with decision evidence: the single run's design false-alarm "
          "probability of E31's threshold; with innovation_tsa: must be the p_FA the "
          "calibration learnt E37's threshold at", lambda v: 0 < v < 1, "0 < p < 1"),
    Param("calibration_path", "", "calibrated baseline JSON from `hums calibrate` (the "
          "aircraft's own healthy output and noise scales, docs/calibration.md); empty = the "
          "nominal model", lambda v: v == "" or os.path.isfile(v),
          "empty or an existing calibration file"),
    Param("diagnostics_period_s", 1.0, "period of the /diagnostics status (s)",
          lambda v: 0.05 <= v <= 60, "0.05..60"),
    Param("diagnostics_window_s", 10.0, "input validation / tacho extrapolation are WARN while "
          "they happened within this many seconds (the totals stay in the values)",
          lambda v: 1.0 <= v <= 3600, "1..3600"),
    Param("summary_path", "", "JSON written at exit: counts, rejections, latency"),
    Param("timing_path", "", "latency audit: .npy written at exit with, per sample, its stamp "
          "and the wall times (ns) it was complete here and its probabilities were "
          "published; empty: none"),
    # issue 31: the severity of a run's fault with its 90 % interval (E21-E23) on
    # /hums/mmae/severity, the ground station's trend input (nodes/severity_worker.py)
    Param("severity_estimates", "identified", "after each run's final decision, the severity "
          "with a 90 % interval of: the identified fault ('identified'; none for a healthy "
          "run), every fault of the bank ('all': the ground station's trend of every fault) or "
          "none ('none'); computed on a background thread (docs/method.md 4.2)",
          choices=("identified", "all", "none")),
    Param("aircraft", "", "tail number written into every severity estimate (empty: unnamed; "
          "the ground station keys its trends by it)", lambda v: "/" not in v, "no '/'"),
    Param("flight_hours", -1.0, "the aircraft's airframe hours at this flight's start (its hour "
          "meter): each severity estimate carries it plus the flight's elapsed time, the "
          "trend's time axis; < 0 = not known (the ground station counts the flights' recorded "
          "time instead)", lambda v: v < 0 or v <= 1e6, "< 0 or 0..1e6"),
    # issue 32: a fault's onset within a run (core/onset.py, E28, E29), on /hums/mmae/onset
    Param("onset_threshold", 0.0, "threshold h (nats) of the per-run CUSUM of each fault's "
          "revolution log-likelihood ratio against the baseline (E28); an alarm publishes the "
          "fault's estimated onset revolution (E29) with the decision, the run's severity is "
          "estimated from the onset on and the ground station counts the run as damaged from "
          "it; design h for a false-alarm rate per flight hour with core/onset.py "
          "design_threshold; 0 = no onset detection", lambda v: v == 0 or 0.5 <= v <= 1e4,
          "0 or 0.5..1e4"),
    Param("onset_drift", 0.0, "drift delta (nats per revolution) of the onset CUSUM (E28); 0: "
          "the plain likelihood-ratio CUSUM", lambda v: 0 <= v <= 1e4, "0..1e4"),
)


# the batched intake's period against the silence timeout: a stream is silent after
# sensor_timeout_s without a message, and with the batched intake its messages arrive only at
# the intake's ticks, so the timeout must hold several periods for a sample waiting up to a
# period (plus a late tick on a loaded machine) never to read as a silent, STALE stream
INTAKE_PERIODS_PER_TIMEOUT = 5


def intake_error(p) -> str | None:
    """Why intake_period_s and sensor_timeout_s do not go together, or None."""
    period, timeout = p["intake_period_s"], p["sensor_timeout_s"]
    if period * INTAKE_PERIODS_PER_TIMEOUT > timeout:
        return (f"parameter 'intake_period_s' = {period:g} s must be at most sensor_timeout_s / "
                f"{INTAKE_PERIODS_PER_TIMEOUT} = {timeout / INTAKE_PERIODS_PER_TIMEOUT:g} s (a "
                "stream's messages arrive only at the intake's ticks; a longer period would "
                "read as the stream's silence)")
    return None


def bank_setup(p):
    """hums_mmae.core.bank_setup.BankSetup from the node parameters (also used by analyze/bench)."""
    from hums_mmae.core.bank_setup import BankSetup

    severities = None
    if p.get("hypotheses", "level") == "case3":
        from hums_truth.rigid.faults import CASE3_SEVERITY

        severities = dict(CASE3_SEVERITY)
    return BankSetup(sensors=sensor_set_from_params(p), level=None if severities else p["level"],
          severities=severities, samples_per_rev=p["samples_per_rev"],
          p_min=p["p_min"], process_noise_scale=p["process_noise_scale"],
          discretization=p["discretization"],
          params_path=p.get("rotor_params_path") or None,
          calibration_path=p.get("calibration_path") or None,
          known_inputs=p.get("known_inputs", "none"),
          speed_source=p.get("speed_source", "sample_clock"),
          regime_time_constant_s=float(p.get("regime_time_constant_s", 10.0)),
          # E18: the gust's shaping states; 0 (or absent: a bag recorded before) = the
          # calibration's learnt intensity and scale
          gust_model=p.get("gust_model", "none"),
          gust_sigma_w=float(p["gust_sigma_w"]) if p.get("gust_sigma_w") else None,
          gust_length_m=float(p["gust_length_m"]) if p.get("gust_length_m") else None,
          # E30, E31 (absent: a bag recorded before them, the paper's start and E11)
          warm_start_revs=int(p.get("warm_start_revs", 0)),
          decision=p.get("decision", "argmax"),
          design_p_fa=float(p.get("design_p_fa", 0.05)))


def file_sha256(path: str) -> str:
    """Content hash of a file (the calibration a bag was recorded with); "" for no file."""
    if not path:
        return ""
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]
