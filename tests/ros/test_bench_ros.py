"""`hums bench --ros --json` end to end on the smallest ladders: it flies the real system, and
its JSON has every number the closing notes quote (loss, real-time factors, latency legs, CPU)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hums_runtime import cpu_latency, environment

pytestmark = pytest.mark.ros


def test_bench_ros_smallest_ladders(domain_id, warm_models, tmp_path):
    env = environment.localhost_env(domain_id)
    env.update({"HUMS_BENCH_DOMAIN": str(domain_id), "HUMS_BENCH_RUNS": "1",
                "HUMS_BENCH_LADDER": "1", "HUMS_BENCH_TIP_LADDER": "1",
                "HUMS_BENCH_REPLAY_LADDER": "2", "HUMS_BENCH_LATENCY_REPEATS": "1",
                "HUMS_BENCH_LATENCY_RUNS": "2", "HUMS_BENCH_WAKEUP_PROBE_S": "1"})
    env["HUMS_BENCH_WORKDIR"] = str(tmp_path)
    bound_before = cpu_latency.current_bound_us()
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "bench", "--ros", "--json"],
                       env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    ladder = [t for t in res["trials"] if t["rtf"] == 1 and len(t["sensors"]) == 3
              and "latency_flight" not in t]
    assert len(ladder) == 1
    one = ladder[0]
    assert one["exit_code"] == 0 and one["lost_messages"] == {}
    assert one["samples"] == one["mmae_processed"] == 640  # 1 run of 5 revs x 128
    # "ok" is the benchmark's verdict on the pace (a timing result, not this test's): sustained
    # 1x, the MMAE node within 100 ms of the truth at the end
    assert one["ok"] == (one["achieved_rtf"] >= 0.9 and one["mmae_lag_at_end_ms"] <= 100.0)
    if not one["ok"]:
        pytest.skip(f"this host did not sustain 1x with every sensor now (MMAE "
                    f"{one['mmae_lag_at_end_ms']:.0f} ms behind at the end, achieved real-time "
                    f"factor {one['achieved_rtf']:.2f}): the benchmark flies no latency flights")
    flights = [t for t in res["trials"] if "latency_flight" in t]
    assert res["latency_flights"] == {"flights": 1, "runs_per_flight": 2,
                                      "also_with_cpu_latency_0us": True}
    # one flight with the machine as it is, one with the CPU-latency request held at 0 us
    assert [t["latency_flight"] for t in flights] == [0, 0]
    assert "cpu_latency_request" not in flights[0]
    req = flights[1]["cpu_latency_request"]
    assert req["requested_us"] == 0
    if os.access(cpu_latency.DEVICE, os.W_OK):
        assert req["held"] is True and req["effective_us"] == 0
        pinned = res["latency_1x_cpu_latency_0us"]
        assert pinned["request"] == req
        assert pinned["flights"] + pinned["flights_failed"] == 1
        assert pinned["flights"] == int(flights[1]["ok"])  # a flight off pace is not summarized
        if pinned["flights"]:
            assert pinned["p99_ms_median"] > 0
            assert res["goals"]["p99_below_5ms_cpu_latency_0us"] is (pinned["p99_ms_median"] < 5.0)
            assert pinned["p99_ms_per_flight"] == [
                flights[1]["latency_sample_to_probability"]["p99_ms"]]
    else:  # not allowed: said, and the goal is not claimed either way
        assert req["held"] is False and req["reason"]
        assert res["goals"]["p99_below_5ms_cpu_latency_0us"] is None
    wake = res["machine_wakeups_idle"]
    assert wake["as_is"]["period_ms"] == 0.5 and "0.5-1_ms" in wake["as_is"]["per_cpu_minute"]
    assert wake["cpu_latency_0us"]["cpu_latency_request"]["held"] is req["held"]
    assert cpu_latency.current_bound_us() == bound_before  # released after the flight
    for t in flights:  # 2 runs, batch 8: no worker here, the long default flights have it
        assert t["exit_code"] == 0 and t["lost_messages"] == {}
        assert t["samples"] == t["mmae_processed"] == 1280
        lat = t["latency_sample_to_probability"]
        assert lat["n"] == 1280 and lat["windows_10s"] == 1
        assert lat["worst_window_p99_ms"] == pytest.approx(lat["p99_ms"])
        legs = t["latency_legs"]
        assert legs["samples_joined"] == 1280
        assert set(legs) >= {"truth_pacing", "transport_and_alignment", "bank_and_publish",
                             "delivery", "published_to_probability", "due_to_probability"}
    assert len(res["latency_1x_p99_ms_per_flight"]) == int(flights[0]["ok"])
    if flights[0]["ok"]:
        assert res["latency_1x_p99_ms_median"] > 0
    assert set(res["cpu_percent_1x_all_sensors"]) == {"truth", "mmae", "ground_station", "recorder"}
    assert [t["rate"] for t in res["mmae_tip_replay"]] == [2]
    rep = res["mmae_tip_replay"][0]
    assert rep["messages_received"] == rep["messages_replayed"] > 0
    assert rep["samples_processed"] == rep["samples"] == 640
    assert set(res["goals"]) == {"all_sensors_1x", "mmae_tip_5x", "p99_below_5ms",
                                 "p99_below_5ms_every_flight", "p99_below_5ms_cpu_latency_0us",
                                 "p99_below_5ms_every_flight_cpu_latency_0us"}
    assert res["goals"]["all_sensors_1x"] is True
    assert 0 <= ladder[0]["mmae_lag_at_end_ms"] <= 100  # it kept up at 1x
    # the flights are kept where asked: bag, logs and timing records for a closer look
    assert res["workdir"] == str(tmp_path)
    assert (tmp_path / "tip+hub+accel_1x_latency0" / "summaries" / "truth_timing.npy").exists()


def test_bench_startup_parts():
    """`hums bench --startup`'s pieces: `hums --help` timed as a process; a flight that cannot
    start is an error in the record, not a crash or a number; the spread skips the missing."""
    from hums_mmae.bench import startup

    helps = startup.time_help(1)
    assert len(helps) == 1 and 0 < helps[0] < 60
    bad = startup.time_first_sample(Path("/nonexistent/dir/flight"), 999)  # out-of-range domain
    assert bad["exit_code"] == 2 and "first_sample_s" not in bad and bad["error"]
    s = startup._spread([1.0, None, 3.0])
    assert s["n"] == 2 and s["median"] == 2.0 and startup._spread([None])["n"] == 0


def test_bench_startup_times_each_node_stopping_from_its_wait(domain_id, tmp_path, warm_models):
    """stop_s (issue 29's stop within a second, a benchmark figure): each node is started alone,
    left waiting for subscribers that never come, SIGTERMed; the record holds the time to its
    exit and its exit status 0, the node gone."""
    from hums_mmae.bench import startup

    for module in startup.WAITING_LINES:
        r = startup.time_stop(module, domain_id, tmp_path / module.rsplit(".", 1)[-1])
        assert r.get("exit_code") == 0, r
        assert 0 < r["stop_s"] < 30
    bad = startup.time_stop("hums_mmae.nodes.mmae_node", 999, tmp_path / "bad", timeout_s=60)
    assert "error" in bad and "stop_s" not in bad     # never waited (no such domain): said
