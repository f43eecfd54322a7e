"""hums analyze --severity (issue 31): each detected run of the shipped sample flight gets its
identified fault's severity with a 90 % interval (E21-E23), the same as core/severity.py's
sub-bank run on that run's data, in the report and its JSON."""

from pathlib import Path

import pytest

from hums_mmae.core import severity as sv
from hums_mmae.tools import analyze as an

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample_flight"


def test_analyze_severity_of_the_sample_flight(tmp_path):
    r = an.analyze(SAMPLE, tmp_path, plots=False, compare_bank="none", severity=True)
    rows = r["severity"]
    detected = [x["run"] for x in r["runs"] if x["offline_batch"] not in (None, "baseline")]
    assert [x["run"] for x in rows] == detected and rows
    for x in rows:
        assert x["fault"] == "lag_damper" and x["unit"] == "%"
        assert 0.0 <= x["value_low"] < x["value"] < x["value_high"] <= 100 * sv.REDUCE_MAX
        assert x["quantity"] == "lag damping loss"
    # the same numbers as the core's sub-bank on the run's own samples
    flight = an.load_flight(SAMPLE)
    an.resolve_recorded_paths(flight, SAMPLE)
    setup, bank = an.rebuild_bank(flight["mmae"])
    p = flight["mmae"]["params"]
    batch = an.batch_runs(an.stream_offline(flight, setup, bank), setup, bank,
                          p["samples_per_rev"] * p["revs_per_run"])
    est = sv.SeverityEstimator(setup, sv.bank_references(setup))
    first = rows[0]
    e = est.estimate("lag_damper", batch[first["run"]]["z"][None])[0]
    assert e.change == pytest.approx(first["change"], abs=1e-12)
    assert "Severity of each run's fault" in (tmp_path / "report.md").read_text()
