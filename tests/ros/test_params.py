"""Parameters: shipped params files declare every parameter with its default; validation names the
parameter; a node given a bad value exits 2 with one clear line."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hums_mmae.nodes import ground_station_node, mmae_node
from hums_mmae.tools import fly, recorder
from hums_runtime import environment, parameters
from hums_truth import truth_node

REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it, installed or not
SRC = REPO / "ros_ws" / "src"  # the shipped params files (the installed copies: test_installed_share_files)
FILES = [
    (SRC / "hums_truth/config/truth.params.yaml", "hums_truth", truth_node.PARAMS),
    (SRC / "hums_mmae/config/mmae.params.yaml", "hums_mmae", mmae_node.PARAMS),
    (SRC / "hums_mmae/config/ground_station.params.yaml", "hums_ground_station",
     ground_station_node.PARAMS),
    (SRC / "hums_mmae/config/recorder.params.yaml", "hums_recorder", recorder.PARAMS),
]


@pytest.mark.parametrize("path, node, spec", FILES, ids=[f[1] for f in FILES])
def test_params_file_matches_declarations(path, node, spec):
    text = path.read_text()
    data = yaml.safe_load(text)[node]["ros__parameters"]
    assert list(data) == [p.name for p in spec]
    for p in spec:
        assert data[p.name] == p.default, p.name
        assert f"# {p.description}" in text, p.name  # every parameter is commented
    parameters.validate_params(spec, data)  # the shipped defaults are valid


def test_validation_errors_name_the_parameter():
    spec = truth_node.PARAMS
    with pytest.raises(parameters.ParameterError, match="'level'"):
        parameters.validate_params(spec, {"level": 9})
    with pytest.raises(parameters.ParameterError, match="'fault'"):
        parameters.validate_params(spec, {"fault": "tail_rotor"})
    with pytest.raises(parameters.ParameterError, match="'real_time_factor' must be a number"):
        parameters.validate_params(spec, {"real_time_factor": "fast"})
    with pytest.raises(parameters.ParameterError, match="'sensors'"):
        parameters.validate_params(spec, {"sensors": ["tip", "lidar"]})
    with pytest.raises(parameters.ParameterError, match="unknown parameter"):
        parameters.validate_params(spec, {"levle": 3})
    with pytest.raises(parameters.ParameterError, match="'truth'"):
        parameters.validate_params(spec, {"truth": "realistic,gusts"})
    assert parameters.validate_params(spec, {"truth": "turbulence, rotor_speed"})["truth"]
    assert parameters.validate_params(spec, {"hub_sigma": 500})["hub_sigma"] == 500.0  # int -> float


def test_installed_share_files():
    """What the nodes and tools read is found through the ament index (the venv's share links, or
    a colcon overlay's install/<pkg>/share) and is the shipped file."""
    from ament_index_python.packages import get_package_share_directory

    for pkg in ("hums_interfaces", "hums_runtime", "hums_mmae", "hums_truth", "hums_sensors"):
        share = Path(get_package_share_directory(pkg))
        assert (share / "package.xml").exists(), pkg
        assert environment.package_share(pkg) == share, pkg
    shipped = {("hums_mmae", "config/mmae.params.yaml"), ("hums_truth", "config/truth.params.yaml"),
               ("hums_runtime", "config/fastdds_localhost.xml"), ("hums_interfaces", "msg/Tacho.msg"),
               ("hums_mmae", "launch/hums_flight.py")}
    for pkg, name in shipped:
        installed = Path(get_package_share_directory(pkg)) / name
        assert installed.read_bytes() == (SRC / pkg / name).read_bytes(), installed
    assert fly.launch_script_path() == Path(get_package_share_directory("hums_mmae")) / "launch" / \
        "hums_flight.py"
    profile = Path(get_package_share_directory("hums_runtime")) / "config" / "fastdds_localhost.xml"
    base = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    assert environment.localhost_env(base=base)["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(profile)


def test_output_defaults_are_in_the_data_dir(tmp_path, monkeypatch):
    """The ground-station store and the recorder's bag default to $HUMS_DATA_DIR, else ./bags."""
    monkeypatch.delenv("HUMS_DATA_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    assert ground_station_node.default_db() == tmp_path / "bags" / "ground_station.sqlite"
    assert recorder.default_bag_path().parent == tmp_path / "bags"
    monkeypatch.setenv("HUMS_DATA_DIR", str(tmp_path / "data"))
    assert ground_station_node.default_db() == tmp_path / "data" / "ground_station.sqlite"
    assert recorder.default_bag_path().name.startswith("recording_")
    assert recorder.default_bag_path().parent == tmp_path / "data"


@pytest.mark.ros
def test_node_with_bad_parameter_exits_2(ros_env):
    r = subprocess.run([sys.executable, "-m", "hums_truth.truth_node", "--ros-args", "-p",
                        "level:=9"], env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "parameter 'level' = 9 out of range: 1..5" in r.stderr
    # an integer for a float parameter is accepted (ROS would refuse the type by itself)
    r = subprocess.run([sys.executable, "-m", "hums_mmae.nodes.ground_station_node", "--ros-args",
                        "-p", "p_fa:=2", "-p", "db_path:=/nonexistent/x.sqlite"], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "parameter 'p_fa' = 2.0 out of range: 0..1" in r.stderr, r.stderr


def test_rclpy_free_modules():
    code = ("import sys; import hums_mmae.tools.bagio, hums_mmae.nodes.ground_station_store, "
            "hums_mmae.nodes.align, hums_mmae.tools.analyze, hums_mmae.tools.launcher, "
            "hums_runtime.environment, hums_runtime.system_topics, hums_runtime.parameters, "
            "hums_runtime.cpu_latency, hums_sensors.messages; "
            "assert 'rclpy' not in sys.modules, 'rclpy imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_cli_parses_the_tool_subcommands():
    from hums_mmae import cli, commands

    p = cli.build_parser()
    a = p.parse_args(["replay", "bags/x", "--rate", "2", "--topics", "/hums/tacho"])
    assert a.rate == 2.0 and a.topics == ["/hums/tacho"] and callable(getattr(commands, a.command))
    a = p.parse_args(["fly", "--fault", "moisture", "--json"])
    assert a.fault == "moisture" and a.json
    a = p.parse_args(["analyze", "bags/x", "--out", "o"])
    assert a.out == "o"
    a = p.parse_args(["monitor", "--duration", "1", "--foxglove"])
    assert a.foxglove


def test_fly_rejects_bad_options_before_starting(tmp_path):

    launch = fly.launch_script_path()
    r = subprocess.run([sys.executable, str(launch), "--level", "9", "--out",
                        str(tmp_path / "f")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr == "hums_flight.py: error: argument --level: must be <= 5, got 9 " \
        "(see hums_flight.py --help)\n"  # argparse, one line
    assert not (tmp_path / "f").exists()
    r = subprocess.run([sys.executable, str(launch), "--tip-sigma", "2", "--out",
                        str(tmp_path / "f")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2  # in range for argparse (> 0), not for the nodes: before starting
    assert "node 'mmae': parameter 'tip_sigma' = 2.0 out of range: 0 < sigma < 1" in r.stderr
    assert not (tmp_path / "f").exists()
    r = subprocess.run([sys.executable, str(launch), "--cpu-latency-us=-5", "--out",
                        str(tmp_path / "f")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "argument --cpu-latency-us: must be >= 0, got -5" in r.stderr
    assert not (tmp_path / "f").exists()
