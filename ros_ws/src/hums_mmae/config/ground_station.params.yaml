# Ground-station node (hums_mmae.ground_station_node): final single-run decisions -> N-of-n_D verdict
# (E12, E13), runs kept in an SQLite store. Every parameter is declared with this default and
# validated once at start-up.
# Regenerate after changing PARAMS: see docs/ros.md (tests/ros/test_params.py checks it).
hums_ground_station:
  ros__parameters:
    # experiment name: runs are counted per experiment in the store; a new name starts a new count [non-empty]
    experiment: "default"
    # SQLite store; empty = ground_station.sqlite in $HUMS_DATA_DIR (default ./bags)
    db_path: ""
    # db_path may be an existing empty file: start a new store in it (else an empty or foreign file is an error naming it)
    new_store: false
    # Monte-Carlo result JSON giving single-run p_fa / p_d for the active sensor set and noise; empty = use the p_fa / p_d parameters
    calibration_file: ""
    # damaged cell of the calibration whose p_d is used; empty = the smallest p_d of all damaged cells
    calibration_fault: ""
    # revolutions of the single runs whose final decisions are counted (the MMAE node's revs_per_run); a final decision of another revolution, or a calibration file of runs of another length, is refused [1..100]
    revs_per_run: 5
    # single-run false-alarm probability (when no calibration file) [0..1]
    p_fa: 0.05
    # single-run detection probability (when no calibration file) [0..1]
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
