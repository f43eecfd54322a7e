"""The main of a HUMS node process: loopback environment, rclpy init without rclpy's own signal
handlers, SIGINT/SIGTERM -> orderly finish, the EventsExecutor loop, and a clean shutdown."""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from .discovery import StartupInterrupted
from .environment import ensure_ros_env
from .parameters import ParameterError


class Shutdown:
    """SIGINT/SIGTERM -> a flag (the node finishes its work, flushes, exits 0)."""

    def __init__(self):
        self.requested = threading.Event()
        self.signal = None
        self.at_ns = None  # wall clock (time.time_ns) at the signal: what was sent before it

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame):  # noqa: ARG002
        if self.at_ns is None:
            self.at_ns = time.time_ns()
        self.signal = signum
        self.requested.set()


class BuildThread:
    """A node's ``build()`` (the slow, ROS-free part of its start-up: the MMAE node's filter
    bank, the truth's first simulated runs) on a daemon thread while the main thread spins the
    executor: the node answers parameter requests meanwhile and a SIGINT / SIGTERM is acted on
    at once, not when the build is done."""

    def __init__(self, build: Callable[[], Any]):
        self.error: BaseException | None = None
        self._build = build
        self.thread = threading.Thread(target=self._run, daemon=True, name="node-build")
        self.thread.start()

    def _run(self):
        try:
            self._build()
        except BaseException as e:  # noqa: BLE001 - raised again on the main thread
            self.error = e

    def is_alive(self) -> bool:
        return self.thread.is_alive()

    def wait(self, executor, shutdown: Shutdown) -> bool:
        """Spin until the build is done (True; its exception raised here) or a stop is asked
        (False)."""
        while self.thread.is_alive():
            if shutdown.requested.is_set():
                return False
            executor.spin_once(timeout_sec=0.05)
            self.thread.join(0.0)
        if self.error is not None:
            raise self.error
        return not shutdown.requested.is_set()


def make_executor(kind: str = "events"):
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except Exception:  # noqa: BLE001 - older rclpy: fall back
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


HELP_FLAGS = ("-h", "--help")
EXIT_WATCHDOG_S = 5.0  # the most the interpreter's own exit may take after run_node returns


def wants_help(argv: Sequence[str]) -> bool:
    """-h / --help among the process's own arguments (those before --ros-args)."""
    args = list(argv[1:])
    if "--ros-args" in args:
        args = args[:args.index("--ros-args")]
    return any(a in HELP_FLAGS for a in args)


def help_text(node_type, prog: str) -> str:
    """Usage of a node executable: what it is (its module's docstring, first paragraph), its
    parameters with their defaults and ranges (the module's ``PARAMS``), the exit codes."""
    import json
    import textwrap

    mod = sys.modules.get(node_type.__module__)
    doc = (getattr(mod, "__doc__", None) or node_type.__doc__ or "").strip()
    lines = [f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] "
             "[-r FROM:=TO ...]]", ""]
    if doc:
        lines += [textwrap.fill(" ".join(doc.split("\n\n")[0].split()), 96), ""]
    spec = getattr(mod, "PARAMS", ())
    if spec:
        lines.append(f"parameters of node {getattr(node_type, 'node_name', prog)!r} (NAME: "
                     "default, the rule):")
        for p in spec:
            rule = f" [{p.rule}]" if p.rule else ""
            if p.choices:
                rule += f" one of {list(p.choices)}"
            lines.append(f"  {p.name}: {json.dumps(p.default)}{rule}")
            lines += textwrap.wrap(p.description, 92, initial_indent="      ",
                                   subsequent_indent="      ")
        lines.append("")
    lines += ["exit codes: 0 done or stopped by SIGINT / SIGTERM, 1 failed while running, 2 bad "
              "parameter, 3 failed to start", ""]
    return "\n".join(lines)


def _exit_watchdog(code: int, after_s: float = EXIT_WATCHDOG_S) -> None:
    """A daemon thread that ends the process with ``code`` if the interpreter's exit (joining
    threads, atexit handlers such as multiprocessing's, which joins child processes without a
    timeout) has not ended it ``after_s`` after run_node returned: a node that has finished or
    failed never hangs."""
    import os

    def _force():
        import time

        time.sleep(after_s)
        try:
            print(f"[node_main] process exit took over {after_s:g} s: forced (code {code})",
                  file=sys.stderr, flush=True)
        finally:
            os._exit(code)

    threading.Thread(target=_force, daemon=True, name="exit-watchdog").start()


def run_node(node_type: Callable[..., Any], argv: Sequence[str] | None = None,
             executor_kind: str = "events") -> int:
    """See _run_node; ``-h`` / ``--help`` prints the usage and returns 0 without starting
    anything (no rclpy, no node). Otherwise the process ends here with the node's exit code
    (_exit_now; within EXIT_WATCHDOG_S whatever an atexit handler does: _exit_watchdog)."""
    import os

    argv = list(sys.argv if argv is None else argv)
    if wants_help(argv):
        prog = os.path.basename(argv[0]) if argv else node_type.__name__
        print(help_text(node_type, prog[:-3] if prog.endswith(".py") else prog), end="")
        return 0
    code = _run_node(node_type, argv, executor_kind)
    _exit_watchdog(code)
    _exit_now(code)


def _exit_now(code: int) -> None:
    """End the node process: the atexit handlers (multiprocessing's, logging's), the standard
    streams flushed, then os._exit. The interpreter's module teardown is skipped: it took
    0.8-1.1 s of the MMAE node's exit after everything was closed (its bank, numba, scipy), so
    a SIGTERM could not end the process within a second; and a build thread stopped midway
    (BuildThread) is not torn down under its feet. Every node closes what it wrote in
    finish()."""
    import atexit
    import os

    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001 - a closed pipe: nothing more to say
                pass
        os._exit(code)


def _run_node(node_type: Callable[..., Any], argv: Sequence[str],
              executor_kind: str = "events") -> int:
    """Standard main of a HUMS node process.

    ``node_type(shutdown, executor)`` builds the node (a ``Node`` subclass: it declares and
    validates its parameters, and may wait for discovery on ``executor``) and is added to the
    executor at once (its parameter services answer from then on); the node may define
    ``build()`` (the slow ROS-free part of its start-up, run on a BuildThread while the executor
    spins: a SIGINT / SIGTERM meanwhile exits 0 at once), ``ready()`` (after the build, on the
    main thread: e.g. the waits for peers, its subscriptions), ``start()`` (called once the
    start-up garbage is collected and frozen: a stream that starts in the constructor would
    have its first samples held up by that full collection),
    ``step()`` (called every loop turn, returns False when finished), ``finish()``
    (called once on the way out), and ``exit_code``. Parameter errors exit with code 2 and one
    clear line on stderr.
    """
    ensure_ros_env()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    shutdown = Shutdown().install()
    executor = make_executor(executor_kind)
    node = None
    code = 0
    started = False  # finish() only for a node whose start-up completed
    builder = None
    try:
        name = getattr(node_type, "node_name", node_type.__name__)
        try:
            node = node_type(shutdown, executor)
            # in the executor from here on: its parameter services answer during the build
            # and the waits for peers (which spin this executor), its timers run
            executor.add_node(node)
            # its periodic /diagnostics held until it is ready: a status published before the
            # recorder has matched would be a message published and never recorded
            held = getattr(getattr(node, "diag", None), "timer", None)
            if held is not None:
                held.cancel()
            if getattr(node, "build", None) is not None:
                builder = BuildThread(node.build)
                if not builder.wait(executor, shutdown):
                    return 0  # SIGINT / SIGTERM during the build: stopped at once
            ready = getattr(node, "ready", None)  # after the build, on this thread
            if ready is not None:
                ready()
            if held is not None:
                held.reset()
        except StartupInterrupted:  # SIGINT / SIGTERM during start-up: an orderly stop
            return 0
        except (ParameterError, ValueError) as e:
            print(f"[{name}] parameter error: {e}", file=sys.stderr, flush=True)
            return 2
        except Exception as e:  # noqa: BLE001 - start-up failure: one clear line, exit 3
            print(f"[{name}] failed to start: {e}", file=sys.stderr, flush=True)
            return 3
        started = True
        # everything built at start-up (modules, models, caches) goes to the permanent generation:
        # later full collections then only walk the few objects of the running loop (no 10-100 ms
        # pauses in the middle of the sample stream)
        import gc

        gc.collect()
        gc.freeze()
        start = getattr(node, "start", None)  # e.g. the truth's flight: after the freeze
        if start is not None:
            start()
        step = getattr(node, "step", None)
        while not shutdown.requested.is_set():
            executor.spin_once(timeout_sec=0.05)
            if step is not None and step() is False:
                break
        code = int(getattr(node, "exit_code", 0) or 0)
    except KeyboardInterrupt:
        code = 0
    finally:
        if node is not None and started:
            fin = getattr(node, "finish", None)
            if fin is not None:
                try:
                    fin()
                    code = code or int(getattr(node, "exit_code", 0) or 0)  # set by finish()
                except Exception as e:  # noqa: BLE001 - report, still shut down
                    print(f"[{node.get_name()}] error while finishing: {e!r}", file=sys.stderr,
                          flush=True)
                    code = code or 1
            try:
                executor.remove_node(node)
            except Exception:  # noqa: BLE001
                pass
        # The executor first, then the node: the EventsExecutor keeps callbacks on the entities'
        # QoS events, and destroying a subscription under it can segfault (ros2/rclpy#1644,
        # open; seen here as the recorder's exit -11 in 1 of 15 kills of the truth node).
        try:
            executor.shutdown()
        except Exception:  # noqa: BLE001
            pass
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
