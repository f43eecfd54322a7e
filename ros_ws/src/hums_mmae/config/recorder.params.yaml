# Recorder node (hums_mmae.recorder): every HUMS topic into a rosbag2 directory (MCAP storage),
# raw CDR, crash-safe small chunks. Every parameter is declared with this default and validated once.
# Regenerate after changing PARAMS: see docs/ros.md (tests/ros/test_params.py checks it).
hums_recorder:
  ros__parameters:
    # rosbag2 directory to create (must not exist); empty: recording_<date>_<time> in $HUMS_DATA_DIR (default ./bags)
    bag_path: ""
    # topics to record; [''] = every topic of the HUMS system (sensors, tacho, flight state, configs, probabilities, decisions, verdicts, /diagnostics)
    topics: [""]
    # MCAP chunk size in bytes: a chunk is closed and flushed when it reaches this size [1 KiB .. 64 MiB]
    chunk_bytes: 262144
    # close and flush the open chunk at least this often (s): the most a crash can lose [0.01 .. 60 s]
    flush_period_s: 0.25
    # how often the queued messages are taken from DDS (s); the log time is their DDS reception time whatever the period (the queues are 10000 deep) [0.001 .. 0.5 s]
    take_period_s: 0.02
    # period of the /diagnostics status (s) [0.05 .. 60 s]
    diagnostics_period_s: 1.0
    # JSON file written at exit with per-topic message counts; empty: none
    summary_path: ""
