"""The operator's path from recordings alone (issue 28.8, 28.9; docs/calibration.md "Operator
workflow"), end to end through every node, on an aircraft no other test flies (realistic
aircraft 23, hub loads, the blind bank):

1. a healthy recording flies all its runs (`hums fly --fault none --runs K --ignore-verdict`:
   the ground station's verdict ends nothing), although that flight's own verdict, designed from
   the defaults for an uncalibrated bank, is complete after a few runs;
2. `hums calibrate FLIGHT` learns the baseline and, by k-fold cross-validation of the recorded
   runs (each run against a baseline learnt without it), the healthy statistics the ground
   station designs from: the single-run p_FA and the sequential verdict's design, in the file;
3. a healthy flight with that calibration (other runs: another seed) gets NO_DAMAGE from the
   sequential test on the learnt densities (the same flight designed from the defaults got
   DAMAGE on aircraft 7: issue 28.9).
And, before any node starts: a calibration without healthy statistics is refused unless
--design-from-defaults, and --design-fault with nothing it could size is refused.
"""

import json
import subprocess
import sys

import pytest

from hums_mmae.core.calibration import Calibration
from hums_mmae.core.sequential import VerdictDesign
from hums_mmae.tools import fly
from hums_runtime import environment

pytestmark = pytest.mark.ros
LAUNCH = fly.launch_script_path()
AIRCRAFT, RUNS = 23, 16   # 16 runs: 5 folds of 3-4 held-out runs, ~7 s of flight at 2x
FLIGHT = ["--sensors", "hub", "--truth", "realistic", "--aircraft", str(AIRCRAFT), "--rtf", "2",
          "--quiet", "--json"]


def _fly(out, dom, *extra, check=True):
    r = subprocess.run([sys.executable, str(LAUNCH), *FLIGHT, "--out", str(out), "--domain-id",
                        str(dom), *extra], env=environment.localhost_env(dom),
                       capture_output=True, text=True, timeout=600)
    if check:
        assert r.returncode == 0, r.stderr[-4000:]
        return json.loads(r.stdout)
    return r


def _calibrate(dom, *args):
    return subprocess.run([sys.executable, "-m", "hums_mmae.cli", "calibrate", *args,
                           "--sensors", "hub"], env=environment.localhost_env(dom),
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def recording(tmp_path_factory, warm_models, domain_picker):
    tmp = tmp_path_factory.mktemp("operator_path")
    dom = domain_picker("operator-path-recording")
    res = _fly(tmp / "healthy", dom, "--fault", "none", "--runs", str(RUNS), "--ignore-verdict")
    return res, tmp, dom


def test_a_healthy_recording_flies_all_its_runs(recording):
    res, tmp, _ = recording
    truth = json.loads((tmp / "healthy" / "summaries" / "truth.json").read_text())
    assert res["recording"] is True and res["status"] == "all runs flown"
    assert truth["runs"] == RUNS
    assert sum(1 for d in res["decisions"] if d["final"]) == RUNS
    # the flight's own verdict (defaults, uncalibrated) was complete long before: it ended nothing
    assert res["verdict"]["complete"] and res["verdict"]["runs_counted"] < RUNS


def test_calibrate_learns_the_healthy_statistics_and_a_healthy_flight_gets_no_damage(
        recording, domain_picker):
    _, tmp, dom = recording
    cal_path = tmp / "cal.json"
    c = _calibrate(dom, str(tmp / "healthy"), "--out", str(cal_path))
    assert c.returncode == 0, c.stderr[-3000:]
    assert "5-fold cross-validation" in c.stdout
    cal = Calibration.load(cal_path)
    mc = cal.monte_carlo
    assert mc["method"] == "cross_validated_recorded_runs" and mc["folds"] == 5
    healthy = mc["cells"]["none"]
    assert healthy["n_runs"] == RUNS and sum(healthy["identified_counts"]) == RUNS
    assert 0 <= healthy["p_fa"] <= 1
    design = VerdictDesign.load(cal_path)          # the ground station reads it from the file
    assert design.names == list(healthy["names"]) and design.revs_per_run == 5
    assert design.classes["baseline"].n_runs == RUNS
    res = _fly(tmp / "verdict", domain_picker("operator-path-verdict"), "--fault", "none",
               "--seed", "1", "--calibration", str(cal_path))
    v = res["verdict"]
    assert v["verdict_mode"] == "sequential" and v["calibration"] == str(cal_path)
    assert v["complete"] and v["decision"] == "no_damage", v["text"]
    assert res["design_from_defaults"] is False


def test_a_calibration_without_healthy_statistics_is_refused_before_any_node(recording):
    _, tmp, dom = recording
    bare = tmp / "bare.json"
    c = _calibrate(dom, str(tmp / "healthy"), "--folds", "0", "--out", str(bare))
    assert c.returncode == 0, c.stderr[-3000:]
    assert Calibration.load(bare).monte_carlo is None
    r = _fly(tmp / "refused", dom, "--fault", "none", "--calibration", str(bare), check=False)
    assert r.returncode == 2 and "carries no healthy statistics" in r.stderr
    assert "--design-from-defaults" in r.stderr and not (tmp / "refused").exists()
    r = _fly(tmp / "no_fault_to_size", dom, "--design-fault", "moisture", check=False)
    assert r.returncode == 2 and "--design-fault moisture" in r.stderr
