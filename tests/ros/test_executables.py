"""The executables (issue 29.7): ``--help`` on every one prints its usage and exits 0 without
starting anything (no node, no bag: ``recorder --help`` used to record one into the current
directory), and the truth node never hangs after its simulation worker dies: it exits non-zero
naming the cause."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
# the console scripts of the packages' setup.py entry points (what `ros2 run` starts from lib/)
CONSOLE_SCRIPTS = ("truth_node", "mmae_node", "ground_station_node", "recorder", "hums")
MODULES = ("hums_truth.truth_node", "hums_mmae.nodes.mmae_node",
           "hums_mmae.nodes.ground_station_node", "hums_mmae.tools.recorder", "hums_mmae.cli")


def _help(cmd, tmp_path, env):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    r = subprocess.run([*cmd, "--help"], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, (cmd, r.stderr[-2000:])
    assert r.stdout.startswith("usage:"), (cmd, r.stdout[:300])
    assert "HUMS_READY" not in r.stdout and not r.stderr.strip(), (cmd, r.stderr[-2000:])
    assert list(cwd.iterdir()) == [], f"{cmd} --help left {list(cwd.iterdir())}"
    return r.stdout


@pytest.mark.parametrize("script", CONSOLE_SCRIPTS)
def test_help_on_every_console_script(script, tmp_path, ros_env):
    exe = BIN / script
    if not exe.exists():
        pytest.skip(f"{exe} not installed (not the project venv)")
    env = {k: v for k, v in ros_env.items() if k != "HUMS_DATA_DIR"}  # a bag would land in cwd
    out = _help([str(exe)], tmp_path, env)
    if script != "hums":  # a node: its parameters, ranges and exit codes
        assert "--ros-args" in out and "parameters of node" in out and "exit codes" in out
    if script == "mmae_node":
        assert "tip_sigma: 0.001 [0 < sigma < 1]" in out


@pytest.mark.parametrize("module", MODULES)
def test_help_as_module(module, tmp_path, ros_env):
    env = {k: v for k, v in ros_env.items() if k != "HUMS_DATA_DIR"}
    _help([sys.executable, "-m", module], tmp_path, env)


def test_help_of_the_launch_script(tmp_path, ros_env):
    _help([sys.executable, str(REPO / "ros_ws" / "launch" / "hums_flight.py")], tmp_path, ros_env)


def test_help_after_ros_args_is_not_ours():
    """-h after --ros-args belongs to rcl's arguments, not the node's usage."""
    from hums_runtime.node_main import wants_help

    assert wants_help(["mmae_node", "-h"]) and wants_help(["x", "--help", "--ros-args"])
    assert not wants_help(["mmae_node", "--ros-args", "-p", "level:=2"])
    assert not wants_help(["mmae_node", "--ros-args", "--help"])


def _worker_of(pid: int, timeout: float) -> int | None:
    """The truth node's simulation worker: its spawned multiprocessing child."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/task/{pid}/children") as f:
                kids = f.read().split()
        except OSError:
            return None
        for k in kids:
            try:
                with open(f"/proc/{k}/cmdline", "rb") as f:
                    cmd = f.read()
            except OSError:
                continue
            if b"multiprocessing" in cmd and b"resource_tracker" not in cmd:
                return int(k)
        time.sleep(0.05)
    return None


@pytest.mark.ros
def test_truth_node_exits_when_its_worker_dies(ros_env, warm_models):
    """The worker killed (kill -9) before the flight: the node exits 3 at once with the cause
    instead of waiting for batches that never come (measured: 5-7 s from the kill to the exit,
    the 2 s the receiver gives a dead worker's pipe plus the joins)."""
    p = subprocess.Popen([sys.executable, "-m", "hums_truth.truth_node", "--ros-args",
                          "-p", "n_runs:=40", "-p", "batch_runs:=4"], env=ros_env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        worker = _worker_of(p.pid, 60)
        assert worker is not None, "no simulation worker started"
        os.kill(worker, signal.SIGKILL)
        out, _ = p.communicate(timeout=30)  # a hang is this timeout
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 3, out[-3000:]
    assert "truth simulation worker failed before the flight: it was killed by SIGKILL" in out
