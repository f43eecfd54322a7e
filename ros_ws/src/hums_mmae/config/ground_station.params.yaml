# Ground-station node (hums_mmae.ground_station_node): final single-run decisions or per-run evidence -> the verdict (sequential / identity / N-of-n_D)
# (E12, E13, E19, E20), runs kept in an SQLite store. Every parameter is declared with this default and
# validated once at start-up.
# Regenerate after changing PARAMS: see docs/ros.md (tests/ros/test_params.py checks it).
hums_ground_station:
  ros__parameters:
    # experiment name: runs are counted per experiment in the store; a new name starts a new count [non-empty]
    experiment: "default"
    # tail number of the aircraft whose runs these are: several aircraft share one store, each keyed apart (empty: the store's unnamed aircraft) [no '/']
    aircraft: ""
    # namespaces of the aircraft this ground station serves, e.g. ['heli1', 'heli2']: each one's decisions or evidence read from /<ns>/hums/mmae/..., its verdict published on /<ns>/hums/ground_station/verdict, its runs keyed by the namespace in the store (aircraft must then be empty); [''] = the one aircraft of the node's own namespace ['' alone, or distinct ROS namespaces]
    fleet: [""]
    # SQLite store; empty = ground_station.sqlite in $HUMS_DATA_DIR (default ./bags); a postgresql:// URL: a PostgreSQL store (a fleet server, psycopg)
    db_path: ""
    # db_path may be an existing empty file: start a new store in it (else an empty or foreign file is an error naming it)
    new_store: false
    # how runs become a verdict (docs/method.md 6): sequential = Wald's test per fault on each run's evidence (E19, E20) with the learnt distributions of a verdict design (design_file); identity = an N-of-n_D count per fault of the runs naming it (the design's confusion matrix); n_of_nd = the paper's count of detections (E12, E13) one of ['sequential', 'identity', 'n_of_nd']
    verdict_mode: "sequential"
    # the verdict's design: for sequential / identity a verdict design (hums study sequential: design_<bank>.json); for n_of_nd a Monte-Carlo result JSON (or a hums calibrate file with its Monte Carlo) giving single-run p_fa / p_d; empty = the p_fa / p_d parameters (n_of_nd only)
    design_file: ""
    # n_of_nd: damaged cell of the design file whose p_d is used; empty = the smallest p_d of all damaged cells
    design_fault: ""
    # sequential / identity: design probability of a false verdict (a healthy aircraft declared faulty; alpha / (J - 1) per fault) [0 < alpha < 0.5]
    alpha: 0.01
    # sequential / identity: design probability of missing a fault [0 < beta < 0.5]
    beta: 0.01
    # sequential: runs after which an undecided test stops (undecided) [>= 1]
    max_runs: 100
    # revolutions of the single runs whose final decisions are counted (the MMAE node's revs_per_run); a final decision of another revolution, or a design file of runs of another length, is refused [1..100]
    revs_per_run: 5
    # n_of_nd: single-run false-alarm probability (when no design file) [0..1]
    p_fa: 0.05
    # n_of_nd: single-run detection probability (when no design file) [0..1]
    p_d: 0.9
    # required experiment false-alarm probability P_FA (E12) [0 < P_FA < 1]
    target_p_fa: 0.05
    # required experiment detection probability P_D (E13) [0 < P_D < 1]
    target_p_d: 0.95
    # N given directly (with n_detect); 0 = design it [>= 0]
    n_runs: 0
    # n_D given directly (with n_runs); 0 = design it [>= 0]
    n_detect: 0
    # declare the verdict as soon as further runs cannot change it
    stop_early: true
    # before subscribing to decisions, wait until the verdict topic has this many subscribers (the recorder: 1) [>= 0]
    min_subscribers: 0
    # give up (exit 3) when the verdict subscribers are not there after this long [> 0]
    discovery_timeout_s: 30.0
    # period of the /diagnostics status (s) [0.05..60]
    diagnostics_period_s: 1.0
    # JSON written at exit: verdict and counted runs
    summary_path: ""
    # pitch-link stiffness loss (%) at which the pitch link must be replaced: the advisory's limit [0 < loss < 95]
    limit_pitch_link: 30.0
    # lag-damping loss (%) at which the lag damper must be replaced [0 < loss < 95]
    limit_lag_damper: 68.0
    # pitch-bearing friction (pitch damping) factor at which the bearing must be replaced [> 1]
    limit_pitch_bearing: 8.0
    # blade mass increase by moisture (%) at which the blade must be dried or replaced [0 < increase < 100]
    limit_moisture: 4.0
    # an advisory is raised when the median predicted flight hours to a fault's limit are within this many hours (E26) [0..1e5]
    trend_horizon_h: 70.0
    # ... and the trend's probability that the fault grows is at least this (E26) [0.5 <= p < 1]
    trend_growth_probability: 0.99
    # no advisory before a fault has this many flights' estimates [1..1000]
    trend_min_flights: 5
    # the trend's model: hinge (flat flights, then growth from an estimated onset, E32-E33) or line (one level-and-slope line from the first flight, E24 alone; it lags a fault's growth after its onset) one of ['hinge', 'line']
    trend_model: "hinge"
    # the hinge's prior onset rate per flight hour (E33) [0 < rate <= 1]
    trend_onset_rate_per_h: 0.005
    # each flight's measurement for the trend (E25): posterior (E23's median and the posterior's sd) or likelihood (the flight profile's own Gaussian fit, E38) one of ['posterior', 'likelihood']
    trend_measurement: "posterior"
    # each flight's sd for the trend (E25), its estimate unchanged: curvature (E45, the flight profile's curvature at half the limit, independent of the estimate) or measurement (the measurement's own: E23's posterior sd, which follows its estimate) one of ['curvature', 'measurement']
    trend_flight_sd: "curvature"
    # with trend_flight_sd curvature: E45's sd times a scale per fault, in the order pitch_link, lag_damper, pitch_bearing, moisture (chosen on development aircraft; 1 is E45 alone) [four scales, each 0 < scale <= 100]
    trend_flight_sd_scales: [1.0, 0.65, 1.0, 1.0]
    # the hinge's exponential growth laws beside its straight line (E39): their time constants in flight hours; [0.0] for the straight line only [each 0 < tau <= 1e5, or [0.0]]
    trend_growth_time_constants_h: [25.0, 50.0, 100.0, 200.0]
    # a growing fault's prior probability of an exponential law, split evenly over the time constants (E39) [0 < p < 1]
    trend_exponential_probability: 0.5
    # a flight's profile from its runs' (E21, E49): sum (E21, the runs' profiles summed) or huber (E49: each run tempered by a Huber weight of its leave-one-out residual against the flight's other runs, robust to one outlying run) one of ['sum', 'huber']
    trend_flight_combination: "sum"
    # with trend_flight_combination huber: E49's h, the residual (in its robust sd) beyond which a run is tempered [1..10]
    trend_huber_threshold: 2.0
