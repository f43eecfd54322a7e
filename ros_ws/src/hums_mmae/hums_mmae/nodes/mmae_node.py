"""MMAE node: sensor topics + tacho -> filter bank -> probabilities per sample, decision per rev.

Subscribes to the configured sensor streams (/hums/sensors/...) and /hums/tacho, aligns the
messages of each sample by stamp and tacho (hums_mmae.nodes.align), runs the bank (E6-E9) and
publishes
  /hums/mmae/probabilities  hums_interfaces/HypothesisProbabilities  every sample (every k-th
                                                                    with probabilities_every)
  /hums/mmae/decision       hums_interfaces/RevolutionDecision       every revolution (E10, E11),
                                                                      final=True on the last
                                                                      revolution of a single run
  /hums/mmae/run_evidence   hums_interfaces/RunEvidence              every single run, with its
                                                                      final decision: each
                                                                      hypothesis's summed ln f_j
                                                                      and its ratio to the
                                                                      baseline (E19, latched)
  /hums/mmae/severity       hums_interfaces/SeverityEstimate         after a run's final decision,
                                                                      its fault's severity with a
                                                                      90 % interval (E21-E23,
                                                                      latched; parameter
                                                                      severity_estimates)
  /hums/mmae/onset          hums_interfaces/OnsetEstimate            a fault's onset within a run
                                                                      (CUSUM, E28, E29; latched;
                                                                      parameter onset_threshold)
  /hums/mmae/config         std_msgs/String (JSON of the bank set-up, latched)
  /diagnostics              'hums_mmae: ...' statuses (bank, inputs per stream, validation,
                                                     flight regime)
With a calibration of several flight regimes (docs/method.md 4.1) it also takes
/hums/flight_state (hums_interfaces/FlightState, the truth's measured airspeed and gross weight
per run) and filters each run with the bank of the run's regime (one bank per regime, built at
start-up); a run whose state lies in no regime, or whose state did not arrive within
sensor_timeout_s of its first sample, is not decided: its decisions are flagged (identified_index
-1, identified_name 'no_baseline_for_regime', fitness NaN, not detected), it publishes no
probabilities, and 'flight regime' on /diagnostics is ERROR with the reason. A calibration of one
baseline for every flight state (the shipped demo file) changes nothing.
Bad input (NaN/Inf, wrong lengths, unknown channel names, wrong frames, out-of-order or duplicate
stamps, a silent sensor, a lost tacho) is counted per reason and reported on /diagnostics; it
never reaches the bank as numbers (non-finite channels are missing channels).

Wake-ups: by default (``intake_period_s`` > 0, the batched intake) no sensor subscription is
executed: the sensor streams belong to an unspun reader node and the poll timer takes every
stream's queue at that period (a wake-up per period instead of per sample: the rmw takes,
executor dispatch and DDS receive work of five messages a sample paid per period; a sample
waits up to a period, negligible against a revolution; docs/mmae.md "The MMAE node's cost").
With ``intake_period_s`` = 0 (a wake-up per sample, the lowest latency): the truth publishes a
sample's streams back to back in the configured order (the launcher gives both nodes the same
``sensors``), so only the last stream's subscription is executed and the other streams' queued
messages are taken when its message arrives (and by the 20 ms poll timer). One wake-up per
sample instead of one per stream: the executor's dispatch cost ~55 us a message here. A message
that arrives after its sample's last stream (another order) is taken one sample later or by the
poll: later, never lost.

The bank is reset at the start (revolution 0, phase 0) of every single run.
Parameters: ``mmae_params.PARAMS`` / config/mmae.params.yaml.
"""

from __future__ import annotations

import array
import collections
import json
import math
import struct
import sys
import time

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String

from hums_interfaces.msg import (
    HypothesisProbabilities,
    OnsetEstimate,
    RevolutionDecision,
    RunEvidence,
    SeverityEstimate,
    Tacho,
)
from hums_mmae.core.regimes import NO_BASELINE
from hums_mmae.nodes.align import (
    KnownInputs,
    OnlineMMAE,
    SampleAligner,
    WarmStart,
    add_history_pulse,
)
from hums_mmae.nodes.mmae_params import NODE_NAME, PARAMS, bank_setup, file_sha256, intake_error
from hums_mmae.nodes.probabilities_encoder import ProbabilitiesEncoder
from hums_runtime import diagnostics, discovery, fastlog, jsonio, naming, node_main, parameters, queues, system_topics
from hums_runtime.diagnostics import Percentiles
from hums_runtime.sim_time import clock_ns, clock_s, periodic, steady_clock
from hums_sensors import messages as sm
from hums_sensors.timing import SampleTimes

RECENT = 2048  # samples in the diagnostics' percentiles: ~3 s at 1x with 128 samples/rev
SEVERITY_SHUTDOWN_S = 15.0  # the severity estimates still running waited for at shutdown (the
                            # launcher's stop allows a node 25 s)
# parameters a running node honours (set_parameters); every other one is read-only
RUNTIME_PARAMS = ("publish_probabilities", "probabilities_every", "diagnostics_window_s")


_REASONS = ((sm.UnknownChannelError, "unknown_channel"), (sm.ChannelCountError, "wrong_length"),
            (sm.FrameIdError, "wrong_frame"))


def _reject_reason(error: Exception) -> str:
    """The rejection reason counted for a sensor message that does not decode."""
    return next((r for t, r in _REASONS if isinstance(error, t)), "bad_message")


def _count_before(queued, stamp_ns: int) -> int:
    """How many of a stream's queued (CDR bytes, received) messages come before ``stamp_ns``:
    the header stamp read straight from the little-endian CDR (encapsulation, then sec, nsec);
    a message too short for it counts as before (its decoding rejects it)."""
    for j, (raw, _) in enumerate(queued):
        try:
            sec, nsec = struct.unpack_from("<iI", raw, 4)
        except struct.error:
            continue
        if sec * 1_000_000_000 + nsec >= stamp_ns:
            return j
    return len(queued)


def _farray(x) -> array.array:
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return a


class MMAENode(Node):
    """The filter bank on the live sensor topics (see the module docstring)."""

    node_name = NODE_NAME

    def __init__(self, shutdown=None, executor=None):
        super().__init__(NODE_NAME)
        self._stop = shutdown.requested.is_set if shutdown is not None else None
        self._shutdown = shutdown
        self.stop_intake: dict = {}  # finish(): what was queued at the stop (summary "stop")
        self._defer_pulses = True  # batched intake: pulses wait for the tick (_take_block)
        # the ones read at every use, so a runtime set_parameters is honoured (the rest build
        # the bank and its intake: read-only, a change refused by rclpy with its reason)
        self.p = parameters.declare_params(self, PARAMS, dynamic=RUNTIME_PARAMS)
        why = intake_error(self.p)
        if why:
            raise parameters.ParameterError(why)
        # the publishers before the bank: their subscribers (the recorder) are discovered while
        # the estimator core is imported and the bank is built (~1 s), not after it
        self._make_outputs()
        self.diag.set("filter bank", diagnostics.OK, "building the filter bank", {})

    def build(self) -> None:
        """The bank (seconds, minutes on a cold model cache): node_main runs this on a thread
        while the node spins, so its parameters are served and a SIGTERM stops it at once."""
        self._build_bank()
        self.prob_encoder = ProbabilitiesEncoder(sm.TACHO_FRAME, self.names)
        self._reset_counters()

    def ready(self) -> None:
        """After the build, on the main thread: the outputs' subscribers, then the inputs."""
        self.diag.set("filter bank", diagnostics.OK, f"bank built in {self.build_s:.2f} s, "
                      "waiting for data", self._bank_values())
        if self.p["min_subscribers"] > 0:
            self.get_logger().info(f"bank built in {self.build_s:.2f} s; waiting for "
                                   f"{self.p['min_subscribers']} subscribers of each output")
        self._wait_for_subscribers(self.executor)
        self.cfg_pub.publish(String(data=json.dumps(self.config())))
        self._subscribe_inputs()
        poll_s = self.p["intake_period_s"] or 0.02
        # the node itself stalled when its callbacks were this far apart (_awake): beyond the
        # sensors' timeout and well beyond its own poll period, so a long intake period with a
        # short timeout never forgives a real silence
        self._stall_s = max(self.p["sensor_timeout_s"], 10 * poll_s)
        # the intake polls on the steady clock (a paused /clock must not stop the intake); the
        # statuses on the node's clock: /clock under use_sim_time (issue 29.3), so a replayed
        # bag's diagnostics come at the bag's rate, their rates and windows in its seconds
        self.create_timer(poll_s, self._poll, clock=steady_clock())
        periodic(self, self.p["diagnostics_period_s"], self._status)
        self.get_logger().info(f"bank {self.names} on {list(self.sensors.channels)} ready "
                               f"({self.build_s:.2f} s)")
        print(f"HUMS_READY {NODE_NAME}", flush=True)

    # ------------------------------------------------------------------ construction
    def _build_bank(self) -> None:
        p = self.p
        t = time.perf_counter()
        # the estimator core is imported here, after the publishers exist (see __init__);
        # the periodic Riccati solutions next to the cached models: a restart reads them
        # instead of solving them again (the bulk of the start-up, docs/architecture.md)
        from hums_mmae.core import riccati
        from hums_mmae.core.calibration import CalibrationMismatchError
        from hums_truth.cache import cache_dir

        riccati.set_disk_cache(cache_dir())
        from hums_mmae.core.errors import ParameterError as BankParameterError

        try:
            self.setup = bank_setup(p)
            self.bank = self._regime_banks_or_bank(p["gains"])
            self.evidence = self._evidence_decisions()
        except CalibrationMismatchError as e:  # a file for another bank: one line, exit 2
            which = "'calibration_path'" + (" / 'known_inputs'" if "known inputs" in str(e)
                                             else "") + (" / 'gust_model'" if "gust model"
                                                         in str(e) else "") + (
                " / 'warm_start_revs'" if "warm_start_revs" in str(e) else "")
            raise parameters.ParameterError(f"parameter {which}: {e}") from None
        except BankParameterError as e:  # one line, exit 2: E18's gust with neither its
            # figures nor a calibration that learnt them; E30 without known inputs; E31 without
            # the learnt healthy statistics
            which = next((w for key, w in (
                ("gust", "'gust_model' / 'gust_sigma_w' / 'gust_length_m'"),
                ("warm_start_revs", "'warm_start_revs' / 'known_inputs'"),
                ("decision", "'decision' / 'calibration_path'")) if key in str(e)), None)
            if which is None:
                raise
            raise parameters.ParameterError(f"parameter {which}: {e}") from None
        # E18: the gust the filters' shaping states carry (the set-up's or the calibration's;
        # of a file of several regimes, each regime's: {regime: gust})
        self.gust = self._flown_gust()
        self.bank.prepare_live()  # the compiled single-run step, ready before the first sample
        self.build_s = time.perf_counter() - t
        self.bank_fingerprint = self.bank.fingerprint()
        self.names = list(self.bank.names)
        if len(self.names) * p["p_min"] >= 1:
            raise parameters.ParameterError(f"parameter 'p_min' = {p['p_min']} must be < 1/J = "
                                            f"{1 / len(self.names):.4g}")
        self.sensors = self.setup.sensors
        self.codec = sm.SensorCodec.from_sensor_set(self.sensors)
        # E16 (docs/method.md 2.1): the measured rotor speed as the filters' known inputs, from
        # the tacho pulses and the sample stamps (core/tacho.py), causal by stamp (KnownInputs)
        self.known_inputs = None
        if self.setup.known_inputs != "none":
            from hums_mmae.core.tacho import TachoSpeed

            self.known_inputs = KnownInputs(TachoSpeed(
                self.setup.params().rotor_speed, self.setup.regime_time_constant_s,
                self.setup.speed_source, p["samples_per_rev"]), p["samples_per_rev"])
        self._inputs_pulse_index = -1  # sample index of the latest pulse given to known_inputs
        # the batched intake's tacho pulses received since its last tick, added at the tick in
        # stamp order with the sensor messages (_take_block)
        self._waiting_pulses: list = []
        # with known inputs a sample waits for its own revolution's pulse (up to
        # sensor_timeout_s): its u then never depends on whether the pulse or the sample was
        # taken first (the truth publishes the pulse just before its phase-0 sample)
        self.aligner = SampleAligner(len(self.codec.channels), [s.key for s in self.codec.streams],
                                     p["samples_per_rev"], p["revs_per_run"], p["sensor_timeout_s"],
                                     p["max_pending"],
                                     p["wait_for_tacho"] or self.known_inputs is not None,
                                     p["max_stamp_ahead_runs"])
        # E30: each run's filters start from their forced response to the tacho history
        self.warm_start = None
        if self.setup.warm_start_revs:
            self.warm_start = WarmStart(self.known_inputs, self.setup.warm_start_revs,
                                        p["samples_per_rev"], self.setup.params().rotor_speed,
                                        self.setup.regime_time_constant_s,
                                        self.setup.speed_source)
        self.mmae = OnlineMMAE(self.bank, p["samples_per_rev"], p["revs_per_run"],
                               inputs=self.known_inputs,
                               keep_run_data=p["severity_estimates"] != "none",
                               warm_start=self.warm_start,
                               evidence=None if self.evidence is None else self.evidence[0])
        self._start_severity()
        self._start_onset()
        # sample interval until the first tacho pulse gives the measured one: the rotor's own
        # speed (read from the filters' rotor parameters, not typed again here)
        self.dt_ns = 2e9 * math.pi / (self.setup.params().rotor_speed * p["samples_per_rev"])

    def _flown_gust(self):
        """The gust (E18) of the filters as a dict for the config, or None without gust states."""
        if self.setup.gust_model == "none":
            return None
        cal_set = self.setup.calibration_set()
        if cal_set is None or len(cal_set.calibrations) == 1:
            return self.setup.gust(None if cal_set is None else cal_set.calibrations[0]).to_dict()
        return {c.regime.name: self.setup.gust(c).to_dict() for c in cal_set.calibrations}

    def _evidence_decisions(self):
        """E31 (decision 'evidence') or E37 ('innovation_tsa'): the learnt decision of each
        bank, in the order of the regime banks (one for a single bank), from its calibration;
        None for E11."""
        if self.setup.decision == "argmax":
            return None
        from hums_mmae.core.errors import ParameterError
        cal_set = self.setup.calibration_set()
        cals = [None] if cal_set is None else cal_set.calibrations
        out = [self.setup.evidence_decision(c) for c in cals]
        n_faults = len(self.bank.names) - 1
        decision = self.setup.decision
        for d in out:
            e31 = d if decision == "evidence" else d.evidence
            if len(e31.mean) != n_faults:
                raise ParameterError(f"decision {decision!r}: the calibration's statistics are "
                                     f"for {len(e31.mean)} faults, the bank has {n_faults}")
            if decision == "innovation_tsa":   # E36's features: (2H + 1) per channel, N phases
                m, n = len(self.bank.channels), self.p["samples_per_rev"]
                if d.samples_per_rev != n or d.mean.size != m * (2 * d.harmonics + 1):
                    raise ParameterError(
                        f"decision 'innovation_tsa': the calibration's E37 statistics are for "
                        f"{d.mean.size} features at {d.samples_per_rev} samples per rev, the "
                        f"bank has {m} channels x {2 * d.harmonics + 1} harmonics at {n}")
                if not math.isclose(d.design_p_fa, self.p["design_p_fa"]):   # its threshold's
                    raise ParameterError(
                        f"decision 'innovation_tsa': the calibration's E37 threshold is for "
                        f"design p_FA {d.design_p_fa:g}, design_p_fa is {self.p['design_p_fa']:g} "
                        "(E37's threshold is the calibration runs' quantile: calibrate at that "
                        "p_FA, hums calibrate --design-p-fa)")
                d.realized_p_fa_interval()   # E48 (cached): at start-up, not in a diagnostics tick
        return out

    def _regime_banks_or_bank(self, gains):
        """The bank; with a calibration of several flight regimes (or of one bounded regime)
        one bank per regime, each ready for the live step, the first returned (docs/method.md
        4.1; study/regime_cell.py offline). self.setup becomes the first regime's."""
        import dataclasses

        self.regimes = None
        cal_set = self.setup.calibration_set()
        if cal_set is None or (len(cal_set.calibrations) == 1
                               and cal_set.regimes[0].every_flight_state):
            return self.setup.bank(gains)
        self.regimes = tuple(cal_set.regimes)
        setups = [dataclasses.replace(self.setup, regime=r.name) for r in self.regimes]
        self.regime_banks = [s.bank(gains) for s in setups]
        for b in self.regime_banks[1:]:
            b.prepare_live()
        self.setup = setups[0]
        self.flight_states: dict = {}   # run -> (airspeed [kt], gross weight [kg]) received
        self._state_wait: dict = {}     # run -> node clock when its first sample waited for it
        self._held = collections.deque()  # released samples waiting for their run's state
        self.run_regimes: list = []     # per run started: its state, regime or reason
        self._regime_diag = (diagnostics.OK, "waiting for the first run's flight state", {})
        return self.regime_banks[0]

    def _make_outputs(self) -> None:
        rel = system_topics.ros_name  # relative: the aircraft's namespace (issue 29.2)
        self.prob_pub = self.create_publisher(HypothesisProbabilities, rel(system_topics.PROB_TOPIC),
                                              system_topics.qos("stream"))
        self.dec_pub = self.create_publisher(RevolutionDecision, rel(system_topics.DECISION_TOPIC),
                                             system_topics.qos("latched"))
        self.evidence_pub = self.create_publisher(RunEvidence, rel(system_topics.EVIDENCE_TOPIC),
                                                  system_topics.qos("latched"))
        self.severity_pub = self.create_publisher(SeverityEstimate,
                                                  rel(system_topics.SEVERITY_TOPIC),
                                                  system_topics.qos("latched"))
        self.onset_pub = self.create_publisher(OnsetEstimate, rel(system_topics.ONSET_TOPIC),
                                               system_topics.qos("latched"))
        self.cfg_pub = self.create_publisher(String, rel(system_topics.MMAE_CONFIG_TOPIC),
                                             system_topics.qos("latched"))
        self.log = fastlog.FastLog(self)
        self.diag = diagnostics.Diagnostics(self, naming.status_prefix(self),
                                            hardware_id="hums_mmae_bank",
                                            period_s=self.p["diagnostics_period_s"])

    def _reset_counters(self) -> None:
        self.published = {system_topics.PROB_TOPIC: 0, system_topics.DECISION_TOPIC: 0,
                          system_topics.EVIDENCE_TOPIC: 0, system_topics.SEVERITY_TOPIC: 0,
                          system_topics.ONSET_TOPIC: 0}
        self.latency = Percentiles()
        self.step_time = Percentiles()
        self.stamp_age = Percentiles()
        self.timing = SampleTimes(("complete_wall_ns", "published_wall_ns")) \
            if self.p["timing_path"] else None
        self.last_decision = None
        self.last_prob = None
        self.processed = 0
        self.last_sample_wall_ns = 0
        self.last_processed_mono = time.monotonic()  # the node's clock at the latest sample
        self._sensor_received_mark = 0
        self._window_marks: dict = {}  # name -> deque of (time, running total), _recent
        self._t_start = time.monotonic()
        self._loop_mono = self._t_start  # the node's clock at its latest callback (_awake)
        self._clock_s, self._clock_ns = clock_s(self), clock_ns(self)  # the node's time
        self._window_start = self._clock_s()  # _recent's first mark
        self._rate_mark = (self._clock_s(), {})

    def _wait_for_subscribers(self, executor) -> None:
        n, timeout = self.p["min_subscribers"], self.p["discovery_timeout_s"]
        if n <= 0:
            return
        pubs = [(self.prob_pub, n), (self.dec_pub, n), (self.evidence_pub, n), (self.diag.pub, n)]
        if not discovery.wait_for_matched(self, executor, pubs, timeout, "MMAE output subscribers",
                                          stop=self._stop):
            raise RuntimeError(f"discovery: the MMAE outputs did not reach {n} subscribers within "
                               f"{timeout} s")

    def _subscribe_inputs(self) -> None:
        """The last stream of a sample is executed and the others taken, or, with
        intake_period_s, every stream taken by the poll timer (module docstring)."""
        self.subs = []
        self.inputs = naming.child_node(self, "_inputs")  # issue 29.1: remappable
        self.taken = []  # (subscription, handler) of the streams taken
        self.taken_streams = []  # (subscription, stream) of the same
        streams = list(self.codec.streams)
        last = None if self.p["intake_period_s"] else streams.pop()
        self._last_stream = last
        for s in streams:
            sub = self.inputs.create_subscription(s.msg_type, system_topics.ros_name(s.topic),
                                                  queues.not_executed,
                                                  system_topics.qos("sensor"), raw=True)
            self.taken.append((sub, self._sensor_cb(s, trigger=False)))
            self.taken_streams.append((sub, s))
        if last is not None:
            self.subs.append(self.create_subscription(last.msg_type,
                                                      system_topics.ros_name(last.topic),
                                                      self._sensor_cb(last),
                                                      system_topics.qos("sensor"), raw=True))
        self.subs.append(self.create_subscription(Tacho, system_topics.ros_name(
            system_topics.TACHO_TOPIC), self._tacho_cb,
                                                  system_topics.qos("sensor")))
        self.tacho_sub = self.subs[-1]
        self.last_sub = self.subs[0] if last is not None else None
        if self.regimes is not None:  # taken at each run's start (_state_here), never executed
            from hums_interfaces.msg import FlightState

            self.state_sub = self.inputs.create_subscription(
                FlightState, system_topics.ros_name(system_topics.FLIGHT_STATE_TOPIC),
                queues.not_executed,
                system_topics.qos("latched"), raw=True)
            self.mmae.select = self._select_bank

    def config(self) -> dict:
        from hums_mmae.core.bank_setup import rotor_params_hash

        p = self.p
        return {"node": NODE_NAME, "hypotheses": self.names, "sensors": list(self.sensors.names),
                "noise": dict(self.sensors.noise), "channels": list(self.sensors.channels),
                "level": p["level"], "hypotheses_mode": p["hypotheses"],
                "samples_per_rev": p["samples_per_rev"], "revs_per_run": p["revs_per_run"],
                "p_min": p["p_min"], "gains": p["gains"],
                "process_noise_scale": p["process_noise_scale"],
                "discretization": p["discretization"],
                "rotor_params_path": p["rotor_params_path"],
                "rotor_params_hash": rotor_params_hash(self.setup.params()),
                "calibration_path": p["calibration_path"],
                "calibration_sha256": file_sha256(p["calibration_path"]),
                "known_inputs": p["known_inputs"], "speed_source": p["speed_source"],
                "regime_time_constant_s": p["regime_time_constant_s"],
                "gust_model": p["gust_model"],
                "gust": self.gust,
                "warm_start_revs": p["warm_start_revs"], "decision": p["decision"],
                "design_p_fa": p["design_p_fa"],
                # E31's or E37's learnt statistics and threshold (per regime bank; None: E11)
                "evidence_decision": None if self.evidence is None else
                [d.to_dict() for d in self.evidence],
                "bank_fingerprint": self.bank_fingerprint,
                "regimes": None if self.regimes is None else [r.to_dict() for r in self.regimes],
                "params": dict(p)}

    # ------------------------------------------------------------------ inputs
    def _take_inputs(self) -> None:
        """Everything queued on the taken streams, through their handlers."""
        for sub, handle in self.taken:
            for raw, _ in queues.take_raw(sub):
                handle(raw)

    def _sensor_cb(self, stream, trigger=True):
        key = stream.key
        from_cdr = stream.from_cdr  # raw subscription: no message objects on the hot path
        aligner = self.aligner
        if trigger:  # the sample's other streams were published before this one
            handle = self._sensor_cb(stream, trigger=False)
            taken, awake = self.taken, self._awake
            on_last = self._on_last_stream

            def last_cb(raw):
                awake()
                on_last([[r for r, _ in queues.take_raw(sub)] for sub, _ in taken], raw, handle)
            return last_cb

        def cb(raw):
            now = time.monotonic()
            try:
                stamp, idx, values = from_cdr(raw)
            except Exception as e:  # noqa: BLE001 - any malformed content: counted, dropped
                aligner.received[key] += 1
                aligner.reject(_reject_reason(e))
                return
            if aligner.add(key, stamp, idx, values, now) and aligner.completed:
                self._drain(now)  # incomplete: nothing new to release (the timer polls)
        return cb

    def _on_last_stream(self, queued, raw, handle) -> None:
        """A sample's last stream arrived (``raw``, its handler ``handle``); ``queued``: what
        was taken from every other stream's queue meanwhile, per taken stream. The usual case,
        one message of each stream for the same sample, goes in as one sample (the aligner's
        ``add_sample``: the same releases as message by message, about a third less CPU a
        sample: docs/mmae.md "The MMAE node's cost"); anything else message by message through
        the streams' handlers, in stream order, as before."""
        if all(len(q) == 1 for q in queued):
            msgs = []
            try:
                for (_, stream), q in zip(self.taken_streams, queued):
                    msgs.append((stream.key, *stream.from_cdr(q[0])))
                msgs.append((self._last_stream.key, *self._last_stream.from_cdr(raw)))
            except Exception:  # noqa: BLE001 - one of them is malformed: counted one by one below
                msgs = None
            if msgs is not None:
                now = time.monotonic()
                ready = self.aligner.add_sample(msgs, now)
                if ready is not None:
                    if ready:
                        self._drain(now, ready)
                    return
        for (_, h), q in zip(self.taken, queued):
            for r in q:
                h(r)
        handle(raw)

    def _tacho_cb(self, msg):
        try:
            pulse = sm.tacho_from_msg(msg)
        except sm.SensorMessageError:
            self.aligner.reject("tacho_inconsistent")
            return
        if self.p["intake_period_s"] and self._defer_pulses:
            self._waiting_pulses.append(pulse)  # added at the next tick (_take_block)
            return
        self._add_pulse(pulse, time.monotonic())

    def _add_pulse(self, pulse, now: float) -> None:
        """A tacho pulse into the aligner: the measured sample interval, and what it releases."""
        if pulse.before_flight:
            add_history_pulse(self.aligner, self.known_inputs, pulse)
            return
        if self.aligner.add_tacho(pulse, now):
            self.dt_ns = pulse.dt_ns
            if self.known_inputs is not None:  # what the aligner took (a held pulse confirmed
                for q in self.aligner.pulses:  # with this one, too), before what it releases
                    if q.sample_index > self._inputs_pulse_index:
                        self.known_inputs.add_pulse(q.stamp_ns, q.sample_index)
                        self._inputs_pulse_index = q.sample_index
            self._drain(now)

    def _awake(self) -> None:
        """Called first by every periodic or stream callback: a gap since the previous one
        longer than sensor_timeout_s (and ten poll periods) means the node itself was not
        running (frozen, starved), and the aligner must not count that gap as the sensors'
        silence."""
        now = time.monotonic()
        if now - self._loop_mono > self._stall_s:
            self.aligner.forgive_stall(now)
        self._loop_mono = now

    def _poll(self):
        self._awake()
        if self.severity is not None and self.severity.pending():
            self._publish_severities(self.severity.done())
        if self.p["intake_period_s"]:
            self._take_block()
            return
        self._take_inputs()  # e.g. the last stream is silent: the others still get in
        self._drain(time.monotonic())

    def _take_block(self) -> None:
        """Batched intake (intake_period_s): every stream's queue at once, with the wall time
        DDS received each message (rmw received_timestamp). The tacho pulses received since
        the last tick go in at their place among the sensor messages, by stamp: the truth
        publishes a pulse after the previous revolution's last sample, and the pulse added
        before that sample, still queued, would be checked against a phase extrapolated from a
        sample up to a period older (tacho_mismatch under a varying rotor speed, and with
        known inputs a revolution's first samples released before their pulse), which a
        wake-up per sample never saw."""
        queued = [[(raw, info.get("received_timestamp") or 0) for raw, info in queues.take_raw(sub)]
                  for sub, _ in self.taken_streams]
        now, wall_ns = time.monotonic(), time.time_ns()
        pulses, self._waiting_pulses = self._waiting_pulses, []
        for pulse in pulses:
            cut = [_count_before(q, pulse.stamp_ns) for q in queued]
            if any(cut):
                self._intake_block([q[:c] for q, c in zip(queued, cut)], now, wall_ns)
                queued = [q[c:] for q, c in zip(queued, cut)]
            self._add_pulse(pulse, now)
        self._intake_block(queued, now, wall_ns)

    def _intake_block(self, queued, now: float, wall_ns: int) -> None:
        """``queued``: per taken stream, [(CDR bytes, received wall ns)] -> the aligner's block
        path -> the bank. The aligner sees the messages arrive now, as an executed callback
        would (its timeouts judge what is still coming, not how long a backlog waited: a node
        frozen 3 s then released samples as incomplete whose other streams were merely
        queued); the latency figures start when DDS received a sample's last message, so they
        include the wait for this intake."""
        aligner, blocks, standard = self.aligner, [], True
        received_at: dict = {}  # stamp -> the node-clock time DDS received its latest message
        for (_, stream), raws in zip(self.taken_streams, queued):
            key, indices = stream.key, stream.indices
            block = stream.from_cdr_block([r for r, _ in raws]) if raws else None
            if block is not None:  # the usual case: every message of the stream's fixed layout
                stamps, values = block
                idxs, received = None, [rec for _, rec in raws]
            else:  # none, or some message needs the full decoding: one by one
                stamps, idxs, values, received = [], [], [], []
                for raw, rec in raws:
                    try:
                        stamp, idx, v = stream.from_cdr(raw)
                    except Exception as e:  # noqa: BLE001 - any malformed content: counted
                        aligner.received[key] += 1
                        aligner.reject(_reject_reason(e))
                        continue
                    standard = standard and idx is indices
                    stamps.append(stamp)
                    idxs.append(idx)
                    values.append(v)
                    received.append(rec)
                stamps = np.array(stamps, dtype=np.int64)
                values = np.array(values).reshape(len(stamps), len(indices)) if standard \
                    else values
            rec = np.array(received, dtype=np.int64)  # 0: not known, then the intake's time
            got = np.where(rec > 0, np.minimum(now, now - (wall_ns - rec) * 1e-9), now)
            for stamp, t in zip(stamps.tolist(), got.tolist()):
                if t > received_at.get(stamp, -math.inf):
                    received_at[stamp] = t
            blocks.append((key, stamps, idxs, values, np.full(len(stamps), now)))
        if not standard:  # a message with a subset of its stream's channels: one by one
            for (key, stamps, idxs, values, arrival), (_, stream) in zip(blocks,
                                                                       self.taken_streams):
                for j, stamp in enumerate(stamps.tolist()):
                    aligner.add(key, stamp, stream.indices if idxs is None else idxs[j],
                                values[j], float(arrival[j]))
            self._drain(now, received_at=received_at)
            return
        self._drain(now, aligner.add_block(
            [(key, stamps, stream.indices, values, arrival)
             for (key, stamps, _, values, arrival), (_, stream) in zip(blocks,
                                                                      self.taken_streams)],
            now), received_at)

    # ------------------------------------------------------------------ processing
    def _drain(self, now, ready=None, received_at=None):
        """Process the released samples (``ready``, else what the aligner releases now).
        ``received_at``: stamp -> when DDS received the sample's last message (the batched
        intake's latency reference), else the time its message was handled."""
        if ready is None:
            ready = self.aligner.poll(now)
        if self.regimes is not None:  # a run's first sample waits for the run's flight state
            ready = self._regime_gate(ready, now)
        for rs in ready:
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
                self.last_processed_mono = mono
                arrival = rs.arrival if received_at is None else \
                    received_at.get(rs.stamp_ns, rs.arrival)
                self.latency.add(mono - arrival)
                self.stamp_age.add(self._clock_ns() - rs.stamp_ns)  # the node's time
                if self.timing is not None:
                    self.timing.add(rs.stamp_ns, wall - round((mono - arrival) * 1e9), wall)

    def _publish_sample(self, so):
        if so.channels_used == 0 and so.reason == NO_BASELINE:  # not filtered: nothing to say
            return
        self.last_prob = so
        if not self.p["publish_probabilities"] or so.sample % self.p["probabilities_every"]:
            return
        # serialized directly (probabilities_encoder): a message object costs ~15x more a sample
        self.prob_pub.publish(self.prob_encoder.encode(
            so.stamp_ns, so.run, so.revolution, so.sample, so.phase, so.prob, so.log_lik,
            so.norm_residual, so.channels_used, so.rejected, so.reason))
        self.published[system_topics.PROB_TOPIC] += 1

    def _publish_decision(self, do):
        m = RevolutionDecision()
        sm.ns_to_time(do.stamp_ns, m.header.stamp)
        m.header.frame_id = sm.TACHO_FRAME
        m.run, m.revolution = do.run, do.revolution
        m.hypothesis_names = self.names
        m.fitness = _farray(do.fitness)
        m.identified_index = do.identified
        m.identified_name = (do.flag or NO_BASELINE) if do.flagged else self.names[do.identified]
        m.detected, m.final = do.detected, do.final
        m.samples_used, m.samples_rejected = do.samples_used, do.samples_rejected
        self.dec_pub.publish(m)
        self.published[system_topics.DECISION_TOPIC] += 1
        onset = self._onset_update(do) if not do.flagged and self.onset is not None else None
        if do.final and do.log_lik_sum is not None:
            self._publish_evidence(do, m.identified_name)
        if do.final and not do.flagged and self.severity is not None:
            self._submit_severity(do, m.identified_name, onset)
        if do.flagged:
            if do.final:
                self.log.warning(f"run {do.run}: not decided, " + (
                    f"E37: {do.flag_reason}" if do.flag else "no baseline for its flight regime"))
            return
        self.last_decision = do
        self.log.info(  # FastLog: rclpy's logger takes ~5 ms per line (hums_runtime.fastlog)
            f"run {do.run} rev {do.revolution + 1}: {self.names[do.identified]} "
            f"(q={do.fitness[do.identified]:.3f}){' FINAL' if do.final else ''}")

    def _publish_evidence(self, do, identified_name: str) -> None:
        """The run's evidence with its final decision (E19): what the ground station's
        sequential test reads (core/sequential.py, E20)."""
        e = RunEvidence()
        sm.ns_to_time(do.stamp_ns, e.header.stamp)
        e.header.frame_id = sm.TACHO_FRAME
        e.run = do.run
        e.hypothesis_names = self.names
        L = np.asarray(do.log_lik_sum, dtype=np.float64)
        e.log_likelihood_sums = _farray(L)
        e.log_likelihood_ratios = _farray(L - L[self.mmae.baseline])
        e.samples_used, e.samples_rejected = do.run_samples_used, do.run_samples_rejected
        e.identified_index = do.identified
        e.identified_name = identified_name
        e.detected = do.detected
        self.evidence_pub.publish(e)
        self.published[system_topics.EVIDENCE_TOPIC] += 1

    # ------------------------------------------------------------------ severity (issue 31)
    def _start_severity(self) -> None:
        """The severity sub-banks (nodes/severity_worker.py), built and warmed on their own
        thread while the node waits for data; one set-up per flight regime."""
        import dataclasses
        import uuid

        from hums_mmae.nodes.severity_worker import SeverityWorker

        self.severity = None
        self.flight_id = uuid.uuid4().hex   # this flight's identity in every estimate
        self.severity_counts = {"estimated": 0, "not_estimated": 0, "failed": 0}
        if self.p["severity_estimates"] == "none":
            return
        setups = {None: self.setup} if self.regimes is None else {
            r.name: dataclasses.replace(self.setup, regime=r.name) for r in self.regimes}
        faults = [n for n in self.names if n != self.names[self.mmae.baseline]]
        # the worker started at once (its process and imports: a flight's first estimates came
        # 6.7 s late without); with 'all' every fault's sub-bank is built at once too, since
        # every run needs each. With 'identified' a fault's sub-bank is built on its first
        # estimate (~0.3 s CPU a fault on a warm model cache): an aircraft whose runs name one
        # fault, or none, never builds the others (the warm-up of all four was 1.3 s of the
        # worker's ~3 s CPU in a 20-run flight; docs/mmae.md "The MMAE node's cost")
        self.severity = SeverityWorker(
            setups, warm=faults if self.p["severity_estimates"] == "all" else ())

    def _submit_severity(self, do, identified_name: str, onset=None) -> None:
        from hums_mmae.nodes.severity_worker import SeverityJob, faults_for

        faults = faults_for(self.p["severity_estimates"], identified_name,
                            [n for n in self.names if n != self.names[self.mmae.baseline]])
        if not faults:
            return
        z, u = self.mmae.run_data()
        key = None if self.regimes is None else self.run_regimes[-1]["regime"]
        # a fault that began within the run (issue 32): its severity from the onset on
        first = 0 if onset is None else onset.onset_revolution * self.p["samples_per_rev"]
        self.severity.submit(SeverityJob(do.run, do.stamp_ns, identified_name, faults, z, u,
                                         key, first))

    def _publish_severities(self, results) -> None:
        from hums_mmae.core import severity as sv

        p, nan = self.p, math.nan
        t0 = self.mmae.first_stamp_ns
        for r in results:
            j, e = r.job, r.estimate
            m = SeverityEstimate()
            sm.ns_to_time(j.stamp_ns, m.header.stamp)
            m.header.frame_id = sm.TACHO_FRAME
            m.run, m.aircraft, m.flight_id = j.run, p["aircraft"], self.flight_id
            m.flight_elapsed_s = (j.stamp_ns - t0) / 1e9 if t0 is not None else 0.0
            m.flight_hours = (p["flight_hours"] + m.flight_elapsed_s / 3600.0
                              if p["flight_hours"] >= 0 else nan)
            q = sv.quantity(r.fault)
            m.fault, m.identified = r.fault, r.fault == j.identified
            m.parameter, m.quantity, m.unit = q["parameter"], q["quantity"], q["unit"]
            m.first_sample, m.samples_used = j.first_sample, r.samples_used
            m.level = sv.DEFAULT_LEVEL
            if e is None:
                m.flagged, m.reason = True, r.reason
                m.estimate = m.lower = m.upper = m.change = m.change_lower = nan
                m.change_upper = m.change_sd = nan
                m.text = f"{r.fault}: not estimated ({r.reason})"
                self.severity_counts["not_estimated"] += 1
            else:
                m.estimate = sv.physical(r.fault, e.change)
                m.lower, m.upper = sv.physical(r.fault, e.low), sv.physical(r.fault, e.high)
                m.change, m.change_lower, m.change_upper = e.change, e.low, e.high
                m.change_sd, m.at_bound, m.level = e.sd, e.at_bound, e.level
                m.grid_changes = _farray(r.grid)
                m.log_likelihood_profile = _farray(r.profile)
                m.text = e.text()
                self.severity_counts["estimated"] += 1
                if m.identified:
                    self.log.info(f"run {j.run}: {m.text}")
            self.severity_pub.publish(m)
            self.published[system_topics.SEVERITY_TOPIC] += 1
        self.severity_counts["failed"] = self.severity.failures
        if self.severity.failures:
            self.diag.set("severity", diagnostics.WARN, f"{self.severity.failures} runs' "
                          f"severity not computed: {self.severity.last_error}", {})

    def _finish_severity(self) -> None:
        """At shutdown: the estimates still running, published (their runs were decided)."""
        if getattr(self, "severity", None) is None:
            return
        self._publish_severities(self.severity.wait(SEVERITY_SHUTDOWN_S))
        self.severity_counts["unfinished"] = self.severity.pending()
        self.severity.close()

    # ------------------------------------------------------------------ onset (issue 32)
    def _start_onset(self) -> None:
        """The per-run CUSUM of each fault against the baseline (core/onset.py, E28, E29)."""
        self.onset = None
        self.onset_counts = {"alarms": 0, "runs_with_onset": 0}
        if self.p["onset_threshold"] > 0:
            from hums_mmae.core.onset import OnsetDetector

            self.onset = OnsetDetector(self.names, self.names[self.mmae.baseline],
                                       self.p["onset_threshold"], self.p["onset_drift"])

    def _onset_update(self, do):
        """The decided revolution into the CUSUM; its alarm published with the decision (at the
        alarm's revolution) and again with the run's final decision, then with the evidence
        from the onset on. -> the run's estimate (None: no alarm)."""
        if do.revolution == 0:
            self.onset.reset()
        from hums_mmae.core.errors import DimensionError, ParameterError

        stamp0, rev_ll, _ = self.mmae.run_revolutions[-1]
        before = self.onset.estimate
        try:
            est = self.onset.update(do.revolution, stamp0, rev_ll)
        except (ParameterError, DimensionError) as e:   # e.g. a revolution out of order
            self.onset_counts["not_updated"] = self.onset_counts.get("not_updated", 0) + 1
            self.log.warning(f"run {do.run} rev {do.revolution + 1}: onset CUSUM not updated "
                             f"({e})")
            return before
        if est is not None and before is None:
            self.onset_counts["alarms"] += 1
            self._publish_onset(do, est, final=False)
            self.log.warning(f"run {do.run}: onset of {est.hypothesis} at revolution "
                             f"{est.onset_revolution + 1} (alarm at {est.alarm_revolution + 1}, "
                             f"CUSUM {est.statistic:.1f})")
        if do.final and est is not None:
            self.onset_counts["runs_with_onset"] += 1
            self._publish_onset(do, est, final=True)
        return est

    def _publish_onset(self, do, est, final: bool) -> None:
        m = OnsetEstimate()
        sm.ns_to_time(do.stamp_ns, m.header.stamp)
        m.header.frame_id = sm.TACHO_FRAME
        m.run, m.final, m.hypothesis = do.run, final, est.hypothesis
        m.onset_revolution, m.alarm_revolution = est.onset_revolution, est.alarm_revolution
        sm.ns_to_time(est.onset_stamp_ns, m.onset_stamp)
        sm.ns_to_time(est.alarm_stamp_ns, m.alarm_stamp)
        m.statistic, m.threshold = float(est.statistic), float(self.p["onset_threshold"])
        if final:   # E19 from the onset revolution to the run's end
            revs = self.mmae.run_revolutions[est.onset_revolution:]
            L = np.sum([r[1] for r in revs], axis=0)
            m.hypothesis_names = self.names
            m.log_likelihood_ratios = _farray(L - L[self.mmae.baseline])
            m.samples_used = int(sum(r[2] for r in revs))
        self.onset_pub.publish(m)
        self.published[system_topics.ONSET_TOPIC] += 1

    # ------------------------------------------------------------------ flight regimes
    def _take_flight_states(self) -> None:
        from rclpy.serialization import deserialize_message

        from hums_interfaces.msg import FlightState

        for raw, _ in queues.take_raw(self.state_sub):
            try:
                m = deserialize_message(raw, FlightState)
            except Exception:  # noqa: BLE001 - counted, that run then has no state
                self.aligner.reject("flight_state_malformed")
                continue
            self.flight_states[int(m.run)] = (float(m.indicated_airspeed_kt),
                                              float(m.gross_weight_kg))

    def _state_here(self, run: int, now: float) -> bool:
        """The run's flight state has arrived, or its first sample waited sensor_timeout_s."""
        if run not in self.flight_states:
            self._take_flight_states()
        if run in self.flight_states:
            return True
        waited = now - self._state_wait.setdefault(run, time.monotonic())
        return waited >= self.p["sensor_timeout_s"]

    def _regime_gate(self, ready, now: float) -> list:
        """The released samples in order, held from a run's first sample on until that run's
        flight state is here (the truth publishes it first, on another topic: no order)."""
        held = self._held
        held.extend(ready)
        out = []
        while held:
            rs = held[0]
            if rs.revolution == 0 and rs.phase == 0 and not self._state_here(rs.run, now):
                break
            out.append(held.popleft())
        return out

    def _select_bank(self, run: int):
        """OnlineMMAE's select: the bank of the run's flight regime, None = no baseline."""
        from hums_mmae.core.regimes import FlightState, select_regime

        got = self.flight_states.pop(run, None)
        for r in [r for r in self.flight_states if r < run]:  # runs never started
            del self.flight_states[r]
        self._state_wait.pop(run, None)
        state = None if got is None else FlightState(*got)
        sel = select_regime(self.regimes, state)
        reason = sel.reason if got is not None else \
            f"no flight state received for run {run} ({sel.reason})"
        entry = {"run": run, "airspeed_kt": None if got is None else got[0],
                 "gross_weight_kg": None if got is None else got[1],
                 "regime": sel.regime.name if sel.found else None,
                 "flags": [] if sel.found else [NO_BASELINE], "reason": "" if sel.found else reason}
        self.run_regimes.append(entry)
        del self.run_regimes[:-1000]
        flagged = sum(1 for e in self.run_regimes if e["flags"])
        vals = {"run [index]": run, "regimes [count]": len(self.regimes),
                "regime": entry["regime"] or "none",
                "airspeed [kt]": math.nan if got is None else got[0],
                "gross weight [kg]": math.nan if got is None else got[1],
                "runs without baseline [count]": flagged}
        if sel.found:
            self._regime_diag = (diagnostics.OK, f"run {run}: regime {sel.regime.describe()}",
                                 vals)
        else:
            self._regime_diag = (diagnostics.ERROR, f"run {run} not decided: {reason}", vals)
            self.log.warning(f"run {run}: {NO_BASELINE}: {reason}")
        self.diag.set("flight regime", *self._regime_diag)
        if sel.found and self.evidence is not None:   # E31: the regime's own statistics
            self.mmae.evidence = self.evidence[sel.index]
        if not sel.found:  # every such run on /diagnostics, not only the one a period shows
            self.diag.publish()
        return self.regime_banks[sel.index] if sel.found else None

    # ------------------------------------------------------------------ status
    def _bank_values(self):
        v = {"hypotheses [count]": len(self.names), "channels [count]": len(self.bank.channels),
             "bank build time [s]": self.build_s, "samples processed [count]": self.processed,
             "runs started [count]": self.mmae.runs_started,
             "incomplete samples [count]": self.aligner.counts["incomplete_sample"],
             "missing samples [count]": self.mmae.counts["missing_sample"]}
        if self.latency.n:
            v.update({"latency p50 [ms]": self.latency.q(50, RECENT) * 1e3,
                      "latency p99 [ms]": self.latency.q(99, RECENT) * 1e3,
                      "step time p50 [us]": self.step_time.q(50, RECENT) * 1e6})
        if self.last_prob is not None:
            for n, pr in zip(self.names, self.last_prob.prob):
                v[f"p {n} [-]"] = float(pr)
        return v

    def _input_rates(self) -> dict:
        a, now = self.aligner, self._clock_s()  # per second of the node's time
        t0, prev = self._rate_mark
        self._rate_mark = (now, dict(a.received))
        if t0 <= 0 or now <= t0:  # use_sim_time: no /clock yet at the last mark, or it went back
            return {k: math.nan for k in [*a.streams, "tacho"]}
        return {k: (a.received[k] - prev.get(k, 0)) / (now - t0)
                for k in [*a.streams, "tacho"]}

    def _status(self):
        self._awake()
        a, rates = self.aligner, self._input_rates()
        a.update_silence(time.monotonic())
        for s in a.streams:
            vals = {"received [count]": a.received[s], "rate [Hz]": rates[s]}
            if s in a.silent:
                self.diag.set(f"input {s}", diagnostics.STALE, "silent: no message for "
                              f"{self.p['sensor_timeout_s']} s, its channels treated as missing",
                              vals)
            else:
                self.diag.set(f"input {s}", diagnostics.OK,
                              "receiving" if a.received[s] else "no data yet", vals)
        window = self.p["diagnostics_window_s"]
        extrapolated = a.counts["tacho_extrapolated"]
        recent_x = self._recent("tacho_extrapolated", extrapolated)
        self.diag.set("input tacho", diagnostics.WARN if recent_x else diagnostics.OK,
                      f"pulses lost: {recent_x} samples extrapolated in the last {window:g} s"
                      if recent_x else "receiving" + (f" ({extrapolated} samples extrapolated "
                                                      "earlier)" if extrapolated else ""),
                      {"received [count]": a.received["tacho"], "rate [Hz]": rates["tacho"],
                       "extrapolated samples [count]": extrapolated,
                       f"extrapolated in the last {window:g} s [count]": recent_x})
        if self.known_inputs is not None:
            self._inputs_status(window)
        if self.warm_start is not None:
            self._warm_start_status()
        if self.mmae.innovation_average is not None:
            self._innovation_average_status()
        rej = self.rejections()
        total = sum(rej.values())
        recent = self._recent("validation", total)
        self.diag.set("input validation", diagnostics.WARN if recent else diagnostics.OK,
                      f"{recent} rejected or repaired inputs in the last {window:g} s "
                      f"({total} in all)" if recent else "all inputs valid"
                      + (f" for {window:g} s ({total} rejected or repaired earlier)"
                         if total else ""),
                      {f"{k} [count]": v for k, v in sorted(rej.items())})
        d, msg = self.last_decision, "waiting for data"
        if d is not None:
            msg = (f"run {d.run} rev {d.revolution + 1}: {self.names[d.identified]} "
                   f"q={d.fitness[d.identified]:.3f}")
        level = diagnostics.WARN if a.silent or recent_x else diagnostics.OK
        incomplete = a.counts["incomplete_sample"] + self.mmae.counts["missing_sample"]
        recent_i = self._recent("incomplete", incomplete)
        if recent_i:  # overload or a late stream: the bank ran on part of its channels
            level = diagnostics.WARN
            msg += (f"; {recent_i} samples incomplete or missing in the last "
                    f"{window:g} s ({incomplete} in all)")
        idle = self._idle_s()
        if idle is not None:  # data arrives, nothing comes out: the bank is blind
            level = diagnostics.ERROR
            top = ", ".join(f"{k} {v}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1])[:3])
            msg = (f"receiving sensor data but no sample processed for {idle:.1f} s"
                   + (f" (rejected: {top})" if top else ""))
        self.diag.set("filter bank", level, msg, self._bank_values())
        if self.regimes is not None:
            self.diag.set("flight regime", *self._regime_diag)

    def _warm_start_status(self) -> None:
        """'warm start' (E30): WARN while the latest run started with less tacho history than
        warm_start_revs (the flight's first run: from x0; or a lost run-start pulse), OK with it."""
        w = self.warm_start
        vals = {"warm start revolutions [count]": w.revs,
                "latest run's history [revolutions]": -1 if w.last_revs is None else w.last_revs,
                "runs started [count]": w.runs, "runs from x0 [count]": w.cold_runs,
                "runs with a short history [count]": w.short_runs}
        if w.last_revs is None:
            level, msg = diagnostics.OK, "waiting for the first run"
        elif w.last_reason:
            level, msg = diagnostics.WARN, f"latest run: {w.last_reason}"
        else:
            level, msg = diagnostics.OK, (f"each run starts from its filters' response to the "
                                          f"{w.revs} revolutions of tacho before it")
        self.diag.set("warm start", level, msg, vals)

    def _innovation_average_status(self) -> None:
        """'innovation average' (E37, decision 'innovation_tsa'): the latest run's statistic
        against the threshold; WARN when a run's average missed a phase: E31 decided it (a
        phase dropped in every revolution) or it was not decided (a sensor lost: its final
        decision flagged core/innovation_average.NO_INNOVATION_AVERAGE)."""
        o, d = self.mmae, self.mmae.last_average
        spread = o.evidence.realized_p_fa_interval()   # E48: its calibration's K
        vals = {"threshold": self.mmae.evidence.threshold,
                "calibration's healthy runs K [count]": (
                    -1 if o.evidence.calibration_runs is None else o.evidence.calibration_runs),
                "this calibration's p_FA, 90 % low (E48)": math.nan if spread is None else spread[0],
                "this calibration's p_FA, 90 % high (E48)": (
                    math.nan if spread is None else spread[1]),
                "latest run's statistic": math.nan if d is None else d.statistic,
                "latest run's phases without a complete sample [count]":
                    -1 if d is None else d.missing_phases,
                "runs decided by E31 instead [count]": o.e31_fallback_runs,
                "runs not decided [count]": o.undecided_runs}
        if d is None:
            level, msg = diagnostics.OK, "waiting for the first run's end"
        elif d.flagged:
            level, msg = diagnostics.WARN, f"latest run not decided: {d.reason}"
        elif not d.complete:
            level, msg = diagnostics.WARN, f"latest run: {d.reason} instead of E37"
        else:
            level, msg = diagnostics.OK, (
                f"latest run: max T_j {d.statistic:.3g} against {o.evidence.threshold:.3g}")
        earlier = o.e31_fallback_runs + o.undecided_runs
        if earlier and (d is None or d.complete):
            level = diagnostics.WARN
            msg += (f" ({o.e31_fallback_runs} earlier run(s) decided by E31 instead, "
                    f"{o.undecided_runs} not decided)")
        self.diag.set("innovation average", level, msg, vals)

    def _inputs_status(self, window: float) -> None:
        """'known inputs' (E16): ERROR while the latest sample's rotor speed is unknown (its
        revolution's tacho pulse lost: such samples are rejected "input_missing", the bank
        predicts only), WARN when that happened within the window."""
        k = self.known_inputs
        recent = self._recent("input_missing", k.missing)
        regime = k.speed.regime_speed
        vals = {"speed source": self.setup.speed_source,
                "samples without known inputs [count]": k.missing,
                f"without known inputs in the last {window:g} s [count]": recent,
                "regime rotor speed [rad/s]": float("nan") if regime is None else regime}
        if k.last_missing and self.processed and k.speed.pulses < 2:
            level, msg = diagnostics.WARN, ("rotor speed not known yet: the flight's first "
                                            "revolution (two tacho pulses needed), rejected")
        elif k.last_missing and self.processed:
            level, msg = diagnostics.ERROR, (
                f"rotor speed unknown: no tacho pulse for the current revolution; samples "
                f"rejected (input_missing), {recent} in the last {window:g} s")
        elif recent:
            level, msg = diagnostics.WARN, (f"rotor speed was unknown for {recent} samples in "
                                            f"the last {window:g} s (rejected: input_missing)")
        else:
            level, msg = diagnostics.OK, (f"rotor speed from the {self.setup.speed_source} "
                                          "(E16)" if self.processed else "waiting for data")
        self.diag.set("known inputs", level, msg, vals)

    def _recent(self, name: str, total: int) -> int:
        """How much of the running ``total`` was added in the last diagnostics_window_s: the
        statuses describe a recent window (one bad input long ago is no WARN now), in the
        node's time."""
        now = self._clock_s()
        marks = self._window_marks.setdefault(name, collections.deque([(self._window_start, 0)]))
        marks.append((now, total))
        while len(marks) > 1 and now - marks[1][0] >= self.p["diagnostics_window_s"]:
            marks.popleft()  # marks[0]: the latest mark at least a window old
        return total - marks[0][1]

    def _idle_s(self) -> float | None:
        """Seconds without a processed sample while sensor messages kept arriving, when that is
        longer than a revolution (at the stamps' measured rate, 1x until measured) and the
        aligner's own wait for a late stream (sensor_timeout_s); else None."""
        a = self.aligner
        received = sum(a.received[s] for s in a.streams)
        if received and not self._sensor_received_mark and not self.processed:
            self.last_processed_mono = time.monotonic()  # the first data: the clock starts now
        arrived, self._sensor_received_mark = received > self._sensor_received_mark, received
        rate = a.stamp_rate() or 1e9
        revolution_s = self.p["samples_per_rev"] * self.dt_ns / rate
        idle = time.monotonic() - self.last_processed_mono
        return idle if arrived and idle > max(revolution_s, self.p["sensor_timeout_s"]) else None

    def rejections(self) -> dict:
        out = {k: v for k, v in self.aligner.counts.items() if v}
        for k, v in self.mmae.counts.items():
            if v:
                out[k] = out.get(k, 0) + v
        return out

    # ------------------------------------------------------------------ shutdown
    def summary(self) -> dict:
        published = {**self.published, system_topics.MMAE_CONFIG_TOPIC: 1,
                     system_topics.DIAG_TOPIC: self.diag.published}
        return {"node": NODE_NAME, "published": published, "received": dict(self.aligner.received),
                "samples_processed": self.processed, "stop": self.stop_intake,
                "last_sample_wall_ns": self.last_sample_wall_ns,
                "runs_started": self.mmae.runs_started, "rejected": self.rejections(),
                "silent_streams": sorted(self.aligner.silent),
                "latency_ms": {"p50": self.latency.q(50) * 1e3, "p99": self.latency.q(99) * 1e3},
                "step_ms": {"p50": self.step_time.q(50) * 1e3, "p99": self.step_time.q(99) * 1e3,
                            "max": self.step_time.q(100) * 1e3},
                "stamp_age_ms": {"p50": self.stamp_age.q(50) / 1e6,
                                 "p99": self.stamp_age.q(99) / 1e6},
                "bank_build_s": self.build_s,
                "warm_start": None if self.warm_start is None else {
                    "revs": self.warm_start.revs, "runs": self.warm_start.runs,
                    "runs_from_x0": self.warm_start.cold_runs,
                    "runs_with_short_history": self.warm_start.short_runs},
                "innovation_average": None if self.mmae.innovation_average is None else {
                    "runs_decided_by_e31": self.mmae.e31_fallback_runs,
                    "runs_not_decided": self.mmae.undecided_runs,
                    "threshold": self.mmae.evidence.threshold},
                "onset": getattr(self, "onset_counts", {}),
                "severity": {"mode": self.p["severity_estimates"],
                             **getattr(self, "severity_counts", {}),
                             "flight_id": getattr(self, "flight_id", "")},
                "flight_regimes": None if self.regimes is None else {
                    "regimes": [r.name for r in self.regimes], "runs": self.run_regimes,
                    "flagged_runs": self.mmae.flagged_runs},
                "config": self.config()}

    def _take_queued(self) -> None:
        """At the stop: the inputs sent before the signal (queued, or still in flight from a
        publisher that stopped) through the streams' handlers in the order DDS received them;
        what the truth keeps sending after the signal is left (counted): a node stopped while
        its inputs still flow exits at once, and a launched flight's node, whose truth was
        stopped first, still processes all of its backlog (queues.take_sent_before)."""
        t = time.monotonic()
        sig = getattr(self._shutdown, "signal", None)
        at_ns = getattr(self._shutdown, "at_ns", None) or time.time_ns()
        streams = [s for _, s in self.taken_streams]
        subs = [(sub, True) for sub, _ in self.taken_streams]
        if self.last_sub is not None:
            streams.append(self._last_stream)
            subs.append((self.last_sub, True))
        handlers = [self._sensor_cb(s, trigger=False) for s in streams]
        tacho = len(subs)
        subs.append((self.tacho_sub, False))
        # the sensor streams say when everything sent before the signal is in; the tacho
        # (one pulse a revolution) is taken along and in the last pass
        queued, left = queues.take_sent_before(subs, at_ns, caught_up_by=range(tacho))
        for i, msg, _ in queued:
            if i == tacho:
                self._tacho_cb(msg)
            else:
                handlers[i](msg)
        self.stop_intake = {"signal": signal_name(sig), "queued_processed": len(queued),
                            "left_after_signal": left, "intake_s": time.monotonic() - t}
        self.get_logger().info(
            f"stopping ({self.stop_intake['signal']}): {len(queued)} queued input messages "
            f"(sent before the stop) processed, {left} sent after it left, in "
            f"{self.stop_intake['intake_s']:.3f} s")

    def finish(self):
        self._defer_pulses = False  # the stop takes its inputs message by message, in order
        for pulse in self._waiting_pulses:
            self._add_pulse(pulse, time.monotonic())
        self._waiting_pulses = []
        self._take_queued()
        self._drain(time.monotonic() + 1e6)  # release what is still pending
        self._status()
        self._finish_severity()
        self.diag.publish_final([self.prob_pub, self.dec_pub, self.evidence_pub,
                                 self.severity_pub, self.onset_pub])
        if self.p["summary_path"]:
            jsonio.write_json_atomic(self.p["summary_path"], self.summary())
        if self.timing is not None:
            self.timing.save(self.p["timing_path"])
        time.sleep(0.1)
        self.inputs.destroy_node()


def signal_name(signum) -> str:
    """'SIGTERM' / 'SIGINT' for a stop by signal, 'end' for a node that finished by itself."""
    import signal

    return signal.Signals(signum).name if signum is not None else "end"


def main(args=None) -> int:
    return node_main.run_node(MMAENode, args)


if __name__ == "__main__":
    sys.exit(main())
