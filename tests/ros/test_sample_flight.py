"""The shipped sample flight is a complete, analysable bag (works on a fresh clone)."""

from pathlib import Path

from hums_mmae import bagio
from hums_mmae import ros_common as rc

SAMPLE = Path(rc.workspace_root()) / "bags" / "sample_flight"


def test_sample_flight_is_complete_and_small():
    info = bagio.bag_info(SAMPLE)
    assert info.complete
    size = sum(f.stat().st_size for f in (SAMPLE / "bag").iterdir())
    assert size < 5 * 2**20
    for t in ("/hums/sensors/tip", rc.TACHO_TOPIC, rc.PROB_TOPIC, rc.DECISION_TOPIC,
              rc.VERDICT_TOPIC, rc.MMAE_CONFIG_TOPIC, rc.TRUTH_CONFIG_TOPIC, rc.DIAG_TOPIC):
        assert info.counts.get(t, 0) > 0, t
    assert info.counts[rc.PROB_TOPIC] == info.counts["/hums/sensors/tip"]


def test_sample_flight_analysis(tmp_path, warm_models):
    from hums_mmae import analyze

    r = analyze.analyze(SAMPLE, tmp_path, plots=False)
    # every recorded sample is re-run and compared; the differences themselves are only zero
    # while the rotor model is the one the sample was recorded with (regenerate it, see
    # bags/README.md, when the model changes)
    assert r["samples_compared"] == r["samples_recorded_probabilities"] > 0
    assert r["true_hypothesis"] == "lag_damper" and len(r["runs"]) == 3
    assert (tmp_path / "report.md").exists()
