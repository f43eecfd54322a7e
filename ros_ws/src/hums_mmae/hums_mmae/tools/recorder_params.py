"""Parameters of the recorder (rclpy-free: `hums fly` checks a flight's parameters before it
starts any node). Documented, with their defaults, in config/recorder.params.yaml (checked
against ``PARAMS`` by the tests)."""

from __future__ import annotations

from hums_runtime.parameters import Param

NODE_NAME = "hums_recorder"

PARAMS = (
    Param("bag_path", "", "rosbag2 directory to create (must not exist); empty: "
          "recording_<date>_<time> in $HUMS_DATA_DIR (default ./bags)"),
    Param("topics", [""], "topics to record; [''] = every topic of the HUMS system "
          "(sensors, tacho, flight state, configs, probabilities, decisions, verdicts, "
          "/diagnostics)"),
    Param("chunk_bytes", 262144, "MCAP chunk size in bytes: a chunk is closed and flushed when "
          "it reaches this size", lambda v: 1024 <= v <= 64 * 2**20, "1 KiB .. 64 MiB"),
    Param("flush_period_s", 0.25, "close and flush the open chunk at least this often (s): "
          "the most a crash can lose", lambda v: 0.01 <= v <= 60.0, "0.01 .. 60 s"),
    Param("take_period_s", 0.02, "how often the queued messages are taken from DDS (s); the "
          "log time is their DDS reception time whatever the period (the queues are 10000 "
          "deep)", lambda v: 0.001 <= v <= 0.5, "0.001 .. 0.5 s"),
    Param("diagnostics_period_s", 1.0, "period of the /diagnostics status (s)",
          lambda v: 0.05 <= v <= 60.0, "0.05 .. 60 s"),
    Param("summary_path", "", "JSON file written at exit with per-topic message counts; "
          "empty: none"),
)
