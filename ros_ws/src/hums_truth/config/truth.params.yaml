# Truth node (hums_truth.truth_node): flies the nonlinear rotor truth and publishes every sample.
# Units: SI (m, rad, N, N m); accelerometer noise in g. Every parameter is declared with this default
# and validated once at start-up (a bad value stops the node with exit code 2 naming the parameter).
# Regenerate after changing PARAMS: see docs/ros.md (tests/ros/test_params.py checks it).
hums_truth:
  ros__parameters:
    # true fault flown one of ['none', 'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture']
    fault: "none"
    # damage level of the fault (the spec's table, 1-based) [1..5]
    level: 3
    # fault severity given directly (fraction or factor); < 0: use level [< 0 or > 0]
    severity: -1.0
    # blade with the fault (0 = blade 1) [0 or 1]
    faulty_blade: 0
    # the fault starts this long after each run's first sample (s; before it the blade is undamaged, rigid/onset.py); < 0: damaged from the first sample [finite (< 0: none)]
    onset_s: -1.0
    # the fault's change rises over this long from the onset, in one-revolution steps; 0: a step [>= 0]
    onset_ramp_s: 0.0
    # sensor groups published one of ['tip', 'hub', 'accel']
    sensors: ["tip"]
    # tip response noise sigma (m and rad) [0 < sigma < 1]
    tip_sigma: 0.001
    # hub load noise sigma (N and N m) [> 0]
    hub_sigma: 1000.0
    # accelerometer noise sigma (g) [> 0]
    accel_sigma_g: 0.007
    # samples per revolution N [32..512]
    samples_per_rev: 128
    # revolutions per single run [1..100]
    revs_per_run: 5
    # single runs to fly; 0 = until stopped [>= 0]
    n_runs: 10
    # noise seed of the flight (run r uses SeedSequence([seed, r])) [>= 0]
    seed: 0
    # blade-to-blade parameter scatter (fraction) [0..0.2]
    scatter: 0.0
    # truth fidelity: ideal (the filters' own model), realistic (every effect) or effect names, comma separated (magnitudes: truth_fidelity in the rotor parameters, docs/rotor.md) [ideal, realistic or of dynamic_inflow, tolerances, damper_temperature, rotor_speed, turbulence, sensors, flight_condition, severity_spread]
    truth: "ideal"
    # seed of the as-built aircraft a non-ideal truth flies (tolerances, sensor calibration, flight conditions) [>= 0]
    aircraft: 0
    # 1 = paced by the wall clock, larger = faster [0.01..1000]
    real_time_factor: 1.0
    # runs simulated per batch, ahead of publishing [1..200]
    batch_runs: 8
    # CPU scheduling of the simulation worker in flight: idle = SCHED_IDLE (only CPU time nobody else wants), batch = SCHED_BATCH nice 10, auto = idle when the first batch shows the simulation needs at most a tenth of a core at the flight's real-time factor, else batch one of ['auto', 'idle', 'batch']
    simulation_priority: "auto"
    # stamp of the first sample (ns); 0 = the wall clock at the start [>= 0]
    t0_ns: 0
    # tacho pulses published before the flight's first sample: the last revolutions of the rotor's history before run 0 (a HUMS's tacho runs before any acquisition), so the MMAE node has the measured rotor speed (E16) from sample 0 and its warm start (E30) a history; the Monte Carlo's record has the same history (TACHO_HISTORY_REVS); 0: the flight's tacho starts with run 0 (its first revolution without a rotor speed) [0..160]
    pre_roll_tacho_revs: 160
    # wait until every sensor and tacho topic has this many subscribers before flying (e.g. MMAE node + recorder = 2) [>= 0]
    min_subscribers: 0
    # give up (exit 3) when the subscribers are not there after this long [> 0]
    discovery_timeout_s: 30.0
    # after the subscribers are matched, wait this long before the first sample: Fast DDS matches the two ends of a topic separately, and samples sent before a reader has matched the writer arrive only by the reliability repair (0.27-0.36 s late with the default discovery timing; with the loopback profile's fast announcements 0.2 s was clean in 4 of 4 flights, docs/ros.md) [0..10]
    discovery_settle_s: 0.2
    # fault injection: streams never published (a silent sensor), e.g. ['hub'] one of ['', 'tip', 'hub', 'accel_pilot_seat', 'accel_wing_tip', 'accel_hub', 'tacho', 'flight_state']
    mute_streams: [""]
    # fault injection: the muting starts at this run [>= 0]
    mute_from_run: 0
    # rotor parameters YAML; empty = the package default
    rotor_params_path: ""
    # period of the /diagnostics status (s) [0.05..60]
    diagnostics_period_s: 1.0
    # JSON written at exit: per-topic published counts, lateness
    summary_path: ""
    # latency audit: .npy written at exit with, per sample, its stamp and the wall times (ns) it was due and its last message was published; empty: none
    timing_path: ""
