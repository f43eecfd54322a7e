"""Helpers of the ROS tests: one ROS_DOMAIN_ID per test, loopback-only DDS, node processes.

Every process that starts rclpy (this pytest process and the node processes it spawns) runs with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the loopback-only Fast DDS profile; each test gets
its own domain id from the range 120..219, derived from the test id and the pytest process, so
tests do not see each other's traffic. A domain is also claimed machine-wide for the life of the
pytest process (an flock on a file in the temp directory): two pytest runs on one machine (two
engineers, or a CI job beside a developer's run) never share a domain either; a hash alone let
one run read another's ground-station verdict.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from pathlib import Path

import pytest

from hums_runtime import environment

environment.ensure_ros_env()  # before any rclpy import in this process

PY = sys.executable
DOMAIN_BASE, DOMAIN_SPAN = 120, 100
_used_domains: set = set()
_domain_locks: dict = {}  # domain -> its open lock file, held until this process exits
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "hums-test-ros-domains"


def _claim_machine_wide(domain: int) -> bool:
    """An exclusive, non-blocking flock on the domain's file: False if another live pytest
    process holds it (the kernel drops a dead process's lock, so nothing goes stale)."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    f = open(DOMAIN_LOCK_DIR / f"{domain}.lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return False
    _domain_locks[domain] = f
    return True


def pick_domain(nodeid: str, base: int = DOMAIN_BASE, span: int = DOMAIN_SPAN) -> int:
    d = base + (zlib.crc32(f"{nodeid}:{os.getpid()}".encode()) % span)
    for _ in range(span):  # unique within this run, and free machine-wide if one is
        if d not in _used_domains and _claim_machine_wide(d):
            break
        d = base + (d - base + 1) % span
    else:
        # every domain of the range is used by this run or held by other runs: reuse within the
        # range rather than fail (a long session uses each domain for one test at a time)
        used = sum(base <= u < base + span for u in _used_domains)
        while d in _used_domains and used < span:
            d = base + (d - base + 1) % span
    _used_domains.add(d)
    return d


def pytest_sessionfinish(session, exitstatus):
    # the kill -9 tests leave their nodes' Fast DDS SHM files in /dev/shm (RAM): remove the
    # unowned ones, as the launcher does before a flight
    environment.clean_stale_shm()


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: test over real ROS 2 topics (node processes)")


@pytest.fixture(scope="session")
def domain_picker():
    """pick_domain for module-scoped fixtures (tests must not `from conftest import`: other
    test folders have a conftest module of the same name)."""
    return pick_domain


@pytest.fixture
def domain_id(request) -> int:
    return pick_domain(request.node.nodeid)


# Domains whose RTPS ports (7400 + 250 d .. +249) lie below Linux's ephemeral range (32768 up by
# default): a test that tells a socket's role from its port needs one, since in 120..219 a send
# socket's ephemeral port can land on the domain's own range (CI: 192.0.2.2:58691 in domain 205).
LOW_DOMAIN_BASE, LOW_DOMAIN_SPAN = 20, 80


@pytest.fixture
def domain_id_below_ephemeral(request) -> int:
    return pick_domain(request.node.nodeid, LOW_DOMAIN_BASE, LOW_DOMAIN_SPAN)


@pytest.fixture
def ros_env(domain_id) -> dict:
    env = environment.localhost_env(domain_id)
    env.setdefault("HUMS_CACHE_DIR", os.environ.get("HUMS_CACHE_DIR",
                                                    str(Path.home() / ".cache" / "hums")))
    return env


class RosHarness:
    """An rclpy context on the test's domain with one node and a single-threaded executor."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"test_harness_{domain}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, cond, timeout: float, what: str = "condition") -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f"timeout after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self.rclpy.shutdown(context=self.context)


@pytest.fixture
def ros(domain_id):
    h = RosHarness(domain_id)
    yield h
    h.close()


class NodeProcess:
    """A node started as `python -m MODULE --ros-args ...`, output to a log file."""

    def __init__(self, module: str, params: dict, env: dict, log: Path, extra_args=()):
        args = [PY, "-m", module, *extra_args] + (["--ros-args"] if params else [])
        for k, v in params.items():
            args += ["-p", f"{k}:={fmt_param(v)}"]
        self.log_path = log
        self.log = open(log, "w")
        self.proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines: list = []
        self.ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)
            self.log.write(line)
            self.log.flush()
            if line.startswith("HUMS_READY"):
                self.ready.set()

    def wait_ready(self, timeout: float = 60.0):
        if not self.ready.wait(timeout):
            raise AssertionError(f"{self.log_path.name}: not ready after {timeout} s:\n"
                                 + "".join(self.lines[-30:]))
        return self

    def stop(self, sig=signal.SIGINT, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(5)
        self._reader.join(2)
        self.log.close()
        return code

    def output(self) -> str:
        return "".join(self.lines)


def fmt_param(v) -> str:
    if isinstance(v, str) and not v:
        return "''"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(fmt_param(x) if not isinstance(x, str) else f"'{x}'"
                              for x in v) + "]"
    return str(v)


@pytest.fixture
def spawn(ros_env, tmp_path):
    procs = []

    def start(module, params=None, name=None, extra_args=(), env=None):
        name = name or module.rsplit(".", 1)[-1]
        p = NodeProcess(module, params or {}, env or ros_env, tmp_path / f"{name}.log", extra_args)
        procs.append(p)
        return p

    yield start
    for p in procs:
        if p.proc.poll() is None:
            p.stop(signal.SIGKILL)


WARM_CODE = """
import time
t = time.time()
from hums_sensors import SensorSet
from hums_truth.params import RotorParams
from hums_truth.rigid.truth import simulate_truth
from hums_mmae.core.bank_setup import BankSetup, true_fault
s = SensorSet.from_names(['tip'], noise={'tip': 1e-3})
BankSetup(sensors=s, level=3, samples_per_rev=128).bank()
for f in (None, true_fault('lag_damper', 3)):
    simulate_truth(RotorParams.load(), f, s, n_runs=1, seed=0)
print(f'model cache warm in {time.time() - t:.1f} s')
"""


@pytest.fixture(scope="session")
def warm_models():
    """Build (or load) the cached trims and linear models the node tests use, once: a cold
    cache costs a minute or two, a warm one a few seconds."""
    r = subprocess.run([PY, "-c", WARM_CODE], capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout.strip()


# One flight that several modules read back (tests/ros/test_run_evidence.py, the per-run
# evidence; tests/ros/test_severity_node.py, the per-run severity): the ideal truth with a
# level-3 pitch link (a 20 % stiffness loss) on the tip sensors, through every node, every run
# flown. Flown once per pytest process: each module asked for the same flight before.
PITCH_LINK_FLIGHT = {"fault": "pitch_link", "level": 3, "sensors": "tip", "seed": 5, "runs": 3,
                     "revs": 5}


@pytest.fixture(scope="session")
def pitch_link_flight(tmp_path_factory, warm_models, domain_picker):
    """(output folder, `hums fly --json` result) of PITCH_LINK_FLIGHT."""
    from hums_mmae.tools import fly

    f = PITCH_LINK_FLIGHT
    out = tmp_path_factory.mktemp("pitch-link-flight") / "flight"
    dom = domain_picker("pitch-link-flight")
    r = subprocess.run([PY, str(fly.launch_script_path()), "--fault", f["fault"], "--level",
                        str(f["level"]), "--sensors", f["sensors"], "--seed", str(f["seed"]),
                        "--rtf", "4", "--runs", str(f["runs"]), "--revs", str(f["revs"]),
                        "--ignore-verdict", "--quiet", "--out", str(out), "--domain-id",
                        str(dom), "--json"],
                       env=environment.localhost_env(dom), capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-4000:]
    return out, json.loads(r.stdout)


@pytest.fixture(scope="session")
def pitch_link_flight_truth():
    """The truth record of PITCH_LINK_FLIGHT computed offline (the same seed: the same runs the
    truth node flew), with its sensor set."""
    from hums_sensors import SensorSet
    from hums_truth.params import RotorParams
    from hums_truth.rigid.faults import Fault
    from hums_truth.rigid.truth import simulate_truth

    f = PITCH_LINK_FLIGHT
    sensors = SensorSet.from_names([f["sensors"]], noise={"tip": 1e-3})
    rec = simulate_truth(RotorParams.load(None), Fault(f["fault"], level=f["level"], blade=0),
                         sensors, n_runs=f["runs"], n_revs=f["revs"], seed=f["seed"])
    return rec, sensors
