# MMAE node (hums_mmae.mmae_node): sensor topics + tacho -> filter bank -> probabilities / decisions.
# The noise sigmas are what the filters assume (match the truth's for a consistent bank).
# Every parameter is declared with this default and validated once at start-up.
# Regenerate after changing PARAMS: see docs/ros.md (tests/ros/test_params.py checks it).
hums_mmae:
  ros__parameters:
    # sensor groups the bank uses one of ['tip', 'hub', 'accel']
    sensors: ["tip"]
    # tip response noise sigma the filters assume (m and rad) [0 < sigma < 1]
    tip_sigma: 0.001
    # hub load noise sigma the filters assume (N and N m) [> 0]
    hub_sigma: 1000.0
    # accelerometer noise sigma the filters assume (g) [> 0]
    accel_sigma_g: 0.007
    # damage of the four damaged hypotheses: 'level' (bank damage level below) or 'case3' (study case 3/4 severities) one of ['level', 'case3']
    hypotheses: "level"
    # bank damage level k: every damaged hypothesis takes its k-th level [1..5]
    level: 3
    # samples per revolution N (must match the tacho) [32..512]
    samples_per_rev: 128
    # revolutions per single run (must match the tacho) [1..100]
    revs_per_run: 5
    # lower bound of every hypothesis probability (E9); 0 = plain recursion [0 <= p_min < 1/J]
    p_min: 0.0005
    # filter gains: cached periodic steady state or the time-varying Riccati recursion one of ['periodic', 'riccati']
    gains: "periodic"
    # filters' process noise relative to the truth's [> 0]
    process_noise_scale: 1.0
    # filter model discretization: exact zero-order hold or the first-order forms (E4, E5) one of ['zoh', 'first_order']
    discretization: "zoh"
    # a stream silent this long is treated as missing; an incomplete sample is processed after this long (wall clock s) [0.01..60]
    sensor_timeout_s: 0.5
    # how the sensor streams are read: > 0 = every stream's queue taken every this many seconds (the default: a wake-up per period, not per sample; a sample waits up to one period, a ninth of a revolution at 1x; 20 ms: 0.79-0.91 of the 10 ms intake's CPU; docs/mmae.md 'The MMAE node's cost'); 0 = a wake-up per sample (the sample's last stream executed, the others taken with it: the lowest latency, more CPU); at most sensor_timeout_s / 5 [0 or 0.0005..0.1]
    intake_period_s: 0.02
    # hold each revolution's samples until its own tacho pulse arrives (else the phase is extrapolated from the last pulse and checked when the pulse comes: no latency from a late pulse)
    wait_for_tacho: false
    # samples buffered while waiting for their streams or tacho (a stream that is only behind, its messages still queued, is waited for beyond it, up to 10 x sensor_timeout_s) [8..100000]
    max_pending: 4096
    # a stamp more than this many single runs ahead of the latest tacho pulse / processed sample (plus the node-clock time since, at the stamps' measured rate) is implausible: dropped, moves nothing [0.5..1000]
    max_stamp_ahead_runs: 2.0
    # before subscribing to the sensors, wait until every output topic has this many subscribers (the recorder: 1) [>= 0]
    min_subscribers: 0
    # give up (exit 3) when the output subscribers are not there after this long [> 0]
    discovery_timeout_s: 30.0
    # publish /hums/mmae/probabilities every sample
    publish_probabilities: true
    # publish /hums/mmae/probabilities for every k-th sample of a run only (sample % k == 0; 1: every sample, the topic's contract); the bank, the per-revolution decisions and the diagnostics still take every sample [1..1024]
    probabilities_every: 1
    # rotor parameters YAML of the filter models; empty = default
    rotor_params_path: ""
    # E16: 'rotor_speed' = the filters take the tacho-measured rotor-speed deviation from the flight's regime speed and its rate as known inputs (the calibration must be made for such a bank; every sample waits for its own revolution's tacho pulse, and a sample whose pulse is lost is rejected 'input_missing'); 'none' = the filters assume the design speed one of ['none', 'rotor_speed']
    known_inputs: "none"
    # with known_inputs rotor_speed: the speed and its rate from the phase-locked sample clock (N / 8-sample blocks, little lag) or the 1/rev tacho pulses (docs/method.md 2.1) one of ['sample_clock', 'tacho']
    speed_source: "sample_clock"
    # with known_inputs rotor_speed: time constant of the flight's regime speed, the exponential average of the revolution speeds the input is the deviation from (s) [0.5..3600]
    regime_time_constant_s: 10.0
    # E17/E18: 'dryden' = every filter is augmented with the gust's shaping states (the Dryden vertical gust and the disk's fore-aft slope, docs/method.md 2.2), of intensity gust_sigma_w and scale gust_length_m; 'none' = gusts are white held loads (the paper's filters) one of ['none', 'dryden']
    gust_model: "none"
    # with gust_model dryden: the gust's vertical intensity sigma_w (m/s); 0 = the one the calibration learnt (calibration_path, made with --gust-model dryden); set together with gust_length_m [0 or 0.001..5]
    gust_sigma_w: 0.0
    # with gust_model dryden: the gust's Dryden scale L_w (m); 0 = the calibration's; set together with gust_sigma_w [0 or 3..600]
    gust_length_m: 0.0
    # E30 (needs known_inputs rotor_speed and a calibration made with the same value): each run's filters start from their model's forced response to the tacho-measured rotor speed of this many revolutions before the run; the flight's first run has no history and starts from x0 (a 'warm start' diagnostic), a run with less history than this from rest at the flight's first pulse; 0 = every run from x0, the paper's start; at most the 160 revolutions of tacho history the node keeps [0..160]
    warm_start_revs: 0
    # the single run's verdict (the final decision): 'argmax' = E11 on the last revolution's fitness (the paper's); 'evidence' = E31, the run's evidence ratios standardised by the healthy statistics the calibration learnt (hums calibrate --decision evidence) and thresholded at design_p_fa; 'innovation_tsa' = E37, the largest projection of the time-synchronous average of the baseline filter's whitened innovations over the run (E36, kept as a running sum per phase and channel) on the faults' signatures, against the threshold the calibration learnt (hums calibrate --decision innovation_tsa), the nearest signature named; a run whose average misses a phase is decided by E31 when every accepted sample had every channel, else (a sensor lost for the run) not decided: its final decision flagged 'incomplete_innovation_average'; both counted on /diagnostics ('innovation average'); the other revolutions' decisions stay E11 one of ['argmax', 'evidence', 'innovation_tsa']
    decision: "argmax"
    # with decision evidence: the single run's design false-alarm probability of E31's threshold; with innovation_tsa: must be the p_FA the calibration learnt E37's threshold at [0 < p < 1]
    design_p_fa: 0.05
    # calibrated baseline JSON from `hums calibrate` (the aircraft's own healthy output and noise scales, docs/calibration.md); empty = the nominal model [empty or an existing calibration file]
    calibration_path: ""
    # period of the /diagnostics status (s) [0.05..60]
    diagnostics_period_s: 1.0
    # input validation / tacho extrapolation are WARN while they happened within this many seconds (the totals stay in the values) [1..3600]
    diagnostics_window_s: 10.0
    # JSON written at exit: counts, rejections, latency
    summary_path: ""
    # latency audit: .npy written at exit with, per sample, its stamp and the wall times (ns) it was complete here and its probabilities were published; empty: none
    timing_path: ""
    # after each run's final decision, the severity with a 90 % interval of: the identified fault ('identified'; none for a healthy run), every fault of the bank ('all': the ground station's trend of every fault) or none ('none'); computed on a background thread (docs/method.md 4.2) one of ['identified', 'all', 'none']
    severity_estimates: "identified"
    # tail number written into every severity estimate (empty: unnamed; the ground station keys its trends by it) [no '/']
    aircraft: ""
    # the aircraft's airframe hours at this flight's start (its hour meter): each severity estimate carries it plus the flight's elapsed time, the trend's time axis; < 0 = not known (the ground station counts the flights' recorded time instead) [< 0 or 0..1e6]
    flight_hours: -1.0
    # threshold h (nats) of the per-run CUSUM of each fault's revolution log-likelihood ratio against the baseline (E28); an alarm publishes the fault's estimated onset revolution (E29) with the decision, the run's severity is estimated from the onset on and the ground station counts the run as damaged from it; design h for a false-alarm rate per flight hour with core/onset.py design_threshold; 0 = no onset detection [0 or 0.5..1e4]
    onset_threshold: 0.0
    # drift delta (nats per revolution) of the onset CUSUM (E28); 0: the plain likelihood-ratio CUSUM [0..1e4]
    onset_drift: 0.0
