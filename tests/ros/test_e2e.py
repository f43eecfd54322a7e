"""End to end: the whole system launched for a clearly detectable fault (verdict, bag per-topic
counts), replay equivalence into a fresh MMAE node, offline analysis, the monitor, and a truth
node killed mid-flight (the launcher exits non-zero naming it; the bag is still complete)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from launched import start_flight

from hums_mmae.tools import bagio, fly
from hums_runtime import environment, system_topics

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()  # the installed one (share/hums_mmae/launch), as `hums fly` runs it
SENSOR_AND_TACHO = ["/hums/sensors/tip", system_topics.TACHO_TOPIC]


@pytest.fixture(scope="module")
def flight(tmp_path_factory, warm_models, domain_picker):
    out = tmp_path_factory.mktemp("e2e") / "flight"
    dom = domain_picker("e2e-flight")
    env = environment.localhost_env(dom)
    r = subprocess.run([sys.executable, str(LAUNCH), "--fault", "lag_damper", "--level", "3",
                        "--sensors", "tip", "--rtf", "2", "--runs", "4", "--out", str(out),
                        "--domain-id", str(dom), "--timing", "--json"], env=env,
                       capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    return json.loads(r.stdout), out


def test_flight_verdict_and_bag_counts(flight):
    res, out = flight
    v = res["verdict"]
    assert v["decision"] == "damage" and v["complete"]
    assert (v["N"], v["n_D"]) == (3, 2)  # designed from p_fa=0.05, p_d=0.9 for 0.05 / 0.95
    finals = [d for d in res["decisions"] if d["final"]]
    assert len(finals) >= v["runs_counted"] and all(d["identified"] == "lag_damper"
                                                   for d in finals)
    assert res["lost_messages"] == {}
    topics = res["topics"]
    for t in [*SENSOR_AND_TACHO, system_topics.PROB_TOPIC, system_topics.DECISION_TOPIC, system_topics.VERDICT_TOPIC,
              system_topics.TRUTH_CONFIG_TOPIC, system_topics.MMAE_CONFIG_TOPIC, system_topics.DIAG_TOPIC]:
        assert topics[t]["published"] == topics[t]["recorded"] > 0, t
    assert topics[system_topics.PROB_TOPIC]["recorded"] == topics["/hums/sensors/tip"]["recorded"]
    info = bagio.bag_info(res["bag"])
    assert info.complete and info.counts == {t: c["recorded"] for t, c in topics.items()
                                             if c["recorded"]} | {
        t: 0 for t, n in info.counts.items() if n == 0}
    assert all(n["exit_code"] == 0 for n in res["nodes"].values())
    assert (out / "flight.json").exists() and (out / "logs" / "mmae.log").exists()


def test_latency_audit_joins_every_sample(flight):
    """--timing: the truth's and the MMAE node's per-sample wall times and the recorder's
    receive times join on the stamp for every probability message, and the legs are sane."""
    from hums_mmae.bench.flights import latency_legs

    res, out = flight
    legs = latency_legs(res["bag"], out / "summaries")
    n = res["topics"][system_topics.PROB_TOPIC]["recorded"]
    assert legs["samples_joined"] == n > 0
    for leg in ("truth_pacing", "transport_and_alignment", "bank_and_publish", "delivery",
                "published_to_probability", "due_to_probability", "due_to_probability_published"):
        assert legs[leg]["n"] == n and np.isfinite(legs[leg]["p99_ms"]), leg
    # causality: nothing arrives before it was due; the bank's own time is positive
    assert legs["due_to_probability"]["p50_ms"] > 0 and legs["bank_and_publish"]["p50_ms"] > 0
    assert legs["due_to_probability"]["max_ms"] < 10_000


def test_replay_into_fresh_mmae_reproduces_probabilities(flight, ros, spawn):
    from hums_interfaces.msg import HypothesisProbabilities

    res, out = flight
    cfg = json.loads(next(m for m in bagio.load_messages(res["bag"], [system_topics.MMAE_CONFIG_TOPIC])[
        system_topics.MMAE_CONFIG_TOPIC])[1].data)
    params = {k: v for k, v in cfg["params"].items()
              if k not in ("summary_path", "min_subscribers")}
    got = []
    ros.node.create_subscription(HypothesisProbabilities, system_topics.PROB_TOPIC, got.append,
                                 system_topics.qos("stream"))
    node = spawn("hums_mmae.nodes.mmae_node", params, name="mmae_replay").wait_ready(300)
    rp = spawn("hums_mmae.tools.replay", extra_args=[res["bag"], "--rate", "4", "--topics",
                                                *SENSOR_AND_TACHO], name="replay")
    n = res["topics"][system_topics.PROB_TOPIC]["recorded"]
    ros.spin_until(lambda: len(got) >= n and rp.proc.poll() is not None, 120,
                   "replayed probabilities")
    assert rp.stop() == 0 and node.stop() == 0
    rec = {(m.run, m.sample): np.asarray(m.probabilities) for _, m in
           bagio.load_messages(res["bag"], [system_topics.PROB_TOPIC])[system_topics.PROB_TOPIC]}
    new = {(m.run, m.sample): np.asarray(m.probabilities) for m in got}
    assert set(new) == set(rec)
    diff = max(float(np.abs(rec[k] - new[k]).max()) for k in rec)
    assert diff == 0.0, diff  # same samples, same order, same bank: bit-identical


def test_analyze_reruns_bank_and_plots(flight, tmp_path):
    from hums_mmae.tools import analyze

    res, out = flight
    r = analyze.analyze(out, tmp_path / "an")  # the flight directory is accepted
    assert r["max_abs_prob_diff_stream"] == 0.0
    assert r["max_abs_prob_diff_batch"] < 1e-9
    assert r["final_decisions_agree"] and r["true_hypothesis"] == "lag_damper"
    assert r["identification_rate"] == 1.0
    for k in ("probabilities", "fitness", "channels"):
        assert Path(r["plots"][k]).stat().st_size > 10_000
    assert "lag_damper" in (tmp_path / "an" / "report.md").read_text()


def test_monitor_sees_a_replayed_flight(flight, ros_env, tmp_path):
    res, _ = flight
    mon = subprocess.Popen([sys.executable, "-m", "hums_mmae.tools.monitor", "--duration", "6",
                            "--json", "--foxglove", "--port", "0"],  # any free port
                           env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    rp = subprocess.run([sys.executable, "-m", "hums_mmae.tools.replay", res["bag"], "--rate", "3",
                         "--wait-subscribers", "1"], env=ros_env, capture_output=True, text=True,
                        timeout=60)
    assert rp.returncode == 0, rp.stderr
    outp, err = mon.communicate(timeout=30)
    assert mon.returncode == 0, err
    s = json.loads(outp)
    assert set(s["probabilities"]) == {"baseline", "pitch_link", "lag_damper", "pitch_bearing",
                                       "moisture"}
    assert s["verdict"]["decision"] == "damage"
    assert s["totals"]["/hums/sensors/tip"] >= 0.9 * res["topics"]["/hums/sensors/tip"]["recorded"]
    assert any(k.startswith("hums_mmae: ") for k in s["diagnostics"])
    assert s["foxglove"]["channels"] == len(system_topics.SYSTEM_TOPIC_TYPES)
    port = int(s["foxglove"]["url"].rsplit(":", 1)[1])  # the port the server really bound
    assert s["foxglove"]["url"].startswith("ws://127.0.0.1:") and 0 < port < 65536


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


def test_truth_killed_mid_flight(tmp_path, domain_id, warm_models):
    out = tmp_path / "flight"
    p, lines = start_flight(out, domain_id)
    truth = [c for c in _children(p.pid)
             if "hums_truth.truth_node" in open(f"/proc/{c}/cmdline").read()]
    assert len(truth) == 1, lines
    workers = _children(truth[0])  # its simulation worker process
    os.kill(truth[0], signal.SIGKILL)
    outp, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    assert "node 'truth' died (signal 9)" in err
    r = json.loads((out / "flight.json").read_text())
    assert r["status"] == "failed"
    info = bagio.bag_info(out / "bag")  # the recorder was still stopped cleanly
    assert info.complete and info.counts["/hums/sensors/tip"] > 0
    assert r["nodes"]["recorder"]["exit_code"] == 0
    t_end = time.monotonic() + 10  # the orphaned simulation worker exits by itself
    while any(os.path.exists(f"/proc/{w}") for w in workers) and time.monotonic() < t_end:
        time.sleep(0.1)
    for w in workers:
        if os.path.exists(f"/proc/{w}"):
            os.kill(w, signal.SIGKILL)  # do not leave it behind even if the test fails
            pytest.fail(f"simulation worker {w} outlived the killed truth node")


def test_flight_flown_but_not_decided_exits_non_zero(tmp_path, domain_id, warm_models):
    """Issue 16: a flight whose runs were flown but never decided (here the only sensor
    muted: the MMAE node gets nothing to process) used to exit 0 with "all runs flown"."""
    out = tmp_path / "flight"
    r = subprocess.run([sys.executable, str(LAUNCH), "--runs", "2", "--rtf", "2", "--mute", "tip",
                        "--out", str(out), "--domain-id", str(domain_id)],
                       env=environment.localhost_env(domain_id), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 1, r.stderr[-3000:]
    assert "2 of 2 flown runs got no final decision" in r.stderr
    res = json.loads((out / "flight.json").read_text())
    assert res["status"] == "failed" and not any(d["final"] for d in res["decisions"])
