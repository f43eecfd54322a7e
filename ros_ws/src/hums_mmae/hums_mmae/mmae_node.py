"""MMAE node: sensor topics + tacho -> filter bank -> probabilities per sample, decision per rev.

Subscribes to the configured sensor streams (/hums/sensors/...) and /hums/tacho, aligns the
messages of each sample by stamp and tacho (hums_mmae.ros_align), runs the bank (E6-E9) and
publishes
  /hums/mmae/probabilities  hums_interfaces/HypothesisProbabilities  every sample
  /hums/mmae/decision       hums_interfaces/RevolutionDecision       every revolution (E10, E11),
                                                                      final=True on the last
                                                                      revolution of a single run
  /hums/mmae/config         std_msgs/String (JSON of the bank set-up, latched)
  /diagnostics              'hums_mmae: ...' statuses (bank, inputs per stream, validation)
Bad input (NaN/Inf, wrong lengths, unknown channel names, wrong frames, out-of-order or duplicate
stamps, a silent sensor, a lost tacho) is counted per reason and reported on /diagnostics; it
never reaches the bank as numbers (non-finite channels are missing channels).

Wake-ups: the truth publishes a sample's streams back to back in the configured order (the
launcher gives both nodes the same ``sensors``), so only the last stream's subscription is
executed; the other streams belong to an unspun reader node and their queued messages are taken
when the last stream's message arrives (and by the 20 ms poll timer). One wake-up per sample
instead of one per stream: the executor's dispatch cost ~55 us a message here. A message that
arrives after its sample's last stream (another order) is taken one sample later or by the poll:
later, never lost.

The bank is reset at the start (revolution 0, phase 0) of every single run.
Parameters: ``PARAMS`` / config/mmae.params.yaml.
"""

from __future__ import annotations

import array
import json
import math
import sys
import time

import numpy as np

from hums_sensors.timing import SampleTimes

from . import ros_common as rc
from .prob_cdr import ProbabilitiesEncoder
from .ros_align import OnlineMMAE, SampleAligner

NODE_NAME = "hums_mmae"

PARAMS = (
    rc.Param("sensors", ["tip"], "sensor groups the bank uses", choices=("tip", "hub", "accel")),
    rc.Param("tip_sigma", 1e-3, "tip response noise sigma the filters assume (m and rad)",
             lambda v: 0 < v < 1, "0 < sigma < 1"),
    rc.Param("hub_sigma", 1000.0, "hub load noise sigma the filters assume (N and N m)",
             lambda v: v > 0, "> 0"),
    rc.Param("accel_sigma_g", 0.007, "accelerometer noise sigma the filters assume (g)",
             lambda v: v > 0, "> 0"),
    rc.Param("hypotheses", "level", "damage of the four damaged hypotheses: 'level' (bank damage "
             "level below) or 'case3' (study case 3/4 severities)", choices=("level", "case3")),
    rc.Param("level", 3, "bank damage level k: every damaged hypothesis takes its k-th level",
             lambda v: 1 <= v <= 5, "1..5"),
    rc.Param("samples_per_rev", 128, "samples per revolution N (must match the tacho)",
             lambda v: 32 <= v <= 512, "32..512"),
    rc.Param("revs_per_run", 5, "revolutions per single run (must match the tacho)",
             lambda v: 1 <= v <= 100, "1..100"),
    rc.Param("p_min", 5e-4, "lower bound of every hypothesis probability (E9); 0 = plain "
             "recursion", lambda v: 0 <= v < 0.2, "0 <= p_min < 1/J"),
    rc.Param("gains", "periodic", "filter gains: cached periodic steady state or the "
             "time-varying Riccati recursion", choices=("periodic", "riccati")),
    rc.Param("process_noise_scale", 1.0, "filters' process noise relative to the truth's",
             lambda v: v > 0, "> 0"),
    rc.Param("discretization", "zoh", "filter model discretization (E4/E5)",
             choices=("zoh", "first_order")),
    rc.Param("sensor_timeout_s", 0.5, "a stream silent this long is treated as missing; an "
             "incomplete sample is processed after this long (wall clock s)",
             lambda v: 0.01 <= v <= 60, "0.01..60"),
    rc.Param("wait_for_tacho", False, "hold each revolution's samples until its own tacho pulse "
             "arrives (else the phase is extrapolated from the last pulse and checked when the "
             "pulse comes: no latency from a late pulse)"),
    rc.Param("max_pending", 4096, "samples buffered while waiting for their streams or tacho",
             lambda v: 8 <= v <= 100000, "8..100000"),
    rc.Param("min_subscribers", 0, "before subscribing to the sensors, wait until every output "
             "topic has this many subscribers (the recorder: 1)", lambda v: v >= 0, ">= 0"),
    rc.Param("discovery_timeout_s", 30.0, "give up (exit 3) when the output subscribers are not "
             "there after this long", lambda v: v > 0, "> 0"),
    rc.Param("publish_probabilities", True, "publish /hums/mmae/probabilities every sample"),
    rc.Param("rotor_params_path", "", "rotor parameters YAML of the filter models; empty = "
             "default"),
    rc.Param("diagnostics_period_s", 1.0, "period of the /diagnostics status (s)",
             lambda v: 0.05 <= v <= 60, "0.05..60"),
    rc.Param("summary_path", "", "JSON written at exit: counts, rejections, latency"),
    rc.Param("timing_path", "", "latency audit: .npy written at exit with, per sample, its stamp "
             "and the wall times (ns) it was complete here and its probabilities were "
             "published; empty: none"),
)


sensor_set = rc.sensor_set_from_params   # shared by the truth and MMAE nodes


def bank_setup(p):
    """hums_mmae.system.BankSetup from the node parameters (also used by analyze/bench)."""
    from .system import BankSetup

    severities = None
    if p.get("hypotheses", "level") == "case3":
        from hums_truth.rigid.faults import CASE3_SEVERITY

        severities = dict(CASE3_SEVERITY)
    return BankSetup(sensors=sensor_set(p), level=None if severities else p["level"],
                     severities=severities, samples_per_rev=p["samples_per_rev"],
                     p_min=p["p_min"], process_noise_scale=p["process_noise_scale"],
                     discretization=p["discretization"],
                     params_path=p.get("rotor_params_path") or None)


def _farray(x) -> array.array:
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return a


class Percentiles:
    """Streaming latency record (bounded reservoir of the most recent values)."""

    def __init__(self, n=20000):
        self.buf = np.zeros(n)
        self.n = 0

    def add(self, v):
        self.buf[self.n % len(self.buf)] = v
        self.n += 1

    def q(self, p, recent: int | None = None):
        """p-th percentile of everything kept, or of the ``recent`` latest values only (the
        1 Hz diagnostics: a sort of 20000 values would itself hold up the sample stream)."""
        k = min(self.n, len(self.buf))
        if not k:
            return float("nan")
        if recent is None or recent >= k:
            return float(np.percentile(self.buf[:k], p))
        idx = np.arange(self.n - recent, self.n) % len(self.buf)  # the ring's latest values
        return float(np.percentile(self.buf[idx], p))


def _make(shutdown, executor):
    from rclpy.node import Node
    from std_msgs.msg import String

    from hums_interfaces.msg import HypothesisProbabilities, RevolutionDecision, Tacho
    from hums_sensors import messages as sm

    class MMAENode(Node):
        def __init__(self):
            super().__init__(NODE_NAME)
            p = self.p = rc.declare_params(self, PARAMS)
            t = time.perf_counter()
            self.setup = bank_setup(p)
            self.bank = self.setup.bank(p["gains"])
            self.build_s = time.perf_counter() - t
            self.names = list(self.bank.names)
            if len(self.names) * p["p_min"] >= 1:
                raise rc.ParameterError(f"parameter 'p_min' = {p['p_min']} must be < 1/J = "
                                        f"{1 / len(self.names):.4g}")
            self.sensors = self.setup.sensors
            self.codec = sm.SensorCodec.from_sensor_set(self.sensors)
            self.aligner = SampleAligner(len(self.codec.channels),
                                         [s.key for s in self.codec.streams],
                                         p["samples_per_rev"], p["revs_per_run"],
                                         p["sensor_timeout_s"], p["max_pending"],
                                         p["wait_for_tacho"])
            self.mmae = OnlineMMAE(self.bank, p["samples_per_rev"], p["revs_per_run"])
            self.prob_pub = self.create_publisher(HypothesisProbabilities, rc.PROB_TOPIC,
                                                  rc.qos("stream"))
            self.prob_encoder = ProbabilitiesEncoder(sm.TACHO_FRAME, self.names)
            self.dec_pub = self.create_publisher(RevolutionDecision, rc.DECISION_TOPIC,
                                                 rc.qos("latched"))
            self.cfg_pub = self.create_publisher(String, rc.MMAE_CONFIG_TOPIC, rc.qos("latched"))
            self.log = rc.FastLog(self)
            self.diag = rc.Diagnostics(self, NODE_NAME, hardware_id="hums_mmae_bank",
                                       period_s=p["diagnostics_period_s"])
            self.published = {rc.PROB_TOPIC: 0, rc.DECISION_TOPIC: 0}
            self.latency = Percentiles()
            self.step_time = Percentiles()
            self.stamp_age = Percentiles()
            self.timing = SampleTimes(("complete_wall_ns", "published_wall_ns")) \
                if p["timing_path"] else None
            self.last_decision = None
            self.last_prob = None
            self.dt_ns = 2e9 * math.pi / (34.0 * p["samples_per_rev"])
            self.processed = 0
            self.last_sample_wall_ns = 0
            self.t_start = time.monotonic()
            self._rate_mark = (time.monotonic(), {})
            self.diag.set("filter bank", rc.OK, f"bank built in {self.build_s:.2f} s, waiting "
                          "for data", self._bank_values())
            if p["min_subscribers"] > 0:
                ok = rc.wait_for_matched(
                    self, executor, [(self.prob_pub, p["min_subscribers"]),
                                     (self.dec_pub, p["min_subscribers"]),
                                     (self.diag.pub, p["min_subscribers"])],
                    p["discovery_timeout_s"], "MMAE output subscribers")
                if not ok:
                    raise RuntimeError(f"discovery: the MMAE outputs did not reach "
                                       f"{p['min_subscribers']} subscribers within "
                                       f"{p['discovery_timeout_s']} s")
            self.cfg_pub.publish(String(data=json.dumps(self.config())))
            self.subs = []
            # the streams before the last: taken, not executed (see the module docstring)
            self.inputs = Node(NODE_NAME + "_inputs")
            self.taken = []  # (subscription, handler) of the streams taken
            *others, last = self.codec.streams
            for s in others:
                sub = self.inputs.create_subscription(s.msg_type, s.topic, rc.not_executed,
                                                      rc.qos("sensor"), raw=True)
                self.taken.append((sub, self._sensor_cb(s, trigger=False)))
            self.subs.append(self.create_subscription(last.msg_type, last.topic,
                                                      self._sensor_cb(last), rc.qos("sensor"),
                                                      raw=True))
            self.subs.append(self.create_subscription(Tacho, rc.TACHO_TOPIC, self._tacho_cb,
                                                      rc.qos("sensor")))
            self.create_timer(0.02, self._poll)
            self.create_timer(p["diagnostics_period_s"], self._status)
            self.get_logger().info(f"bank {self.names} on {list(self.sensors.channels)} ready "
                                   f"({self.build_s:.2f} s)")
            print(f"HUMS_READY {NODE_NAME}", flush=True)

        def config(self) -> dict:
            p = self.p
            return {"node": NODE_NAME, "hypotheses": self.names, "sensors": list(self.sensors.names),
                    "noise": dict(self.sensors.noise), "channels": list(self.sensors.channels),
                    "level": p["level"], "hypotheses_mode": p["hypotheses"],
                    "samples_per_rev": p["samples_per_rev"], "revs_per_run": p["revs_per_run"],
                    "p_min": p["p_min"], "gains": p["gains"],
                    "process_noise_scale": p["process_noise_scale"],
                    "discretization": p["discretization"],
                    "rotor_params_path": p["rotor_params_path"], "params": dict(p)}

        # ------------------------------------------------------------------ inputs
        def _take_inputs(self) -> None:
            """Everything queued on the taken streams, through their handlers."""
            for sub, handle in self.taken:
                for raw, _ in rc.take_raw(sub):
                    handle(raw)

        def _sensor_cb(self, stream, trigger=True):
            key = stream.key
            from_cdr = stream.from_cdr  # raw subscription: no message objects on the hot path
            aligner = self.aligner
            take_inputs = self._take_inputs

            def cb(raw):
                if trigger:  # the sample's other streams were published before this one
                    take_inputs()
                now = time.monotonic()
                try:
                    stamp, idx, values = from_cdr(raw)
                except sm.UnknownChannelError:
                    aligner.received[key] += 1
                    aligner.reject("unknown_channel")
                    return
                except sm.ChannelCountError:
                    aligner.received[key] += 1
                    aligner.reject("wrong_length")
                    return
                except sm.FrameIdError:
                    aligner.received[key] += 1
                    aligner.reject("wrong_frame")
                    return
                except Exception:  # noqa: BLE001 - any malformed content: counted, dropped
                    aligner.received[key] += 1
                    aligner.reject("bad_message")
                    return
                if aligner.add(key, stamp, idx, values, now) and aligner.completed:
                    self._drain(now)  # incomplete: nothing new to release (the timer polls)
            return cb

        def _tacho_cb(self, msg):
            try:
                pulse = sm.tacho_from_msg(msg)
            except sm.SensorMessageError:
                self.aligner.reject("tacho_inconsistent")
                return
            if self.aligner.add_tacho(pulse):
                self.dt_ns = pulse.dt_ns
                self._drain(time.monotonic())

        def _poll(self):
            self._take_inputs()  # e.g. the last stream is silent: the others still get in
            self._drain(time.monotonic())

        # ------------------------------------------------------------------ processing
        def _drain(self, now):
            for rs in self.aligner.poll(now):
                t = time.perf_counter()
                samples, decisions = self.mmae.process(rs, self.dt_ns)
                self.step_time.add(time.perf_counter() - t)
                for so in samples:
                    self._publish_sample(so)
                for do in decisions:
                    self._publish_decision(do)
                if samples:
                    self.processed += 1
                    wall, mono = time.time_ns(), time.monotonic()
                    self.last_sample_wall_ns = wall
                    self.latency.add(mono - rs.arrival)
                    self.stamp_age.add(wall - rs.stamp_ns)
                    if self.timing is not None:
                        self.timing.add(rs.stamp_ns, wall - round((mono - rs.arrival) * 1e9), wall)

        def _publish_sample(self, so):
            self.last_prob = so
            if not self.p["publish_probabilities"]:
                return
            # serialized directly (prob_cdr): a message object would cost ~15x more per sample
            self.prob_pub.publish(self.prob_encoder.encode(
                so.stamp_ns, so.run, so.revolution, so.sample, so.phase, so.prob, so.log_lik,
                so.norm_residual, so.channels_used, so.rejected, so.reason))
            self.published[rc.PROB_TOPIC] += 1

        def _publish_decision(self, do):
            m = RevolutionDecision()
            sm.ns_to_time(do.stamp_ns, m.header.stamp)
            m.header.frame_id = sm.TACHO_FRAME
            m.run, m.revolution = do.run, do.revolution
            m.hypothesis_names = self.names
            m.fitness = _farray(do.fitness)
            m.identified_index = do.identified
            m.identified_name = self.names[do.identified]
            m.detected, m.final = do.detected, do.final
            m.samples_used, m.samples_rejected = do.samples_used, do.samples_rejected
            self.dec_pub.publish(m)
            self.published[rc.DECISION_TOPIC] += 1
            self.last_decision = do
            self.log.info(  # FastLog: rclpy's logger takes ~5 ms per line (see ros_common)
                f"run {do.run} rev {do.revolution + 1}: {self.names[do.identified]} "
                f"(q={do.fitness[do.identified]:.3f}){' FINAL' if do.final else ''}")

        # ------------------------------------------------------------------ status
        def _bank_values(self):
            v = {"hypotheses [count]": len(self.names), "channels [count]": len(self.bank.channels),
                 "bank build time [s]": self.build_s,
                 "samples processed [count]": getattr(self, "processed", 0),
                 "runs started [count]": getattr(getattr(self, "mmae", None), "runs_started", 0)}
            if getattr(self, "latency", None) is not None and self.latency.n:
                recent = 2048  # ~3 s at 1x with 128 samples/rev
                v.update({"latency p50 [ms]": self.latency.q(50, recent) * 1e3,
                          "latency p99 [ms]": self.latency.q(99, recent) * 1e3,
                          "step time p50 [us]": self.step_time.q(50, recent) * 1e6})
            lp = getattr(self, "last_prob", None)
            if lp is not None:
                for n, pr in zip(self.names, lp.prob):
                    v[f"p {n} [-]"] = float(pr)
            return v

        def _status(self):
            a = self.aligner
            now = time.monotonic()
            t0, prev = self._rate_mark
            rates = {k: (a.received[k] - prev.get(k, 0)) / max(now - t0, 1e-9)
                     for k in [*a.streams, "tacho"]}
            self._rate_mark = (now, dict(a.received))
            for s in a.streams:
                vals = {"received [count]": a.received[s], "rate [Hz]": rates[s]}
                if s in a.silent:
                    self.diag.set(f"input {s}", rc.STALE, "silent: no message for "
                                  f"{self.p['sensor_timeout_s']} s, its channels treated as "
                                  "missing", vals)
                elif a.received[s] == 0:
                    self.diag.set(f"input {s}", rc.OK, "no data yet", vals)
                else:
                    self.diag.set(f"input {s}", rc.OK, "receiving", vals)
            tv = {"received [count]": a.received["tacho"], "rate [Hz]": rates["tacho"],
                  "extrapolated samples [count]": a.counts["tacho_extrapolated"]}
            self.diag.set("input tacho", rc.WARN if a.counts["tacho_extrapolated"] else rc.OK,
                          "pulses lost: phase extrapolated" if a.counts["tacho_extrapolated"]
                          else "receiving", tv)
            rej = self.rejections()
            total = sum(rej.values())
            self.diag.set("input validation", rc.WARN if total else rc.OK,
                          f"{total} rejected or repaired inputs" if total else "all inputs valid",
                          {f"{k} [count]": v for k, v in sorted(rej.items())})
            level, msg = rc.OK, "waiting for data"
            d = self.last_decision
            if d is not None:
                msg = (f"run {d.run} rev {d.revolution + 1}: {self.names[d.identified]} "
                       f"q={d.fitness[d.identified]:.3f}")
            if a.silent or a.counts["tacho_extrapolated"]:
                level = rc.WARN
            self.diag.set("filter bank", level, msg, self._bank_values())

        def rejections(self) -> dict:
            out = {k: v for k, v in self.aligner.counts.items() if v}
            for k, v in self.mmae.counts.items():
                if v:
                    out[k] = out.get(k, 0) + v
            return out

        def finish(self):
            rc.drain(executor, lambda: sum(self.aligner.received.values()))  # queued input
            self._take_inputs()
            self._drain(time.monotonic() + 1e6)  # release what is still pending
            self._status()
            self.diag.publish()
            published = {**self.published, rc.MMAE_CONFIG_TOPIC: 1,
                         rc.DIAG_TOPIC: self.diag.published}
            summary = {"node": NODE_NAME, "published": published,
                       "received": dict(self.aligner.received),
                       "samples_processed": self.processed,
                       "last_sample_wall_ns": self.last_sample_wall_ns,
                       "runs_started": self.mmae.runs_started, "rejected": self.rejections(),
                       "silent_streams": sorted(self.aligner.silent),
                       "latency_ms": {"p50": self.latency.q(50) * 1e3,
                                      "p99": self.latency.q(99) * 1e3},
                       "step_ms": {"p50": self.step_time.q(50) * 1e3,
                                   "p99": self.step_time.q(99) * 1e3,
                                   "max": self.step_time.q(100) * 1e3},
                       "stamp_age_ms": {"p50": self.stamp_age.q(50) / 1e6,
                                        "p99": self.stamp_age.q(99) / 1e6},
                       "bank_build_s": self.build_s, "config": self.config()}
            if self.p["summary_path"]:
                rc.write_json_atomic(self.p["summary_path"], summary)
            if self.timing is not None:
                self.timing.save(self.p["timing_path"])
            time.sleep(0.1)
            self.inputs.destroy_node()

    return MMAENode()


_make.__name__ = NODE_NAME


def main(argv=None) -> int:
    return rc.run_node(_make, argv)


if __name__ == "__main__":
    sys.exit(main())
