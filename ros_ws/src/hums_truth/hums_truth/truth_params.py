"""Parameters of the truth node (rclpy-free: `hums fly` checks a flight's parameters before it
starts any node, without importing the node and its simulator). Documented, with their
defaults, in config/truth.params.yaml (checked against ``PARAMS`` by the tests)."""

from __future__ import annotations

import math

from hums_runtime.parameters import Param
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS
from hums_truth.fidelity import EFFECTS, PRESETS, is_truth_spec
from hums_truth.record import TACHO_HISTORY_REVS
from hums_truth.run_source import PRIORITIES

NODE_NAME = "hums_truth"
FAULT_CHOICES = ("none", "pitch_link", "lag_damper", "pitch_bearing", "moisture")
SENSOR_CHOICES = ("tip", "hub", "accel")
STREAM_CHOICES = ("", "tip", "hub", "accel_pilot_seat", "accel_wing_tip", "accel_hub", "tacho",
                  "flight_state")

PARAMS = (
    Param("fault", "none", "true fault flown", choices=FAULT_CHOICES),
    Param("level", 3, "damage level of the fault (the spec's table, 1-based)",
          lambda v: 1 <= v <= 5, "1..5"),
    Param("severity", -1.0, "fault severity given directly (fraction or factor); < 0: use "
          "level", lambda v: v < 0 or (math.isfinite(v) and v > 0), "< 0 or > 0"),
    Param("faulty_blade", 0, "blade with the fault (0 = blade 1)", lambda v: v in (0, 1), "0 or 1"),
    Param("onset_s", -1.0, "the fault starts this long after each run's first sample (s; "
          "before it the blade is undamaged, rigid/onset.py); < 0: damaged from the first "
          "sample", lambda v: math.isfinite(v), "finite (< 0: none)"),
    Param("onset_ramp_s", 0.0, "the fault's change rises over this long from the onset, in "
          "one-revolution steps; 0: a step", lambda v: math.isfinite(v) and v >= 0, ">= 0"),
    Param("sensors", ["tip"], "sensor groups published", choices=SENSOR_CHOICES),
    Param("tip_sigma", 1e-3, "tip response noise sigma (m and rad)",
          lambda v: 0 < v < 1, "0 < sigma < 1"),
    Param("hub_sigma", 1000.0, "hub load noise sigma (N and N m)", lambda v: v > 0, "> 0"),
    Param("accel_sigma_g", 0.007, "accelerometer noise sigma (g)", lambda v: v > 0, "> 0"),
    Param("samples_per_rev", 128, "samples per revolution N", lambda v: 32 <= v <= 512,
          "32..512"),
    Param("revs_per_run", DEFAULT_RUN_REVS, "revolutions per single run",
          lambda v: 1 <= v <= MAX_RUN_REVS, f"1..{MAX_RUN_REVS}"),
    Param("n_runs", 10, "single runs to fly; 0 = until stopped", lambda v: v >= 0, ">= 0"),
    Param("seed", 0, "noise seed of the flight (run r uses SeedSequence([seed, r]))",
          lambda v: v >= 0, ">= 0"),
    Param("scatter", 0.0, "blade-to-blade parameter scatter (fraction)",
          lambda v: 0.0 <= v <= 0.2, "0..0.2"),
    Param("truth", "ideal", "truth fidelity: ideal (the filters' own model), realistic (every "
          "effect) or effect names, comma separated (magnitudes: truth_fidelity in the rotor "
          "parameters, docs/rotor.md)",
          is_truth_spec, f"a preset ({', '.join(PRESETS)}) or of {', '.join(EFFECTS)}"),
    Param("aircraft", 0, "seed of the as-built aircraft a non-ideal truth flies (tolerances, "
          "sensor calibration, flight conditions)", lambda v: v >= 0, ">= 0"),
    Param("real_time_factor", 1.0, "1 = paced by the wall clock, larger = faster",
          lambda v: 0.01 <= v <= 1000.0, "0.01..1000"),
    Param("batch_runs", 8, "runs simulated per batch, ahead of publishing",
          lambda v: 1 <= v <= 200, "1..200"),
    Param("simulation_priority", "auto", "CPU scheduling of the simulation worker in flight: "
          "idle = SCHED_IDLE (only CPU time nobody else wants), batch = SCHED_BATCH nice 10, "
          "auto = idle when the first batch shows the simulation needs at most a tenth of a "
          "core at the flight's real-time factor, else batch", choices=PRIORITIES),
    Param("t0_ns", 0, "stamp of the first sample (ns); 0 = the wall clock at the start",
          lambda v: v >= 0, ">= 0"),
    Param("pre_roll_tacho_revs", TACHO_HISTORY_REVS, "tacho pulses published before the "
          "flight's first sample: the last revolutions of the rotor's history before run 0 (a "
          "HUMS's tacho runs before any acquisition), so the MMAE node has the measured rotor "
          "speed (E16) from sample 0 and its warm start (E30) a history; the Monte Carlo's "
          "record has the same history (TACHO_HISTORY_REVS); 0: the flight's tacho starts with "
          "run 0 (its first revolution without a rotor speed)",
          lambda v: 0 <= v <= TACHO_HISTORY_REVS, f"0..{TACHO_HISTORY_REVS}"),
    Param("min_subscribers", 0, "wait until every sensor and tacho topic has this many "
          "subscribers before flying (e.g. MMAE node + recorder = 2)", lambda v: v >= 0, ">= 0"),
    Param("discovery_timeout_s", 30.0, "give up (exit 3) when the subscribers are not there "
          "after this long", lambda v: v > 0, "> 0"),
    Param("discovery_settle_s", 0.2, "after the subscribers are matched, wait this long before "
          "the first sample: Fast DDS matches the two ends of a topic separately, and samples "
          "sent before a reader has matched the writer arrive only by the reliability repair "
          "(0.27-0.36 s late with the default discovery timing; with the loopback profile's "
          "fast announcements 0.2 s was clean in 4 of 4 flights, docs/ros.md)",
          lambda v: 0 <= v <= 10, "0..10"),
    Param("mute_streams", [""], "fault injection: streams never published (a silent sensor), "
          "e.g. ['hub']", choices=STREAM_CHOICES),
    Param("mute_from_run", 0, "fault injection: the muting starts at this run",
          lambda v: v >= 0, ">= 0"),
    Param("rotor_params_path", "", "rotor parameters YAML; empty = the package default"),
    Param("diagnostics_period_s", 1.0, "period of the /diagnostics status (s)",
          lambda v: 0.05 <= v <= 60, "0.05..60"),
    Param("summary_path", "", "JSON written at exit: per-topic published counts, lateness"),
    Param("timing_path", "", "latency audit: .npy written at exit with, per sample, its stamp "
          "and the wall times (ns) it was due and its last message was published; empty: "
          "none"),
)


def fault_onset(p, rotor_speed: float):
    """The FaultOnset of parameters p (hums_truth.rigid.onset), or None (onset_s < 0); checks it
    against the run's length and the fault (ParameterError naming the parameters)."""
    from hums_runtime.parameters import ParameterError
    from hums_truth.rigid.onset import FaultOnset

    if p["onset_s"] < 0:
        if p["onset_ramp_s"] > 0:
            raise ParameterError("parameter 'onset_ramp_s': a ramp needs an onset (onset_s >= 0)")
        return None
    if p["fault"] == "none":
        raise ParameterError("parameters 'onset_s' and 'fault': an onset needs a fault")
    run_s = p["revs_per_run"] * 2.0 * math.pi / rotor_speed
    if p["onset_s"] >= run_s:
        raise ParameterError(f"parameter 'onset_s': {p['onset_s']:g} s is not before the run's "
                             f"end ({run_s:g} s, revs_per_run {p['revs_per_run']})")
    return FaultOnset(float(p["onset_s"]), float(p["onset_ramp_s"]))
