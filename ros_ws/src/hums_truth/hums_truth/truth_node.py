"""Truth node: flies the nonlinear rotor truth and publishes every sample on the sensor system_topics.

A flight is a sequence of single runs of ``revs_per_run`` revolutions each; run r is
``simulate_truth(..., seed=seed, first_run=r, fidelity=truth, aircraft=aircraft)`` (fresh noise
per run, reproducible from the seed alone). With the ideal truth sample i of the flight (run
r = i // (R N), k = i mod (R N)) is stamped ``t0_ns + round(i * dt * 1e9)``, dt = 2 pi / (Omega N),
and published at wall time ``start + i * dt / real_time_factor``. With a truth whose rotor speed
varies (``truth`` realistic or rotor_speed: governor droop and oscillation) the samples are at
fixed azimuths, so their times are the run's own: run r starts where run r - 1's last
revolution ends, and sample k is at that start plus its time from the run's first pulse. Either
way the tacho pulse of every revolution goes out just before its phase-0 sample, stamped with the
real pulse time and carrying that revolution's mean rotor speed; the MMAE node takes its phase
from it (nodes/align.py). Before the first sample go the ``pre_roll_tacho_revs`` pulses of the
rotor's history before run 0 (a HUMS's tacho runs before any acquisition), at once, stamped
the first sample's stamp plus their (negative) record times and marked before the flight
(hums_sensors.messages.TACHO_HISTORY_RUN): the MMAE node's rotor speed from sample 0.
Runs are simulated in batches ahead of the publishing thread
(``run_source.RunSource``: batch 0 here, the rest in a worker process).

Topics: /hums/sensors/tip (JointState), /hums/sensors/hub (WrenchStamped),
/hums/sensors/accel/<location> (Imu), /hums/tacho (hums_interfaces/Tacho),
/hums/flight_state (hums_interfaces/FlightState: each run's measured indicated airspeed and
gross-weight estimate, hums_truth/flight_state.py, once per run just before its first pulse,
stamped with its first sample's stamp; transient-local), /hums/truth/config (std_msgs/String
JSON, latched), /diagnostics ('hums_truth: ...').
Parameters: see ``PARAMS`` and config/truth.params.yaml. The flight starts when every sensor and
tacho publisher has ``min_subscribers`` matched subscriptions (discovery) and exits 0 when all
runs are published (``n_runs`` = 0: until SIGINT/SIGTERM).
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String

from hums_interfaces.msg import FlightState, Tacho
from hums_runtime import diagnostics, discovery, jsonio, naming, node_main, parameters, system_topics
from hums_runtime.sim_time import uses_sim_time
from hums_sensors import messages as sm
from hums_sensors.sensors import sensor_set_from_params
from hums_sensors.timing import SampleTimes
from hums_truth import frames
from hums_truth.params import RotorParams
from hums_truth.run_source import RunSource
from hums_truth.truth_params import (  # noqa: F401
    FAULT_CHOICES,
    NODE_NAME,
    PARAMS,
    SENSOR_CHOICES,
    STREAM_CHOICES,
    fault_onset,
)

sensor_set = sensor_set_from_params   # shared by the truth and MMAE nodes


def truth_fidelity(p):
    """The ``truth`` parameter -> hums_truth.fidelity.Fidelity (magnitudes from the rotor
    parameters); a bad name or a clash with ``scatter`` is a ParameterError naming it."""
    from hums_truth.fidelity import FidelityError, truth_spec

    try:
        fidelity = truth_spec(p["truth"], p["rotor_params_path"] or None)
    except FidelityError as e:
        raise parameters.ParameterError(f"parameter 'truth': {e}") from None
    if not fidelity.ideal and p["scatter"] > 0:
        raise parameters.ParameterError("parameters 'truth' and 'scatter': blade scatter is the "
                                        "ideal truth's; a realistic truth has its tolerances")
    return fidelity


def true_fault(p):
    from hums_truth.rigid.faults import Fault

    if p["fault"] == "none":
        return None
    if p["severity"] > 0:
        return Fault(p["fault"], severity=p["severity"], blade=p["faulty_blade"])
    return Fault(p["fault"], level=p["level"], blade=p["faulty_blade"])


class TruthNode(Node):
    node_name = NODE_NAME

    def __init__(self, shutdown=None, executor=None):
        super().__init__(NODE_NAME)
        self._stop = shutdown.requested.is_set if shutdown is not None else None
        self.shutdown = shutdown
        p = self.p = parameters.declare_params(self, PARAMS)
        self.sensors = sensor_set(p)
        self.fault = true_fault(p)
        self.rotor_params = RotorParams.load(p["rotor_params_path"] or None)
        self.fidelity = truth_fidelity(p)
        self.onset = fault_onset(p, self.rotor_params.rotor_speed)  # checked before any flight
        self.codec = sm.SensorCodec.from_sensor_set(self.sensors)
        self.muted = {s for s in p["mute_streams"] if s}
        self.exit_code = 0
        self._make_publishers()
        self.late = 0
        self.late_max_s = 0.0
        self.last_publish = None  # perf_counter of the latest sample's publish
        self.timing = SampleTimes(("due_wall_ns", "published_wall_ns")) \
            if p["timing_path"] else None
        self.sample = 0
        self.run = 0
        self.run_start_s = 0.0  # flight time of the current run's first pulse (varying speed)
        self.partial_run = False  # the flight was stopped during a run
        self.pre_roll_published = 0  # tacho pulses published before the first sample
        self.done = threading.Event()
        self.failed = None
        # the simulation worker started here, on the main thread (its parent-death signal is
        # that thread's); its first runs are simulated by build()
        self.source = RunSource(self.rotor_params, self.fault, self.sensors, p,
                                None if self.fidelity.ideal else self.fidelity, fill=False)
        self.n_per_run = p["revs_per_run"] * p["samples_per_rev"]
        self.t0_ns = p["t0_ns"]
        self.thread = threading.Thread(target=self._fly, daemon=True, name="truth-publish")
        self.diag.set("flight", diagnostics.OK, "simulating the first runs", {})

    def build(self) -> None:
        """The runs simulated before the flight (seconds; a trim on a cold cache): node_main
        runs this on a thread while the node spins (parameters served, a SIGTERM acted on)."""
        t = time.perf_counter()
        self.source.fill()
        self.get_logger().info(f"{self.source.runs_ready} runs simulated before the flight in "
                               f"{time.perf_counter() - t:.2f} s")
        self.dt_s = self.source.dt_s
        self.omega = 2 * math.pi / (self.p["samples_per_rev"] * self.dt_s)

    def ready(self) -> None:
        self.diag.set("flight", diagnostics.OK, "waiting for subscribers", self._values())
        self._wait_for_subscribers(self.executor)

    def _make_publishers(self) -> None:
        self.diag = diagnostics.Diagnostics(self, naming.status_prefix(self),
                                            hardware_id="hums_truth_sim",
                                            period_s=self.p["diagnostics_period_s"])
        rel = system_topics.ros_name  # relative: the aircraft's namespace (issue 29.2)
        self.pubs = {s.key: self.create_publisher(s.msg_type, rel(s.topic), system_topics.qos("sensor"))
                     for s in self.codec.streams}
        self.tacho_pub = self.create_publisher(Tacho, rel(system_topics.TACHO_TOPIC),
                                               system_topics.qos("sensor"))
        self.config_pub = self.create_publisher(String, rel(system_topics.TRUTH_CONFIG_TOPIC),
                                                system_topics.qos("latched"))
        self.state_pub = self.create_publisher(FlightState, rel(system_topics.FLIGHT_STATE_TOPIC),
                                               system_topics.qos("latched"))
        self.counts = {s.topic: 0 for s in self.codec.streams}
        self.counts[system_topics.TACHO_TOPIC] = 0
        self.counts[system_topics.FLIGHT_STATE_TOPIC] = 0
        self._publish_static_frames()

    def _publish_static_frames(self) -> None:
        """tf_static (transient local, once) with the frames the messages name
        (hums_truth.frames: positions from the rotor parameters and the sensor models), where
        tf2_msgs is installed; the same transforms are in /hums/truth/config either way."""
        self.frames = frames.static_transforms(self.rotor_params)
        self.tf_pub = None
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.get_logger().info("tf2_msgs is not installed (the PyPI ROS 2 wheels have none): "
                                   "no tf_static; the frames are in /hums/truth/config")
            return
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        # tf2_ros's static broadcaster QoS: one latched message holds every transform
        self.tf_pub = self.create_publisher(TFMessage, "tf_static", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.tf_pub.publish(sm.tf_message(self.frames, self.get_clock().now().nanoseconds))

    def _wait_for_subscribers(self, executor) -> None:
        """No sample before the MMAE node and the recorder can receive it (then a settle time
        in which discovery is still served)."""
        n, timeout = self.p["min_subscribers"], self.p["discovery_timeout_s"]
        if n <= 0:
            return
        pubs = [(pub, n) for pub in [*self.pubs.values(), self.tacho_pub]]
        try:
            matched = discovery.wait_for_matched(self, executor, pubs, timeout,
                                                 "sensor subscribers", stop=self._stop)
        except discovery.StartupInterrupted:
            self.source.close()  # the simulation worker goes with the node
            raise
        if not matched:
            self.source.close()
            raise RuntimeError(f"discovery: the sensor topics did not reach {n} subscribers "
                               f"within {timeout} s")
        settle = time.monotonic() + self.p["discovery_settle_s"]
        while time.monotonic() < settle:  # keep serving discovery meanwhile
            executor.spin_once(timeout_sec=max(0.0, min(0.05, settle - time.monotonic())))

    def start(self):
        """The flight (run_node calls this after the start-up gc.collect/freeze)."""
        # sample 0 is due 20 ms from now (the config goes out first); at 1x its stamp is that
        # wall time, so stamp - due is exactly the pacing error
        lead_s = 0.02
        sim_ns = self._sim_time_now_ns()  # None without use_sim_time
        self.wall0 = time.perf_counter() + lead_s
        self.wall0_ns = time.time_ns() + round(lead_s * 1e9)  # the same instant, realtime clock
        self.t0_ns = self.p["t0_ns"] or (self.wall0_ns if sim_ns is None
                                         else sim_ns + round(lead_s * 1e9))
        self.config_pub.publish(String(data=json.dumps(self.config())))
        self.thread.start()
        print(f"HUMS_READY {NODE_NAME}", flush=True)

    def _sim_time_now_ns(self):
        """Under use_sim_time (issue 29.3) the node's clock (/clock), once it runs: the flight's
        stamps start there (the pacing stays the wall's, at real_time_factor); None without."""
        if not uses_sim_time(self):
            return None
        clock = self.get_clock()
        if clock.now().nanoseconds <= 0:
            self.get_logger().info("use_sim_time: waiting for /clock")
        while clock.now().nanoseconds <= 0 and not self.shutdown.requested.is_set():
            self.executor.spin_once(timeout_sec=0.05)
        return clock.now().nanoseconds

    def config(self) -> dict:
        p = self.p
        return {"node": NODE_NAME, "fault": p["fault"], "level": p["level"],
                "severity": p["severity"] if p["severity"] > 0 else None,
                "fault_label": self.fault.label() if self.fault else "baseline",
                "faulty_blade": p["faulty_blade"],
                "onset": None if self.onset is None else self.onset.as_dict(),
                "sensors": list(self.sensors.names),
                "noise": dict(self.sensors.noise), "channels": list(self.sensors.channels),
                "units": list(self.sensors.units),
                "samples_per_rev": p["samples_per_rev"], "revs_per_run": p["revs_per_run"],
                "n_runs": p["n_runs"], "seed": p["seed"], "scatter": p["scatter"],
                "truth_fidelity": self.fidelity.label, "aircraft": p["aircraft"],
                "fidelity": None if self.fidelity.ideal else self.fidelity.as_dict(),
                "real_time_factor": p["real_time_factor"], "t0_ns": self.t0_ns,
                "pre_roll_tacho_revs": p["pre_roll_tacho_revs"],
                "dt_s": self.dt_s, "rotor_speed_rad_s": self.omega,
                "mute_streams": sorted(self.muted), "mute_from_run": p["mute_from_run"],
                "frames": [f.to_dict() for f in self.frames]}

    # -------------------------------------------------------------- publishing thread
    def _fly(self):
        p = self.p
        try:
            if "tacho" not in (self.muted if p["mute_from_run"] == 0 else set()):
                self._publish_pre_roll()
            r = 0
            while not self.shutdown.requested.is_set() and (p["n_runs"] == 0 or r < p["n_runs"]):
                run = self.source.get(r)
                if run is None:
                    break
                z, t = run
                if not self._fly_run(r, z, t, self.muted if r >= p["mute_from_run"] else set(),
                                     self.source.flight_state(r)):
                    self.partial_run = True  # stopped mid-run: not counted as a run flown
                    break
                self.run = r = r + 1  # runs flown completely
        except Exception as e:  # noqa: BLE001 - reported, exit code 1
            self.failed = e
        finally:
            self.source.stop.set()
            self.done.set()

    def _fly_run(self, r: int, z, t, muted: set, state=(math.nan, math.nan)) -> bool:
        """One single run: every sample paced to its due wall time, the tacho at phase 0, the
        run's measured flight state (airspeed [kt], gross weight [kg]) before its first pulse.
        t: the run's sample times from its first pulse [s], None on the nominal grid.
        False if the flight was stopped before the run's last sample."""
        n_rev, rtf = self.p["samples_per_rev"], self.p["real_time_factor"]
        streams, timing = self.codec.streams, self.timing
        if t is not None:  # each revolution's pulse-to-pulse period, the last to the run's end
            t_end = t[-1] + (t[-1] - t[-2])
            pulses = np.append(t[::n_rev], t_end)
            speeds = 2 * math.pi / np.diff(pulses)
        for k in range(self.n_per_run):
            if self.shutdown.requested.is_set():
                break
            i = r * self.n_per_run + k
            t_i = i * self.dt_s if t is None else self.run_start_s + float(t[k])  # flight time
            due = self.wall0 + t_i / rtf
            now = time.perf_counter()
            if due > now:
                time.sleep(due - now)  # ~0.1 ms overshoot; no busy wait (2 cores)
            else:
                lag = now - due
                if lag > 0.5 * self.dt_s / rtf + 1e-3:
                    self.late += 1
                self.late_max_s = max(self.late_max_s, lag)
            stamp = self.t0_ns + round(t_i * 1e9)
            if k == 0 and "flight_state" not in muted:
                self._publish_flight_state(stamp, r, state)
            if k % n_rev == 0 and "tacho" not in muted:
                self._publish_tacho(stamp, r, k // n_rev, i,
                                    self.omega if t is None else float(speeds[k // n_rev]))
            zk = z[k]
            for s in streams:
                if s.key in muted:
                    continue
                # serialized directly (Stream.to_cdr): ~7x cheaper than to_msg
                self.pubs[s.key].publish(s.to_cdr(zk[s.indices], stamp))
                self.counts[s.topic] += 1
            if timing is not None:
                timing.add(stamp, self.wall0_ns + round((due - self.wall0) * 1e9), time.time_ns())
            self.sample = i + 1
            self.last_publish = time.perf_counter()
        if t is not None:
            self.run_start_s += float(t_end)
        return not self.shutdown.requested.is_set() or self.sample == (r + 1) * self.n_per_run

    def _publish_pre_roll(self) -> None:
        """The tacho's history before the flight's first sample (pre_roll_tacho_revs): run 0's
        pulses before it from the truth's record (run_source.pre_roll_pulses), at once and in
        stamp order, before the first sample is due: they are history, not paced. Marked
        before the flight (TACHO_HISTORY_RUN), they give the MMAE node its rotor speed (E16)
        from sample 0 and its warm start's (E30) history, never a phase."""
        from hums_truth.run_source import pre_roll_pulses

        want = self.p["pre_roll_tacho_revs"]
        stamps, speeds = pre_roll_pulses(self.source.pre_run_pulses_s, want, self.t0_ns)
        if stamps.size < want:
            self.get_logger().warning(
                f"pre-roll: {stamps.size} of {want} tacho revolutions before the first sample "
                f"(t0_ns {self.t0_ns} leaves no room for earlier stamps)")
        n = stamps.size
        for j, (stamp, speed) in enumerate(zip(stamps.tolist(), speeds.tolist())):
            self.tacho_pub.publish(sm.tacho_to_msg(sm.TachoPulse(
                stamp_ns=stamp, run=sm.TACHO_HISTORY_RUN, revolution=0,
                revolution_count=n - j, sample_index=0,
                samples_per_rev=self.p["samples_per_rev"], revs_per_run=self.p["revs_per_run"],
                rotor_speed_rad_s=speed)))
        self.counts[system_topics.TACHO_TOPIC] += n
        self.pre_roll_published = n

    def _publish_tacho(self, stamp: int, run: int, rev: int, sample_index: int,
                       rotor_speed: float) -> None:
        revs_per_run = self.p["revs_per_run"]
        self.tacho_pub.publish(sm.tacho_to_msg(sm.TachoPulse(
            stamp_ns=stamp, run=run, revolution=rev, revolution_count=run * revs_per_run + rev,
            sample_index=sample_index, samples_per_rev=self.p["samples_per_rev"],
            revs_per_run=revs_per_run, rotor_speed_rad_s=rotor_speed)))
        self.counts[system_topics.TACHO_TOPIC] += 1

    def _publish_flight_state(self, stamp: int, run: int, state) -> None:
        m = FlightState()
        sm.ns_to_time(stamp, m.header.stamp)
        m.header.frame_id = sm.AIRCRAFT_FRAME
        m.run = run
        m.indicated_airspeed_kt, m.gross_weight_kg = float(state[0]), float(state[1])
        m.valid = bool(math.isfinite(m.indicated_airspeed_kt) and math.isfinite(m.gross_weight_kg))
        self.state_pub.publish(m)
        self.counts[system_topics.FLIGHT_STATE_TOPIC] += 1

    def _values(self):
        # flown time over the wall time up to the latest sample (not up to now: the flight
        # may be over and the node shutting down)
        end = self.last_publish if self.done.is_set() and self.last_publish else \
            time.perf_counter()
        elapsed = end - getattr(self, "wall0", end)
        flown = self.sample * self.dt_s
        return {"run [index]": self.run, "samples published [count]": self.sample,
                "flight time [s]": flown,
                "achieved real-time factor [-]": flown / elapsed if elapsed > 0 else 0.0,
                "late samples [count]": self.late,
                "max lateness [ms]": self.late_max_s * 1e3,
                "simulation time [s]": self.source.sim_s if hasattr(self, "source") else 0.0,
                "fault": self.fault.label() if self.fault else "baseline"}

    def step(self):
        if self.done.is_set():
            return False
        level = diagnostics.OK if self.late == 0 else diagnostics.WARN
        msg = "flying" if self.late == 0 else f"{self.late} samples published late"
        if self.muted and self.run >= self.p["mute_from_run"]:
            level, msg = diagnostics.WARN, f"fault injection: muted {sorted(self.muted)}"
        self.diag.set("flight", level, msg, self._values())
        return True

    def finish(self):
        self.source.stop.set()
        if self.thread.ident is not None:  # started (start() may not have been reached)
            self.thread.join(5)
        self.source.close()
        if self.failed is not None:
            self.get_logger().error(f"flight failed: {self.failed!r}")
            self.exit_code = 1
            self.diag.set("flight", diagnostics.ERROR, f"failed: {self.failed!r}", self._values(),
                          can_go_stale=False)
        else:
            cut = " (stopped during the next)" if self.partial_run else ""
            self.diag.set("flight", diagnostics.OK, f"flight complete: {self.run} runs{cut}",
                          self._values(), can_go_stale=False)
        self.diag.publish_final([self.tacho_pub, self.state_pub, *self.pubs.values()])
        published = {**self.counts, system_topics.TRUTH_CONFIG_TOPIC: 1, system_topics.DIAG_TOPIC: self.diag.published}
        summary = {"node": NODE_NAME, "published": published, "runs": self.run,
                   "partial_run": self.partial_run,
                   "pre_roll_tacho_pulses": self.pre_roll_published,
                   "samples": self.sample, **{k.split(" [")[0]: v for k, v in
                                              self._values().items()},
                   "config": self.config()}
        if self.p["summary_path"]:
            jsonio.write_json_atomic(self.p["summary_path"], summary)
        if self.timing is not None:
            self.timing.save(self.p["timing_path"])
        # reliable delivery of the last samples before the publishers go away
        discovery.wait_all_acked([*self.pubs.values(), self.tacho_pub, self.state_pub],
                                 timeout_s=5.0)



def main(args=None) -> int:
    return node_main.run_node(TruthNode, args)


if __name__ == "__main__":
    sys.exit(main())
