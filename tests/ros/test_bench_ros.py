"""`hums bench --ros --json` end to end on the smallest ladders: it flies the real system, and
its JSON has every number the closing notes quote (loss, real-time factors, latency legs, CPU)."""

import json
import subprocess
import sys

import pytest

from hums_mmae import ros_common as rc

pytestmark = pytest.mark.ros


def test_bench_ros_smallest_ladders(domain_id, warm_models):
    env = rc.localhost_env(domain_id)
    env.update({"HUMS_BENCH_DOMAIN": str(domain_id), "HUMS_BENCH_RUNS": "1",
                "HUMS_BENCH_LADDER": "1", "HUMS_BENCH_TIP_LADDER": "1",
                "HUMS_BENCH_REPLAY_LADDER": "2", "HUMS_BENCH_LATENCY_REPEATS": "2"})
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "bench", "--ros", "--json"],
                       env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    flights = [t for t in res["trials"] if t["rtf"] == 1 and len(t["sensors"]) == 3]
    assert len(flights) == 2  # the ladder's 1x flight and one latency repeat
    for t in flights:
        assert t["exit_code"] == 0 and t["lost_messages"] == {}
        assert t["samples"] == t["mmae_processed"] == 640  # one run of 5 revs x 128
        legs = t["latency_legs"]
        assert legs["samples_joined"] == 640
        assert set(legs) >= {"truth_pacing", "transport_and_alignment", "bank_and_publish",
                             "delivery", "published_to_probability", "due_to_probability"}
    assert len(res["latency_1x_p99_ms_per_flight"]) == 2
    assert res["latency_1x_p99_ms_median"] > 0
    assert set(res["cpu_percent_1x_all_sensors"]) == {"truth", "mmae", "ground_station", "recorder"}
    assert [t["rate"] for t in res["mmae_tip_replay"]] == [2]
    rep = res["mmae_tip_replay"][0]
    assert rep["messages_received"] == rep["messages_replayed"] > 0
    assert rep["samples_processed"] == rep["samples"] == 640
    assert set(res["goals"]) == {"all_sensors_1x", "mmae_tip_5x", "p99_below_5ms",
                                 "p99_below_5ms_every_flight"}
    assert res["goals"]["all_sensors_1x"] is True
