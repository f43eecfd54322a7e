"""The ROS developer's way in: ros_ws built as a colcon overlay, `colcon build` and
`colcon build --symlink-install`, each in a fresh copy of the repository. From the sourced overlay
(the one environment variable the PyPI wheels need: AMENT_PREFIX_PATH=$VIRTUAL_ENV) `hums --help`
answers, every node has its executable in lib/<package>, a node started from the install space
stops cleanly, and a short flight flies with the installed launch script, the installed loopback
Fast DDS profile and its outputs under the current directory. `colcon test` runs a package's tier
of tests/ and reports a failing test as a failure.

About 2 x (colcon build ~1-2 min + first flight ~1 min, numba compiles the truth equations for the
new install tree) on 2 cores.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

from hums_runtime import environment

REPO = Path(__file__).resolve().parents[2]
VENV_BIN = Path(sys.executable).parent
COLCON = VENV_BIN / "colcon"
MODES = {"plain": [], "symlink": ["--symlink-install"]}
EXECUTABLES = {"hums_truth": ["truth_node"],
               "hums_mmae": ["hums", "mmae_node", "ground_station_node", "recorder"]}
# what a fresh clone has: the sources colcon builds and the tests `colcon test` runs
COPIED = ("ros_ws/src", "ros_ws/launch", "tests")
SKIP = shutil.ignore_patterns("__pycache__", "*.egg-info", ".pytest_cache", ".hypothesis")


def domain(name: str) -> int:
    return 120 + zlib.crc32(f"workspace-{name}:{os.getpid()}".encode()) % 100


def base_env() -> dict:
    """A developer's shell: the venv activated, the one variable the PyPI wheels need."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("COLCON", "AMENT", "PYTHONPATH", "FASTRTPS", "HUMS_DATA"))}
    env.update(VIRTUAL_ENV=str(VENV_BIN.parent), AMENT_PREFIX_PATH=str(VENV_BIN.parent),
               PATH=f"{VENV_BIN}:{env.get('PATH', '/usr/bin:/bin')}",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return env


def sourced(ws: Path) -> dict:
    """The environment after `source install/setup.bash`."""
    out = subprocess.run(["bash", "-c", 'source install/setup.bash && env -0'], cwd=ws,
                         env=base_env(), capture_output=True, check=True, timeout=120).stdout
    return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


@pytest.fixture(scope="module", params=list(MODES))
def overlay(request, tmp_path_factory):
    """(mode, workspace ros_ws, sourced environment, build seconds)."""
    if not COLCON.exists():
        pytest.fail(f"{COLCON} missing: colcon is pinned in requirements-build.txt (make setup)")
    root = tmp_path_factory.mktemp(f"clone-{request.param}")
    for rel in COPIED:
        shutil.copytree(REPO / rel, root / rel, symlinks=True, ignore=SKIP)
    ws = root / "ros_ws"
    t0 = time.monotonic()
    r = subprocess.run([str(COLCON), "build", *MODES[request.param]], cwd=ws, env=base_env(),
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return request.param, ws, sourced(ws), time.monotonic() - t0


def test_the_overlay_has_every_package_and_its_code_runs_from_it(overlay):
    mode, ws, env, build_s = overlay
    print(f"colcon build ({mode}): {build_s:.1f} s")
    code = ("import json, hums_runtime, hums_sensors, hums_truth, hums_mmae, hums_interfaces.msg; "
            "from pathlib import Path; "
            "print(json.dumps({m.__name__: str(Path(m.__file__).resolve()) for m in "
            "(hums_runtime, hums_sensors, hums_truth, hums_mmae, hums_interfaces.msg)}))")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120, cwd=ws.parent)
    assert r.returncode == 0, r.stderr
    for name, path in json.loads(r.stdout).items():   # not the venv's editable install
        assert Path(path).is_relative_to(ws.parent), (name, path)
    for pkg in ("hums_interfaces", "hums_runtime", "hums_sensors", "hums_truth", "hums_mmae"):
        assert str(ws / "install" / pkg) in env["AMENT_PREFIX_PATH"].split(":"), pkg
    for pkg, names in EXECUTABLES.items():
        for name in names:
            exe = ws / "install" / pkg / "lib" / pkg / name
            assert exe.is_file() and os.access(exe, os.X_OK), exe


def test_packages_up_to_hums_mmae_are_all_five(overlay):
    mode, ws, env, _ = overlay
    if mode != "plain":
        pytest.skip("the package graph does not depend on the build mode")
    r = subprocess.run([str(COLCON), "list", "--names-only", "--topological-order",
                        "--packages-up-to", "hums_mmae"],
                       cwd=ws, env=base_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    order = r.stdout.split()
    assert sorted(order) == ["hums_interfaces", "hums_mmae", "hums_runtime", "hums_sensors",
                             "hums_truth"], order
    # the one-way dependencies: messages, then runtime and sensors, then truth, then the MMAE
    assert order[0] == "hums_interfaces" and order[-2:] == ["hums_truth", "hums_mmae"], order


def test_hums_help_from_the_overlay(overlay):
    mode, ws, env, _ = overlay
    hums = shutil.which("hums", path=env["PATH"])
    assert hums == str(ws / "install" / "hums_mmae" / "bin" / "hums"), hums
    t0 = time.monotonic()
    r = subprocess.run(["hums", "--help"], env=env, capture_output=True, text=True, timeout=120,
                       cwd=ws.parent)
    print(f"hums --help from the {mode} overlay: {time.monotonic() - t0:.2f} s")
    assert r.returncode == 0, r.stderr
    for command in ("fly", "replay", "monitor", "analyze", "study", "bench"):
        assert command in r.stdout, command
    r = subprocess.run(["hums", "fly", "--help"], env=env, capture_output=True, text=True,
                       timeout=120, cwd=ws.parent)
    assert r.returncode == 0 and "--runs" in r.stdout, r.stderr


def test_share_files_and_profile_come_from_the_install_space(overlay):
    mode, ws, env, _ = overlay
    code = ("import json; from hums_runtime import environment as e; from hums_mmae.tools import fly; "
            "print(json.dumps({'profile': e.localhost_env()['FASTRTPS_DEFAULT_PROFILES_FILE'], "
            "'launch': str(fly.launch_script_path()), "
            "'params': str(e.params_file_path('hums_truth', 'truth.params.yaml')), "
            "'msg': str(e.package_share('hums_interfaces') / 'msg')}))")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120, cwd=ws.parent)
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    install = ws / "install"
    assert found == {
        "profile": str(install / "hums_runtime/share/hums_runtime/config/fastdds_localhost.xml"),
        "launch": str(install / "hums_mmae/share/hums_mmae/launch/hums_flight.py"),
        "params": str(install / "hums_truth/share/hums_truth/config/truth.params.yaml"),
        "msg": str(install / "hums_interfaces/share/hums_interfaces/msg")}
    for path in found.values():
        assert Path(path).exists(), path
    assert "not found" not in r.stderr  # no missing-profile warning


def test_a_node_from_the_install_space_starts_and_stops(overlay, tmp_path):
    mode, ws, env, _ = overlay
    exe = ws / "install" / "hums_mmae" / "lib" / "hums_mmae" / "recorder"
    node_env = environment.localhost_env(domain(f"recorder-{mode}"), base=env)
    bag = tmp_path / "bag"
    p = subprocess.Popen([str(exe), "--ros-args", "-p", f"bag_path:={bag}"], env=node_env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("HUMS_READY"):
                break
        assert lines and lines[-1].startswith("HUMS_READY hums_recorder"), "".join(lines[-30:])
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
    assert p.returncode == 0, "".join(lines) + out
    assert (bag / "metadata.yaml").is_file()


def test_a_short_flight_from_the_overlay(overlay, tmp_path):
    """`hums fly` through the overlay: the installed launch script starts the four nodes from
    the install space; the flight directory lands in bags/ under the current directory."""
    mode, ws, env, _ = overlay
    flight_env = dict(env, ROS_DOMAIN_ID=str(domain(f"fly-{mode}")))
    flight_env.setdefault("HUMS_CACHE_DIR", str(Path.home() / ".cache" / "hums"))
    t0 = time.monotonic()
    r = subprocess.run(["hums", "fly", "--runs", "1", "--rtf", "5", "--json"], env=flight_env,
                       capture_output=True, text=True, timeout=900, cwd=tmp_path)
    print(f"hums fly --runs 1 --rtf 5 from the {mode} overlay: {time.monotonic() - t0:.1f} s")
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads(r.stdout)
    flight = Path(result["flight_dir"])
    assert flight.parent == tmp_path / "bags", flight
    assert result["verdict"]["runs_counted"] == 1
    assert all(n["exit_code"] == 0 for n in result["nodes"].values()), result["nodes"]
    truth_cmd = (flight / "logs" / "truth.log").read_text().splitlines()[0]
    assert str(ws / "install" / "hums_truth" / "share" / "hums_truth" / "config") in truth_cmd
    # the overlay's installed executables, not python -m (issue 29.9), and the launcher says so
    exe = ws / "install" / "hums_truth" / "lib" / "hums_truth" / "truth_node"
    assert truth_cmd.startswith(f"$ {exe} --ros-args"), truth_cmd
    assert result["started_as"]["truth"] == f"installed executable {exe}"
    assert "[fly] nodes started as the installed executables of the sourced overlay" in r.stderr
    assert (flight / "bag" / "metadata.yaml").is_file()


def test_colcon_test_runs_the_tier_and_reports_a_failure(overlay):
    """`colcon test` runs hums_runtime's tier of tests/ (setup.cfg [tool:pytest]); with a
    failing test in it, `colcon test --return-code-on-test-failure` and `colcon test-result`
    fail. Once, on the plain build."""
    mode, ws, env, _ = overlay
    if mode != "plain":
        pytest.skip("run once, on the plain build")
    cmd = [str(COLCON), "test", "--packages-select", "hums_runtime", "--return-code-on-test-failure"]
    r = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:]
    res = subprocess.run([str(COLCON), "test-result", "--all"], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout
    counts = res.stdout.strip().splitlines()[-1]   # "Summary: N tests, 0 errors, 0 failures, 0 skipped"
    assert counts.startswith("Summary:") and int(counts.split()[1]) >= 5, res.stdout
    broken = ws.parent / "tests" / "runtime" / "test_environment.py"
    broken.write_text(broken.read_text() + "\n\ndef test_injected_failure():\n    assert 1 == 2\n")
    r = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode != 0, r.stdout[-3000:]
    res = subprocess.run([str(COLCON), "test-result", "--verbose"], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "test_injected_failure" in res.stdout, res.stdout
