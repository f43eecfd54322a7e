"""The MMAE node's severity estimate per run (issue 31 item 1; docs/method.md 4.2, E21-E23): after
each run's final decision the identified fault's severity with its 90 % interval is published on
/hums/mmae/severity (hums_interfaces/SeverityEstimate, latched) and recorded. A flight of the
ideal truth (pitch link, level 3: a 20 % stiffness loss) through every node: one message per run,
the same numbers as core/severity.py's sub-bank on the same runs offline, and `hums analyze`
shows the recorded estimates beside its own recomputation."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hums_mmae.core import severity as sv
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.tools import analyze, bagio, fly
from hums_runtime import environment, system_topics
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
RUNS, SEED = 3, 5


@pytest.fixture(scope="module")
def flight(tmp_path_factory, warm_models, domain_picker):
    out = tmp_path_factory.mktemp("severity") / "flight"
    dom = domain_picker("severity-flight")
    r = subprocess.run([sys.executable, str(LAUNCH), "--fault", "pitch_link", "--level", "3",
                        "--sensors", "tip", "--seed", str(SEED), "--rtf", "4", "--runs",
                        str(RUNS), "--fly-all", "--quiet", "--out", str(out),
                        "--domain-id", str(dom), "--json"],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-4000:]
    res = json.loads(r.stdout)
    msgs = bagio.load_messages(res["bag"], [system_topics.SEVERITY_TOPIC])
    return out, res, [m for _, m in msgs[system_topics.SEVERITY_TOPIC]]


def test_each_run_gets_its_faults_severity_as_the_offline_sub_bank_gives(flight):
    _, res, msgs = flight
    assert [m.run for m in msgs] == list(range(RUNS))
    sensors = SensorSet.from_names(["tip"], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(None), Fault("pitch_link", level=3, blade=0), sensors,
                         n_runs=RUNS, n_revs=5, seed=SEED)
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
