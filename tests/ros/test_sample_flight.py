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
    # every recorded sample is re-run and compared; the differences themselves are only zero
    # while the rotor model is the one the sample was recorded with (regenerate it, see
    # bags/README.md, when the model changes)
    assert r["samples_compared"] == r["samples_recorded_probabilities"] > 0
    assert r["true_hypothesis"] == "lag_damper" and len(r["runs"]) == 3
    assert (tmp_path / "report.md").exists()
