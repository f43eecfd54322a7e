"""The machine stall probe (bench): a real probe run, the summary and the attribution of late
samples to stalls (pure numpy)."""
import time

import pytest

from hums_mmae.bench import stall_probe as sp


def test_probe_reports_its_gaps_and_stops_when_asked():
    t = time.monotonic()
    probes = sp.Probes(max_seconds=30.0, cpus=[0])
    time.sleep(1.0)
    res = probes.results()
    assert time.monotonic() - t < 10  # ended by closing its stdin, not after 30 s
    assert len(res) == 1 and res[0]["cpu"] == 0 and res[0]["seconds"] > 0.5
    assert res[0]["wakeups"] > 100  # every ~2 ms
    assert all(g[1] > res[0]["threshold_ms"] for g in res[0]["gaps"])
    s = sp.summarize(res)
    assert s["cpus"] == 1 and s["stalls"] == len(res[0]["gaps"])


def test_summary_and_attribution():
    ms = 1_000_000
    results = [{"cpu": 0, "fifo": True, "seconds": 60.0, "wakeups": 1, "threshold_ms": 5.0,
                "gaps": [[100 * ms, 10.0]]},  # the CPU was gone from 90 to 100 ms
               {"cpu": 1, "fifo": True, "seconds": 60.0, "wakeups": 1, "threshold_ms": 5.0,
                "gaps": [[500 * ms, 6.0], [900 * ms, 8.0]]}]
    s = sp.summarize(results)
    assert s["stalls"] == 3 and s["max_ms"] == 10.0 and s["total_ms"] == 24.0
    assert s["stalls_per_cpu_minute"] == 1.5
    due = [50 * ms, 85 * ms, 95 * ms, 300 * ms, 600 * ms]
    lat = [1.0, 12.0, 6.0, 7.0, 1.0]  # late: 85 (overlaps 90..100), 95 (inside), 300 (clear)
    a = sp.attribute(due, lat, results)
    assert a["samples_late"] == 3 and a["late_overlapping_a_stall"] == 2
    assert sp.summarize([]) == {"error": "no probe result"}


def test_short_period_probe_and_wakeup_histogram():
    probes = sp.Probes(max_seconds=30.0, cpus=[0], period_ms=0.5, threshold_ms=0.5)
    time.sleep(1.0)
    res = probes.results()
    assert res[0]["period_ms"] == 0.5 and res[0]["threshold_ms"] == 0.5
    assert res[0]["wakeups"] > 500  # every ~0.5 ms
    h = sp.gap_histogram(res)
    assert list(h["per_cpu_minute"])[:2] == ["0.5-1_ms", "1-2_ms"]
    assert list(h["per_cpu_minute"])[-1] == "50-inf_ms"
    minutes = res[0]["seconds"] / 60
    assert sum(h["per_cpu_minute"].values()) * minutes == \
        pytest.approx(len(res[0]["gaps"]), abs=0.5)
    assert 0 <= h["time_lost_percent"] < 100


def test_wakeup_histogram_bins():
    results = [{"cpu": 0, "fifo": True, "seconds": 30.0, "wakeups": 1, "period_ms": 0.5,
                "threshold_ms": 0.5, "gaps": [[1, 0.7], [2, 0.9], [3, 2.5], [4, 120.0]]},
               {"cpu": 1, "fifo": True, "seconds": 30.0, "wakeups": 1, "period_ms": 0.5,
                "threshold_ms": 0.5, "gaps": []}]
    h = sp.gap_histogram(results)  # one CPU-minute in all
    assert h["per_cpu_minute"]["0.5-1_ms"] == 2.0
    assert h["per_cpu_minute"]["2-3_ms"] == 1.0 and h["per_cpu_minute"]["50-inf_ms"] == 1.0
    assert h["per_cpu_minute"]["1-2_ms"] == 0.0
    assert h["time_lost_percent"] == pytest.approx(100 * 0.1241 / 60)
    assert sp.gap_histogram([]) == {"error": "no probe result"}
