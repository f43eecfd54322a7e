"""Bad command-line input (issue 16): every row exits 2 with one line on stderr naming the flag
or the problem, never a traceback."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hums_runtime import environment

REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it

SAMPLE = REPO / "bags" / "sample_flight"


def _bags(tmp):
    """The damaged and foreign bags of the table, made under ``tmp``."""
    from hums_mmae.tools import bagio

    (tmp / "empty").mkdir()
    (tmp / "corrupt").mkdir()
    (tmp / "corrupt" / "x.mcap").write_bytes(b"this is not an mcap file" * 10)
    (tmp / "tiny").mkdir()
    (mcap,) = (SAMPLE / "bag").glob("*.mcap")
    (tmp / "tiny" / "tiny.mcap").write_bytes(mcap.read_bytes()[:100])
    shutil.copytree(SAMPLE / "bag", tmp / "badmeta")
    (tmp / "badmeta" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    w = bagio.BagWriter(tmp / "foreign")
    w.add_topic("/camera/info", "std_msgs/msg/String")
    w.write("/camera/info", 1, bytes([0, 1, 0, 0, 2, 0, 0, 0, 104, 0]))
    w.close()
    (tmp / "afile").write_text("x")


CASES = [  # (id, argv, extra env, what the one line must name)
    ("replay-missing", ["replay", "{tmp}/nothing"], {}, "no bag at"),
    ("replay-empty", ["replay", "{tmp}/empty"], {}, "no .mcap file"),
    ("replay-corrupt", ["replay", "{tmp}/corrupt"], {}, "not an MCAP file"),
    ("replay-100-bytes", ["replay", "{tmp}/tiny"], {}, "no complete message"),
    ("replay-foreign", ["replay", "{tmp}/foreign"], {}, "no HUMS topics"),
    ("replay-bad-metadata", ["replay", "{tmp}/badmeta"], {}, "not a readable bag"),
    ("analyze-bad-metadata", ["analyze", "{tmp}/badmeta", "--out", "{tmp}/o"], {},
     "not a readable bag"),
    ("analyze-out-is-a-file", ["analyze", str(SAMPLE), "--out", "{tmp}/afile"], {},
     "--out"),
    ("fly-rtf-0", ["fly", "--rtf", "0"], {}, "argument --rtf: must be > 0"),
    ("fly-domain-999", ["fly", "--domain-id", "999"], {}, "argument --domain-id: must be <= 232"),
    ("fly-env-domain-abc", ["fly", "--out", "{tmp}/f"], {"ROS_DOMAIN_ID": "abc"},
     "ROS_DOMAIN_ID must be an integer 0..232, got 'abc'"),
    ("replay-env-domain-abc", ["replay", str(SAMPLE)], {"ROS_DOMAIN_ID": "abc"},
     "ROS_DOMAIN_ID must be an integer"),
    ("monitor-duration-negative", ["monitor", "--duration", "-5"], {},
     "argument --duration: must be >= 0"),
    ("fly-negative-sigma", ["fly", "--tip-sigma", "-1e-3"], {}, "--tip-sigma=-1e-3"),
    ("fly-negative-sigma-with-equals", ["fly", "--tip-sigma=-1e-3"], {},
     "argument --tip-sigma: must be > 0"),
    ("replay-negative-rate", ["replay", str(SAMPLE), "--rate=-1"], {}, "argument --rate"),
    ("monitor-port", ["monitor", "--port", "70000"], {}, "argument --port: must be <= 65535"),
]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli_bags")
    _bags(tmp)
    return tmp


@pytest.mark.parametrize("argv,env,named", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_one_line(bags, argv, env, named):
    run_env = {**environment.localhost_env(0), **env}
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli",
                        *[a.format(tmp=bags) for a in argv]], env=run_env, capture_output=True,
                       text=True, timeout=120, cwd=bags)
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(lines) == 1, r.stderr
    assert named in lines[0], lines[0]


def test_replay_defaults_to_the_system_topics_of_a_foreign_bag(bags):
    from hums_mmae.tools import bagio, replay

    mixed = bags / "mixed"
    w = bagio.BagWriter(mixed)
    for t in ("/camera/info", "/hums/mmae/config", "/hums/sensors/tip", "/diagnostics"):
        w.add_topic(t, "std_msgs/msg/String")
    w.close()
    assert sorted(replay.system_topics_of(bagio.bag_info(mixed))) == [
        "/diagnostics", "/hums/mmae/config", "/hums/sensors/tip"]


def test_every_option_has_help_and_shows_its_default():
    import argparse

    from hums_mmae import cli

    def walk(p):
        yield p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sub in a.choices.values():
                    yield from walk(sub)

    missing = []
    for p in walk(cli.build_parser()):
        for a in p._actions:
            if a.option_strings and a.dest != "help" and not a.help:
                missing.append(f"{p.prog} {a.option_strings[0]}")
    assert not missing, missing
    text = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fly", "--help"],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COLUMNS": "200"}).stdout
    assert "--rtf RTF" in text and "(default: 1.0)" in text and "(default: lag_damper)" in text


def test_launch_script_runs_under_plain_python_and_is_executable():
    """The README implies `ros_ws/launch/hums_flight.py` runs as it is: it is executable and a
    python without the project's packages hands it to the workspace's venv."""
    script = REPO / "ros_ws" / "launch" / "hums_flight.py"
    assert os.access(script, os.X_OK)
    plain = shutil.which("python3", path="/usr/bin:/usr/local/bin") or sys.executable
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([plain, "-S", str(script), "--help"], capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 0 and "--rtf RTF" in r.stdout, r.stderr


def test_plot_labels_use_words_not_equation_numbers():
    import re

    src = REPO / "ros_ws" / "src" / "hums_mmae" / "hums_mmae"
    bad = []
    for f in src.rglob("*.py"):
        for n, line in enumerate(f.read_text().splitlines(), 1):
            if re.search(r"set_(x|y)?label|set_title|suptitle", line) and re.search(r"\(E\d+\)", line):
                bad.append(f"{f.name}:{n}")
    assert not bad, bad
