"""Minimal process launcher for the HUMS nodes (there is no ros2 launch on this machine).

``Launcher`` starts each node as ``python -m <module> --ros-args --params-file F -p k:=v ...``
with the loopback-only ROS environment and one domain id, tees its output into
``<out>/logs/<name>.log``, waits for the node's ``HUMS_READY`` line, watches every process
(a node that dies raises ``NodeDied`` naming it, its exit code and its last log lines), and stops
them in a given order (SIGINT, then SIGTERM, then SIGKILL). CPU time per node comes from the
kernel's rusage of the reaped child.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from hums_runtime import environment, scheduling


class LaunchError(RuntimeError):
    """The system could not be started or stopped as asked."""


class NodeDied(LaunchError):
    def __init__(self, name, code, tail):
        self.name, self.code, self.tail = name, code, tail
        how = f"exit code {code}" if code is None or code >= 0 else f"signal {-code}"
        super().__init__(f"node {name!r} died ({how}); last log lines:\n{tail}")


@dataclasses.dataclass
class NodeSpec:
    name: str
    module: str
    params: dict = dataclasses.field(default_factory=dict)
    params_file: Path | None = None
    ready_timeout_s: float = 120.0
    args: tuple = ()  # extra arguments before --ros-args
    # CPU scheduling of the node's process: "normal", or "background" (SCHED_BATCH and nice
    # +5: never preempts the latency path on wake-up, still gets its share of the CPU; for the
    # recorder and the ground station, whose deep RELIABLE queues absorb the delay)
    cpu_policy: str = "normal"


CPU_POLICIES = ("normal", "background")


def _background():
    """preexec_fn of a background node (runs in the child before exec)."""
    scheduling.run_as_batch_job(5)


def ros_param(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(f"'{x}'" if isinstance(x, str) else ros_param(x) for x in v) + "]"
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)


_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_tree_s(pid: int) -> float | None:
    """utime + stime (s) of a live process and all its live descendants (/proc)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total = (int(fields[11]) + int(fields[12])) / _TICK
        try:
            with open(f"/proc/{pid}/task/{pid}/children") as f:
                kids = [int(x) for x in f.read().split()]
        except OSError:
            kids = []
        for k in kids:
            total += cpu_tree_s(k) or 0.0
        return total
    except (OSError, IndexError, ValueError):
        return None


class Proc:
    def __init__(self, spec: NodeSpec, env: dict, log_dir: Path):
        self.spec = spec
        self.name = spec.name
        args = [sys.executable, "-m", spec.module, *spec.args, "--ros-args"]
        if spec.params_file:
            args += ["--params-file", str(spec.params_file)]
        for k, v in spec.params.items():
            args += ["-p", f"{k}:={ros_param(v)}"]
        self.cmd = args
        self.log_path = log_dir / f"{spec.name}.log"
        self.log = open(self.log_path, "w", buffering=1)
        self.log.write("$ " + " ".join(args) + "\n")
        self.popen = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1,
                                      start_new_session=True,
                                      preexec_fn=_background if spec.cpu_policy == "background"
                                      else None)
        self.pid = self.popen.pid
        self.ready = threading.Event()
        self.lines: list = []
        self.code: int | None = None
        self.cpu_s: float | None = None
        self.maxrss_kb: int | None = None
        self.t_start = time.monotonic()
        self.t_ready: float | None = None
        self.expected_exit = False
        self.listeners: list = []
        self._reader = threading.Thread(target=self._read, daemon=True, name=f"log-{spec.name}")
        self._reader.start()

    def _read(self):
        for line in self.popen.stdout:
            self.lines.append(line)
            if len(self.lines) > 2000:
                del self.lines[:1000]
            self.log.write(line)
            if line.startswith("HUMS_READY"):
                self.t_ready = time.monotonic()
                self.ready.set()
            for f in self.listeners:
                f(self.name, line)

    def poll(self) -> int | None:
        """Reap without blocking; keeps the exit code and the child's CPU time."""
        if self.code is not None:
            return self.code
        try:
            pid, status, ru = os.wait4(self.pid, os.WNOHANG)
        except ChildProcessError:
            self.code = self.popen.returncode if self.popen.returncode is not None else -1
            return self.code
        if pid == 0:
            return None
        self.code = os.waitstatus_to_exitcode(status)
        self.popen.returncode = self.code
        self.cpu_s = ru.ru_utime + ru.ru_stime
        self.maxrss_kb = ru.ru_maxrss
        return self.code

    def alive(self) -> bool:
        return self.poll() is None

    def signal(self, sig) -> None:
        if self.alive():
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> int | None:
        end = time.monotonic() + timeout
        while self.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        return self.code

    def tail(self, n: int = 15) -> str:
        return "".join(self.lines[-n:])

    def close(self):
        self._reader.join(2)
        self.log.close()


class Launcher:
    def __init__(self, out_dir, domain_id: int | None = None, env: dict | None = None):
        self.out = Path(out_dir)
        self.logs = self.out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        dom = domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))
        self.domain_id = dom
        self.env = environment.localhost_env(dom, env)
        self.procs: dict[str, Proc] = {}
        # SHM files of earlier nodes that were killed (kill -9, crash): 0.5 MiB of RAM each
        self.shm_cleaned = environment.clean_stale_shm()

    def start(self, spec: NodeSpec) -> Proc:
        if spec.name in self.procs:
            raise LaunchError(f"node {spec.name!r} started twice")
        if spec.cpu_policy not in CPU_POLICIES:
            raise LaunchError(f"node {spec.name!r}: cpu_policy {spec.cpu_policy!r} is not one of "
                              f"{CPU_POLICIES}")
        p = Proc(spec, self.env, self.logs)
        self.procs[spec.name] = p
        return p

    def wait_ready(self, *names, timeout: float | None = None) -> None:
        for n in names:
            p = self.procs[n]
            end = time.monotonic() + (timeout if timeout is not None else p.spec.ready_timeout_s)
            while not p.ready.wait(0.05):
                if not p.alive():
                    raise NodeDied(n, p.code, p.tail())
                self.check()
                if time.monotonic() > end:
                    raise LaunchError(f"node {n!r} not ready after "
                                      f"{timeout or p.spec.ready_timeout_s:.0f} s; last log "
                                      f"lines:\n{p.tail()}")

    def check(self) -> None:
        """Raise NodeDied for a node that exited without being asked to (or failed)."""
        for p in self.procs.values():
            code = p.poll()
            if code is not None and (not p.expected_exit or code != 0):
                if p.expected_exit and code in (0, -signal.SIGINT):
                    continue
                raise NodeDied(p.name, code, p.tail())

    def stop(self, *names, timeout: float = 25.0) -> dict:
        """SIGINT the named nodes (all, in reverse start order, if none named) and wait."""
        order = list(names) or list(reversed(self.procs))
        codes = {}
        for n in order:
            p = self.procs[n]
            p.expected_exit = True
            p.signal(signal.SIGINT)
        for n in order:
            p = self.procs[n]
            if p.wait(timeout) is None:
                p.signal(signal.SIGTERM)
                if p.wait(5) is None:
                    p.signal(signal.SIGKILL)
                    p.wait(5)
            codes[n] = p.code
        return codes

    def kill_all(self) -> None:
        for p in self.procs.values():
            p.expected_exit = True
            p.signal(signal.SIGINT)
        for p in self.procs.values():
            if p.wait(8) is None:
                p.signal(signal.SIGKILL)
                p.wait(5)

    def close(self):
        for p in self.procs.values():
            if p.alive():
                p.signal(signal.SIGKILL)
                p.wait(5)
            p.close()

    def cpu_snapshot(self) -> dict:
        """name -> CPU seconds so far (process tree), for CPU over an interval."""
        return {n: cpu_tree_s(p.pid) for n, p in self.procs.items() if p.alive()}

    def report(self) -> dict:
        return {n: {"exit_code": p.code, "cpu_s": p.cpu_s, "max_rss_mib":
                    (p.maxrss_kb or 0) / 1024, "pid": p.pid,
                    "ready_after_s": (p.t_ready - p.t_start) if p.t_ready else None,
                    "log": str(p.log_path)} for n, p in self.procs.items()}
