"""The shipped sample flight is a complete, analysable bag (works on a fresh clone)."""

from pathlib import Path

from hums_mmae.tools import bagio
from hums_runtime import system_topics

REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it, installed or not
SAMPLE = REPO / "bags" / "sample_flight"


def test_sample_flight_is_complete_and_small():
    info = bagio.bag_info(SAMPLE)
    assert info.complete
    size = sum(f.stat().st_size for f in (SAMPLE / "bag").iterdir())
    assert size < 5 * 2**20
    for t in ("/hums/sensors/tip", system_topics.TACHO_TOPIC, system_topics.PROB_TOPIC,
              system_topics.DECISION_TOPIC, system_topics.VERDICT_TOPIC, system_topics.MMAE_CONFIG_TOPIC,
              system_topics.TRUTH_CONFIG_TOPIC, system_topics.DIAG_TOPIC):
        assert info.counts.get(t, 0) > 0, t
    assert info.counts[system_topics.PROB_TOPIC] == info.counts["/hums/sensors/tip"]


def test_sample_flight_analysis(tmp_path, warm_models):
    from hums_mmae.tools import analyze

    r = analyze.analyze(SAMPLE, tmp_path, plots=False)
    # the shipped bag must replay with the bank this code builds: a change of the rotor model,
    # the filters or the bank set-up without regenerating the sample (command in
    # bags/README.md) moves the probabilities far more than the tolerance and fails here. The
    # fingerprint hashes the models' bytes, which differ in the last bits between machines
    # (measured: 4.7e-10 in p between two hosts): then it is a note, not a failure
    assert r["samples_compared"] == r["samples_recorded_probabilities"] > 0
    assert r["max_abs_prob_diff_stream"] <= analyze.REPLAY_TOLERANCE and not r["warnings"], (
        "bags/sample_flight was recorded by another bank: regenerate it (bags/README.md)",
        r["warnings"])
    assert (r["bank_fingerprint_recorded"] == r["bank_fingerprint"]) == (not r["notes"])
    assert r["true_hypothesis"] == "lag_damper" and len(r["runs"]) == 3
    assert (tmp_path / "report.md").exists()


def test_analyze_warns_loudly_on_a_bag_of_another_bank(tmp_path, warm_models):
    """A bag whose /hums/mmae/config names another bank and whose probabilities differ: the
    report and stderr say so, naming both banks."""
    import json
    import shutil
    import subprocess
    import sys

    from hums_mmae.tools import analyze

    bag = tmp_path / "other"
    shutil.copytree(SAMPLE / "bag", bag)
    info = bagio.bag_info(bag)
    w = bagio.BagWriter(tmp_path / "edited", store=bagio.bag_typestore(bag))  # its definitions
    for t, typ in info.topics.items():
        w.add_topic(t, typ)
    for m in bagio.read_bag(bag):
        raw = m.raw
        if m.topic == system_topics.MMAE_CONFIG_TOPIC:
            msg = bagio.deserialize(raw, m.type_name)
            cfg = json.loads(msg.data)
            cfg["bank_fingerprint"] = "0123456789abcdef"
            msg.data = json.dumps(cfg)
            raw = bagio.serialize(msg, m.type_name)
        elif m.topic == system_topics.PROB_TOPIC:
            msg = bagio.deserialize(raw, m.type_name)
            import numpy as np

            probs = np.array(msg.probabilities, dtype=float)
            probs[0] += 1e-6  # another bank's numbers
            msg.probabilities = probs
            raw = bagio.serialize(msg, m.type_name)
        w.write(m.topic, m.log_time_ns, raw)
    w.close()
    r = analyze.analyze(tmp_path / "edited", tmp_path / "out", plots=False)
    assert r["bank_fingerprint_recorded"] == "0123456789abcdef"
    assert r["max_abs_prob_diff_stream"] > analyze.REPLAY_TOLERANCE and r["warnings"]
    p = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "analyze", str(tmp_path / "edited"),
                        "--out", str(tmp_path / "out2"), "--no-plots"], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0 and "WARNING" in p.stderr and "0123456789abcdef" in p.stderr
    assert r["bank_fingerprint"] in p.stderr
    assert "WARNING" in (tmp_path / "out2" / "report.md").read_text()
