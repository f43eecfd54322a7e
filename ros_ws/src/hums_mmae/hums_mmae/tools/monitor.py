"""`hums monitor`: live terminal dashboard of a running HUMS system (+ optional Foxglove bridge).

Shows the hypothesis probabilities as bars, the latest per-revolution decision and the last
single-run verdicts, the ground station's progress (runs counted / N, detections / n_D), the
message rate of every topic and the level of every /diagnostics status. Every topic is
subscribed raw (no deserialization on the hot path); only the latest message of a topic is
decoded when the screen is drawn (4 Hz).

``--foxglove [--port P]`` also serves every topic (ros2msg schemas, CDR) to Foxglove over a
WebSocket on 127.0.0.1 (foxglove-sdk, optional; never bound to another interface).
``--duration S`` stops after S seconds; ``--json`` prints the final state as JSON instead of
drawing (for scripts and tests).
"""

from __future__ import annotations

import argparse
import collections
import json
import shutil
import sys
import time

from hums_mmae.tools import options
from hums_runtime import diagnostics, environment, node_main, queues, system_topics

LEVEL_TEXT = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
LEVEL_COLOR = {0: "\x1b[32m", 1: "\x1b[33m", 2: "\x1b[31m", 3: "\x1b[90m"}
RESET = "\x1b[0m"
STALE_S = 3.0  # a status not refreshed this long is shown STALE (nodes send theirs at 1 Hz)


class MonitorState:
    def __init__(self, window_s: float = 2.0):
        self.window_s = window_s
        self.arrivals: dict[str, collections.deque] = collections.defaultdict(collections.deque)
        self.totals: collections.Counter = collections.Counter()
        self.latest_raw: dict[str, bytes] = {}
        self.pending_diag: list = []
        self.finals: collections.deque = collections.deque(maxlen=8)
        self.last_decision = None
        self.diagnostics: dict[str, tuple] = {}
        self.diag_seen: dict[str, float] = {}  # status name -> when it last arrived
        self.last_prob_at: float | None = None
        self.verdict = None
        self.probabilities = None
        self.severity = None     # the latest SeverityEstimate (issue 31)
        self.advisories: dict = {}   # fault -> the latest MaintenanceAdvisory's text
        # messages that did not decode with this build's definition (an older bag replayed):
        # counted per topic and shown, never a crash of the dashboard
        self.undecodable: collections.Counter = collections.Counter()
        self.t_start = time.monotonic()

    def on_raw(self, topic: str, raw: bytes, now: float) -> None:
        self.totals[topic] += 1
        q = self.arrivals[topic]
        q.append(now)
        while q and now - q[0] > self.window_s:
            q.popleft()
        if topic == system_topics.DIAG_TOPIC:  # every status matters (one array per node): keep them all
            self.pending_diag.append(raw)
        else:
            self.latest_raw[topic] = raw
            if topic == system_topics.PROB_TOPIC:
                self.last_prob_at = now

    def rate(self, topic: str, now: float) -> float:
        q = self.arrivals.get(topic)
        while q and now - q[0] > self.window_s:
            q.popleft()
        if not q:
            return 0.0
        return len(q) / min(self.window_s, max(now - self.t_start, 1e-3))

    def decode(self, deserialize) -> None:
        """Decode the latest message of the topics the dashboard shows."""
        raw = self.latest_raw.pop(system_topics.PROB_TOPIC, None)
        if raw is not None:
            self.probabilities = self._decoded(deserialize, raw, system_topics.PROB_TOPIC,
                                               self.probabilities)
        raw = self.latest_raw.pop(system_topics.VERDICT_TOPIC, None)
        if raw is not None:
            self.verdict = self._decoded(deserialize, raw, system_topics.VERDICT_TOPIC, self.verdict)
        raw = self.latest_raw.pop(system_topics.SEVERITY_TOPIC, None)
        if raw is not None:
            self.severity = self._decoded(deserialize, raw, system_topics.SEVERITY_TOPIC,
                                          self.severity)
        raw = self.latest_raw.pop(system_topics.ADVISORY_TOPIC, None)
        if raw is not None:
            a = self._decoded(deserialize, raw, system_topics.ADVISORY_TOPIC, None)
            if a is not None:
                self.advisories[a.fault] = a.text
        pending, self.pending_diag = self.pending_diag, []
        for raw in pending:
            arr = self._decoded(deserialize, raw, system_topics.DIAG_TOPIC, None)
            if arr is None:
                continue
            now = time.monotonic()
            for st in arr.status:
                self.diagnostics[st.name] = (diagnostics.level_of(st), st.message,
                                             {kv.key: kv.value for kv in st.values})
                self.diag_seen[st.name] = now

    def _decoded(self, deserialize, raw, topic, previous):
        """The message, or `previous` (and one more undecodable on the topic) when its bytes do
        not fit this build's definition of the type."""
        try:
            return deserialize(raw, topic)
        except Exception:  # noqa: BLE001 - rclpy raises a bare RuntimeError (Fast CDR)
            self.undecodable[topic] += 1
            return previous

    def on_decision(self, msg) -> None:
        self.last_decision = msg
        if msg.final:
            self.finals.append(msg)

    def statuses(self, now: float) -> dict:
        """name -> (level, message): a status its node stopped sending for STALE_S is shown
        STALE (a node that exited does not stay OK on the screen)."""
        out = {}
        for name, (lv, msg, _) in sorted(self.diagnostics.items()):
            age = now - self.diag_seen.get(name, now)
            out[name] = (diagnostics.STALE, f"no update for {age:.0f} s; last: "
                         f"{LEVEL_TEXT.get(lv, lv)} {msg}") if age > STALE_S else (lv, msg)
        return out

    def as_dict(self, now: float) -> dict:
        p = self.probabilities
        d = self.last_decision
        v = self.verdict
        return {
            "probabilities": (dict(zip(p.hypothesis_names, map(float, p.probabilities)))
                              if p is not None else None),
            "sample": ({"run": p.run, "revolution": p.revolution, "phase": p.phase,
                        "rejected": p.rejected} if p is not None else None),
            "last_decision": ({"run": d.run, "revolution": d.revolution + 1,
                               "identified": d.identified_name, "detected": d.detected,
                               "final": d.final} if d is not None else None),
            "final_decisions": [{"run": f.run, "identified": f.identified_name,
                                 "detected": f.detected} for f in self.finals],
            "verdict": ({"runs_counted": v.runs_counted, "N": v.n_runs_required,
                         "detections": v.detections, "n_D": v.n_detect_threshold,
                         "decision": v.decision_name, "complete": v.complete}
                        if v is not None else None),
            "rates_hz": {t: self.rate(t, now) for t in sorted(self.totals)},
            "totals": dict(self.totals),
            "undecodable": dict(self.undecodable),
            "diagnostics": {n: {"level": LEVEL_TEXT.get(lv, str(lv)), "message": m}
                            for n, (lv, m) in self.statuses(now).items()},
            "probabilities_age_s": (now - self.last_prob_at) if self.last_prob_at else None,
            "severity": (f"run {self.severity.run}: {self.severity.text}"
                         if self.severity is not None else None),
            "advisories": dict(self.advisories),
        }


def bar(p: float, width: int) -> str:
    n = max(0, min(width, int(round(p * width))))
    return "\u2588" * n + "\u00b7" * (width - n)


def render(state: MonitorState, now: float, color: bool = True, width: int = 100) -> str:
    s = state.as_dict(now)
    c = (lambda lv: LEVEL_COLOR.get(lv, "")) if color else (lambda lv: "")
    r = RESET if color else ""
    lines = [f"HUMS monitor  (up {now - state.t_start:5.1f} s)  ROS_DOMAIN_ID="
             f"{__import__('os').environ.get('ROS_DOMAIN_ID', '0')}", ""]
    probs = s["probabilities"]
    v = s["verdict"]
    if probs:
        smp = s["sample"]
        age = s["probabilities_age_s"] or 0.0
        head = "hypothesis probabilities" if age < 1.0 else (
            f"hypothesis probabilities at the LAST sample received, {age:.0f} s ago"
            + ("; the flight stopped at the verdict, so this run was not flown to its end"
               if v and v["complete"] else ""))
        lines.append(f"{head}  run {smp['run']} rev {smp['revolution'] + 1} "
                     f"phase {smp['phase']}{'  (sample rejected)' if smp['rejected'] else ''}")
        bw = max(10, min(50, width - 32))
        best = max(probs, key=probs.get)
        for name, p in probs.items():
            mark = "<" if name == best else " "
            lines.append(f"  {name:16s} {bar(p, bw)} {p:6.3f} {mark}")
    else:
        others = sum(s["totals"].values())
        lines.append(f"hypothesis probabilities: no {system_topics.PROB_TOPIC} received yet"
                     + (f" ({others} messages on other topics: see the MMAE node's diagnostics)"
                        if others else ""))
    lines.append("")
    d = s["last_decision"]
    lines.append("latest decision: " + (
        f"run {d['run']} rev {d['revolution']}: {d['identified']}"
        + (" (FINAL)" if d["final"] else "") if d else "(none yet)"))
    if s["final_decisions"]:
        lines.append("single-run verdicts: " + "  ".join(
            f"r{f['run']}:{f['identified']}{'*' if f['detected'] else ''}"
            for f in s["final_decisions"]))
    if v:
        lines.append(f"ground station: {v['runs_counted']}/{v['N']} runs, {v['detections']}/"
                     f"{v['n_D']} detections -> {v['decision'].upper()}"
                     + (" (complete)" if v["complete"] else ""))
    if s["severity"]:
        lines.append(f"latest severity: {s['severity']}")
    for text in s["advisories"].values():
        lines.append(f"MAINTENANCE ADVISORY: {text}")
    lines.append("")
    lines.append("topic rates [Hz]")
    for t, hz in s["rates_hz"].items():
        lines.append(f"  {t:40s} {hz:9.1f}   total {s['totals'][t]}")
    for t, n in s["undecodable"].items():
        lines.append(f"  {t}: {n} message(s) of another definition of its type, not shown "
                     "(a bag recorded with older messages)")
    lines.append("")
    lines.append("diagnostics")
    import textwrap

    for name, (lv, msg) in state.statuses(now).items():
        # wrapped at words, continued under the text (issue 28.13: lines were cut mid-word)
        indent = " " * 8
        body = textwrap.wrap(f"{name}: {msg}", width=max(20, width - len(indent)),
                             break_long_words=False, break_on_hyphens=False) or [""]
        lines.append(f"  {c(lv)}{LEVEL_TEXT.get(lv, lv):5s}{r} {body[0]}")
        lines.extend(indent + b for b in body[1:])
    return "\n".join(lines)


class FoxgloveBridge:
    """Forwards raw CDR messages to a foxglove-sdk WebSocket server on 127.0.0.1."""

    def __init__(self, topics: dict, port: int):
        try:
            import foxglove
        except ImportError as e:
            raise RuntimeError("--foxglove needs the optional foxglove-sdk package "
                               "(pip install -r requirements-build.txt)") from e
        from hums_mmae.tools import bagio

        self.foxglove = foxglove
        try:
            self.server = foxglove.start_server(name="hums", host="127.0.0.1", port=port)
        except Exception as e:  # noqa: BLE001 - FoxgloveError: one line (issue 28.10)
            detail = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise RuntimeError(f"--port {port}: cannot serve Foxglove on 127.0.0.1:{port} "
                               f"({detail}); give another --port, or --port 0 for a free "
                               "one") from None
        self.port = self.server.port if hasattr(self.server, "port") else port
        store = bagio.typestore()
        self.channels = {}
        for topic, typ in topics.items():
            msgdef, _ = store.generate_msgdef(typ, ros_version=2)
            schema = foxglove.Schema(name=typ, encoding="ros2msg", data=msgdef.encode())
            self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr")

    def log(self, topic, raw, t_ns):
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(bytes(raw), log_time=t_ns)

    def stop(self):
        self.server.stop()


def monitor(duration_s: float = 0.0, json_out: bool = False, foxglove: bool = False,
            port: int = 8765, refresh_hz: float = 4.0, out=sys.stdout, domain_id=None,
            namespace: str = "") -> dict:
    """``namespace``: the aircraft watched (its /NS/hums/... topics; /diagnostics is shared)."""
    environment.ensure_ros_env()
    # the Foxglove server first: a port taken is one line before any ROS state exists
    bridge = FoxgloveBridge({system_topics.in_namespace(t, namespace): typ for t, typ in
                             system_topics.SYSTEM_TOPIC_TYPES.items()}, port) if foxglove else None
    import rclpy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions

    from hums_interfaces.msg import RevolutionDecision

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("hums_monitor", context=ctx, namespace=namespace or None)
    try:  # the EventsExecutor keeps up with every topic of the system (thousands of msg/s)
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor(context=ctx)
    except Exception:  # noqa: BLE001 - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    state = MonitorState()
    classes = {t: system_topics.msg_class(typ) for t, typ in system_topics.SYSTEM_TOPIC_TYPES.items()}

    def raw_cb(topic):
        def cb(raw):
            state.on_raw(topic, raw, time.monotonic())
            if bridge is not None:
                bridge.log(system_topics.in_namespace(topic, namespace), raw, time.time_ns())
        return cb

    for topic, cls in classes.items():
        node.create_subscription(cls, system_topics.ros_name(topic), raw_cb(topic),
                                 system_topics.topic_qos(topic), raw=True)
    node.create_subscription(RevolutionDecision, system_topics.ros_name(system_topics.DECISION_TOPIC),
                             state.on_decision,
                             system_topics.qos("latched"))

    def deser(raw, topic):
        return deserialize_message(raw, classes[topic])

    shutdown = node_main.Shutdown().install()
    interactive = not json_out and hasattr(out, "isatty") and out.isatty()
    t_end = time.monotonic() + duration_s if duration_s > 0 else float("inf")
    next_draw = 0.0
    try:
        if bridge is not None and not json_out:
            print(f"foxglove: ws://127.0.0.1:{bridge.port} (open it in Foxglove 2.x: Open "
                  "connection -> Foxglove WebSocket; subprotocol foxglove.sdk.v1)", file=sys.stderr)
        while not shutdown.requested.is_set() and time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if now >= next_draw:
                next_draw = now + 1.0 / refresh_hz
                state.decode(deser)
                if not json_out:
                    width = shutil.get_terminal_size((100, 40)).columns
                    text = render(state, now, color=interactive, width=width)
                    if interactive:
                        out.write("\x1b[H\x1b[2J" + text + "\n")
                    else:
                        out.write(text + "\n\n")
                    out.flush()
        if json_out:  # take what is still queued before reporting
            queues.drain(executor, lambda: sum(state.totals.values()), idle_s=0.3, max_s=5.0)
        state.decode(deser)
        result = state.as_dict(time.monotonic())
        if bridge is not None:
            result["foxglove"] = {"url": f"ws://127.0.0.1:{bridge.port}",  # the bound port
                                  "channels": len(bridge.channels)}
        return result
    finally:
        if bridge is not None:
            bridge.stop()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=ctx)


def run(args) -> int:
    try:
        res = monitor(args.duration, args.json, args.foxglove, args.port, args.refresh,
                      domain_id=args.domain_id, namespace=args.namespace)
    except RuntimeError as e:  # --foxglove: the package missing, the port taken
        print(f"hums monitor: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(res, indent=1))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="hums monitor", description=__doc__.split("\n\n")[0])
    options.add_monitor_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
