"""Issue 28.11 and 28.8: the one-bank commands (fly, run, study cell, calibrate) share one
--sensors syntax (tip hub or tip,hub) and one default; `hums fly --revs` sets the single run's
length of every node; --ignore-verdict (old name --fly-all) is the recording mode. Parsers and
the launch script's node parameters only: no node is started."""

from pathlib import Path

import pytest

from hums_mmae import cli
from hums_mmae.tools import fly, options
from hums_truth.acquisition import DEFAULT_RUN_REVS, MAX_RUN_REVS


def _fly_args(*argv):
    p = options.HumsParser(prog="hums fly")
    options.add_fly_arguments(p)
    return options.with_demo(p.parse_args(list(argv)))


@pytest.mark.parametrize("command", [["run"], ["study", "cell"], ["calibrate", "--out", "c.json"]])
def test_every_one_bank_command_has_flys_sensors_default_and_both_syntaxes(command):
    parser = cli.build_parser()
    default = parser.parse_args(command).sensors
    assert default.split(",") == _fly_args().sensors == options.FLY_DEFAULTS["sensors"]
    assert parser.parse_args([*command, "--sensors", "tip", "hub"]).sensors == "tip,hub"
    assert parser.parse_args([*command, "--sensors", "tip,hub"]).sensors == "tip,hub"
    assert _fly_args("--sensors", "tip,hub").sensors == _fly_args("--sensors", "tip", "hub").sensors


def test_fly_revs_reaches_the_truth_mmae_and_ground_station(tmp_path):
    mod = fly.load_launch_script()
    assert _fly_args().revs == DEFAULT_RUN_REVS
    o = _fly_args("--revs", "12")
    nodes = mod.system(o, Path(tmp_path), 3)
    assert {n: nodes[n].params["revs_per_run"] for n in ("truth", "mmae", "ground_station")} \
        == {"truth": 12, "mmae": 12, "ground_station": 12}
    mod.check_parameters(nodes)   # every node accepts it
    with pytest.raises(SystemExit):
        _fly_args("--revs", str(MAX_RUN_REVS + 1))


def test_ignore_verdict_is_the_recording_mode_and_fly_all_its_old_name():
    assert _fly_args().fly_all is False
    assert _fly_args("--ignore-verdict").fly_all is True
    assert _fly_args("--fly-all").fly_all is True
