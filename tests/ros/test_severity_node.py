"""The MMAE node's severity estimate per run (issue 31 item 1; docs/method.md 4.2, E21-E23): after
each run's final decision the identified fault's severity with its 90 % interval is published on
/hums/mmae/severity (hums_interfaces/SeverityEstimate, latched) and recorded. A flight of the
ideal truth (pitch link, level 3: a 20 % stiffness loss) through every node: one message per run,
the same numbers as core/severity.py's sub-bank on the same runs offline, and `hums analyze`
shows the recorded estimates beside its own recomputation."""

import math

import numpy as np
import pytest

from hums_mmae.core import severity as sv
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.tools import analyze, bagio
from hums_runtime import system_topics

pytestmark = pytest.mark.ros
RUNS = 3   # conftest.PITCH_LINK_FLIGHT's


@pytest.fixture(scope="module")
def flight(pitch_link_flight):
    out, res = pitch_link_flight
    msgs = bagio.load_messages(res["bag"], [system_topics.SEVERITY_TOPIC])
    return out, res, [m for _, m in msgs[system_topics.SEVERITY_TOPIC]]


def test_each_run_gets_its_faults_severity_as_the_offline_sub_bank_gives(
        flight, pitch_link_flight_truth):
    _, res, msgs = flight
    assert [m.run for m in msgs] == list(range(RUNS))
    rec, sensors = pitch_link_flight_truth
    setup = BankSetup(sensors, level=3)
    est = sv.SeverityEstimator(setup, sv.bank_references(setup))
    offline = est.estimate("pitch_link", rec.z)
    for m, e in zip(msgs, offline):
        assert (m.fault, m.identified, m.unit, m.quantity) == \
            ("pitch_link", True, "%", "pitch link stiffness loss")
        assert not m.flagged and m.samples_used == 640 and m.first_sample == 0
        assert m.change == pytest.approx(e.change, abs=1e-9)
        assert (m.change_lower, m.change_upper) == pytest.approx((e.low, e.high), abs=1e-9)
        assert m.estimate == pytest.approx(100 * e.change) and m.level == pytest.approx(0.9)
        assert m.lower < 20.0 < m.upper + 0.5            # the 20 % loss flown (ideal truth)
        assert list(m.grid_changes) == list(est.grids["pitch_link"])
        np.testing.assert_allclose(m.log_likelihood_profile,
                                   est.profile("pitch_link", rec.z[m.run][None])[0], rtol=1e-9)
        assert math.isnan(m.flight_hours) and m.flight_elapsed_s > 0    # no hour meter given
        assert len(m.flight_id) == 32 and m.text.startswith("pitch_link: pitch link stiffness")
    assert len({m.flight_id for m in msgs}) == 1
    assert res["topics"][system_topics.SEVERITY_TOPIC]["recorded"] == RUNS


def test_analyze_shows_the_recorded_estimates_beside_its_own(flight, tmp_path):
    out, _, msgs = flight
    r = analyze.analyze(out, tmp_path, plots=False, compare_bank="none", severity=True)
    rec = {x["run"]: x for x in r["severity_recorded"]}
    off = {x["run"]: x for x in r["severity"]}
    assert sorted(rec) == list(range(RUNS))
    for run, x in rec.items():
        assert x["change"] == pytest.approx(off[run]["change"], abs=1e-9)
    text = (tmp_path / "report.md").read_text()
    assert "| run | fault | recorded | offline |" in text
    assert text.count("| pitch_link | pitch link stiffness loss") == RUNS
