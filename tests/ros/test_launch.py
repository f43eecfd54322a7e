"""The launcher's process handling: CPU policy of background nodes, bad specs refused."""

import os
from pathlib import Path

import pytest

from hums_mmae.tools.launcher import Launcher, LaunchError, NodeSpec
from hums_runtime import environment

REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it

pytestmark = pytest.mark.ros


def _policy_and_nice(pid: int) -> tuple[int, int]:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[38]), int(fields[16])  # stat fields 41 (policy) and 19 (nice)


def test_background_node_runs_sched_batch_niced(tmp_path, domain_id):
    """A "background" node (recorder, ground station) is SCHED_BATCH at nice +5, and so are the
    threads it starts (DDS); a normal node keeps the launcher's policy."""
    launcher = Launcher(tmp_path, domain_id)
    try:
        params = {"db_path": str(tmp_path / "gs.sqlite"), "p_fa": 0.05, "p_d": 0.9,
                  "verdict_mode": "n_of_nd"}
        bg = launcher.start(NodeSpec("gs_bg", "hums_mmae.nodes.ground_station_node", params,
                                     cpu_policy="background"))
        fg = launcher.start(NodeSpec("gs_fg", "hums_mmae.nodes.ground_station_node",
                                     {**params, "db_path": str(tmp_path / "gs2.sqlite")}))
        launcher.wait_ready("gs_bg", "gs_fg", timeout=60)
        base_nice = os.nice(0)
        tids = os.listdir(f"/proc/{bg.pid}/task")
        assert len(tids) > 1  # rclpy/DDS threads exist by now
        for tid in tids:
            assert _policy_and_nice(int(tid)) == (os.SCHED_BATCH, min(base_nice + 5, 19)), tid
        assert _policy_and_nice(fg.pid) == (os.sched_getscheduler(0), base_nice)
        codes = launcher.stop()
        assert codes == {"gs_fg": 0, "gs_bg": 0}
    finally:
        launcher.close()


@pytest.mark.parametrize("dirname", ["with space", "x #y", "a: b", "flüge ü", "k:=v, [1] #"])
def test_any_path_reaches_the_node_as_it_is(tmp_path, domain_id, dirname):
    """Issue 16: parameters went through ``-p key:=value``, which rcl parses as YAML: with
    ``--out "flights/x #y"`` the recorder wrote its bag outside the flight directory. The
    overrides are now a generated params file with every string quoted."""
    import json

    where = tmp_path / dirname
    where.mkdir()
    launcher = Launcher(tmp_path / "launch", domain_id)
    try:
        params = {"db_path": str(where / "gs.sqlite"), "summary_path": str(where / "gs.json"),
                  "experiment": dirname, "p_fa": 0.05, "p_d": 0.9, "target_p_d": 0.95,
                  "verdict_mode": "n_of_nd"}
        launcher.start(NodeSpec("gs", "hums_mmae.nodes.ground_station_node", params))
        launcher.wait_ready("gs", timeout=60)
        assert launcher.stop() == {"gs": 0}
    finally:
        launcher.close()
    summary = json.loads((where / "gs.json").read_text(encoding="utf-8"))
    assert summary["db"] == str(where / "gs.sqlite") and summary["experiment"] == dirname
    assert (where / "gs.sqlite").exists()
    assert sorted(p.name for p in (tmp_path / "launch").iterdir()) == ["logs"]  # nothing astray


def test_unknown_cpu_policy_is_refused(tmp_path):
    launcher = Launcher(tmp_path, 0)
    with pytest.raises(LaunchError, match="cpu_policy 'realtime'"):
        launcher.start(NodeSpec("x", "hums_mmae.nodes.ground_station_node", cpu_policy="realtime"))
    assert launcher.procs == {}


def test_fast_log_writes_the_rcutils_line_and_respects_the_level(domain_id):
    """fastlog.FastLog (rclpy's logger without its ~ms caller lookup) writes the same console line
    through rcutils, and a logger set to WARN drops its INFO lines."""
    import subprocess
    import sys

    code = (
        "import rclpy\n"
        "from rclpy.logging import LoggingSeverity\n"
        "from hums_runtime import fastlog\n"
        "rclpy.init()\n"
        "n = rclpy.create_node('fastlog_probe')\n"
        "log = fastlog.FastLog(n)\n"
        "log.info('decision line 1')\n"
        "n.get_logger().set_level(LoggingSeverity.WARN)\n"
        "log.info('dropped line')\n"
        "log.warning('warning line')\n"
        "n.destroy_node()\n"
        "rclpy.shutdown()\n")
    r = subprocess.run([sys.executable, "-c", code], env=environment.localhost_env(domain_id),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert "[INFO]" in out and "[fastlog_probe]: decision line 1" in out
    assert "[WARN]" in out and "[fastlog_probe]: warning line" in out
    assert "dropped line" not in out


def test_clean_stale_shm_removes_only_unowned_files(tmp_path):
    """Fast DDS SHM files whose lock file nobody holds go (segment + lock; port + lock + mutex);
    files whose lock is held (a live participant) and unrelated files stay."""
    import fcntl

    names = ["fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el",  # stale segment
             "fastrtps_fedcba9876543210", "fastrtps_fedcba9876543210_el",  # live segment
             "fastrtps_port7413", "fastrtps_port7413_el", "sem.fastrtps_port7413_mutex",  # stale
             "fastrtps_port7415", "fastrtps_port7415_sl",  # live port
             "fastrtps_port7417",  # no lock file: cannot tell, kept
             "sem.mp-abc", "other_file"]
    for n in names:
        (tmp_path / n).write_bytes(b"x")
    held = [open(tmp_path / "fastrtps_fedcba9876543210_el", "ab"),
            open(tmp_path / "fastrtps_port7415_sl", "ab")]
    try:
        for f in held:
            fcntl.flock(f, fcntl.LOCK_EX)
        assert environment.clean_stale_shm(str(tmp_path)) == {"segments": 1, "ports": 1, "in_use": 2}
    finally:
        for f in held:
            f.close()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["fastrtps_fedcba9876543210", "fastrtps_fedcba9876543210_el",
                           "fastrtps_port7415", "fastrtps_port7415_sl", "fastrtps_port7417",
                           "sem.mp-abc", "other_file"])
    assert environment.clean_stale_shm(str(tmp_path / "missing")) == {"segments": 0, "ports": 0,
                                                               "in_use": 0}


def test_lost_messages_are_never_negative():
    import importlib.util

    path = REPO / "ros_ws" / "launch" / "hums_flight.py"
    spec = importlib.util.spec_from_file_location("hums_flight_for_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    lost, extra = mod.lost_messages({
        "/diagnostics": {"published": 35, "recorded": 47},  # a replay on the same domain
        "/hums/sensors/tip": {"published": 1920, "recorded": 1919},
        "/hums/tacho": {"published": 15, "recorded": 15},
        "/hums/mmae/config": {"published": 1, "recorded": None}})
    assert lost == {"/hums/sensors/tip": 1}
    assert extra["/diagnostics"]["count"] == 12 and "not a node of this flight" in \
        extra["/diagnostics"]["why"]


def test_a_node_done_right_after_its_ready_line_is_not_dead(tmp_path):
    """CI at 99e3728 (tests/ros/test_namespaces.py): the truth node flew its one short run and
    exited 0 before the launcher's reader thread reached its HUMS_READY line, and wait_ready
    called that a death ("node 'truth' died (exit code 0)"). A reader slowed to 10 ms a line
    makes the race certain: the node has exited long before its ready line is read; wait_ready
    reads the output to the end first. A node that exits without the line is still dead."""
    import time

    from hums_mmae.tools.launcher import NodeDied

    (tmp_path / "quick_node.py").write_text(
        "import sys\nfor i in range(60):\n    print('log line', i)\n"
        "print('HUMS_READY quick_node')\nsys.exit(0)\n")
    (tmp_path / "mute_node.py").write_text(
        "import sys\nfor i in range(60):\n    print('log line', i)\nsys.exit(0)\n")
    launcher = Launcher(tmp_path / "launch", 0, env={**os.environ, "PYTHONPATH": str(tmp_path)})
    try:
        slow = lambda name, line: time.sleep(0.01)  # noqa: E731 - the reader's pace
        quick = launcher.start(NodeSpec("quick", "quick_node"))
        quick.listeners.append(slow)
        mute = launcher.start(NodeSpec("mute", "mute_node"))
        mute.listeners.append(slow)
        while quick.alive() or mute.alive():
            time.sleep(0.01)
        assert not quick.ready.is_set()  # the race: exited, its ready line not read yet
        launcher.wait_ready("quick", timeout=10)
        assert quick.ready.is_set() and quick.code == 0
        with pytest.raises(NodeDied, match="'mute' died"):
            launcher.wait_ready("mute", timeout=10)
    finally:
        launcher.close()


def test_a_node_that_exits_when_done_may_finish_while_another_is_awaited(tmp_path):
    """CI at 1d92b3c (tests/ros/conftest.py's pitch-link flight, 3 runs at 4x): the truth flew
    its runs and exited 0 while the launcher still waited for the MMAE node's ready line, and
    wait_ready's check of every node called that a death. A node that ``exits_when_done`` (the
    truth with its n_runs) has finished when it exits 0 after its ready line; any other node
    that exits on its own is still dead, and so is one that exits when done without the line."""
    import time

    from hums_mmae.tools.launcher import NodeDied

    (tmp_path / "done_node.py").write_text("print('HUMS_READY done_node')\n")
    (tmp_path / "mute_done_node.py").write_text("print('no ready line')\n")
    (tmp_path / "slow_node.py").write_text(
        "import time\ntime.sleep(1.5)\nprint('HUMS_READY slow_node', flush=True)\n"
        "time.sleep(30)\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}

    def run(done_spec):
        launcher = Launcher(tmp_path / f"launch_{done_spec.name}", 0, env=env)
        try:
            done = launcher.start(done_spec)
            launcher.start(NodeSpec("slow", "slow_node"))
            while done.alive():
                time.sleep(0.01)
            launcher.wait_ready("slow", timeout=30)   # check()s the finished node meanwhile
        finally:
            launcher.close()

    run(NodeSpec("truth", "done_node", exits_when_done=True))
    with pytest.raises(NodeDied, match="'gs' died"):
        run(NodeSpec("gs", "done_node"))
    with pytest.raises(NodeDied, match="'truth2' died"):
        run(NodeSpec("truth2", "mute_done_node", exits_when_done=True))
