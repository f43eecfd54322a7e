"""A recorded flight through the MMAE node's own code, offline (no ROS graph): the streaming
path (the node's aligner and online bank fed the recorded messages in recorded order), the batch
path on every complete run, and a bank's known inputs (E16) from the bag's tacho and stamps.

Shared by `hums analyze` (tools/analyze.py) and `hums calibrate BAGS` (tools/calibrate.py): a
leaf of both, so neither imports the other for it (issue 28.14: analyze <-> calibrate was an
import circle).
"""

from __future__ import annotations

import json

import numpy as np

from hums_runtime import system_topics


def recorded_config(msgs, topic):
    """The JSON of the latest message of a recorded configuration topic (None without one)."""
    if topic not in msgs or not msgs[topic]:
        return None
    return json.loads(msgs[topic][-1][1].data)


def stream_offline(flight, setup, bank, as_flown: bool = False) -> dict:
    """The MMAE node's path, fed with the recorded messages in recorded order. With a bank of
    known inputs (E16) each sample's u comes from the recorded tacho pulses and sample stamps,
    as in the node (nodes/align.KnownInputs, every sample waiting for its revolution's pulse).
    as_flown (`bank` is the set-up's own): also the node's warm start (E30, from the recorded
    tacho before each run) and its evidence decision (E31) when the set-up has them.
    Returns also the pulses the aligner accepted (``pulses_ns``, what the node's known inputs
    are made of: ``flight_inputs``)."""
    from hums_mmae.nodes.align import (
        KnownInputs,
        OnlineMMAE,
        SampleAligner,
        WarmStart,
        add_history_pulse,
    )
    from hums_sensors import messages as sm

    p = flight["mmae"]["params"]
    codec = sm.SensorCodec.from_sensor_set(setup.sensors)
    inputs = None
    if setup.known_inputs != "none":
        from hums_mmae.core.tacho import TachoSpeed

        inputs = KnownInputs(TachoSpeed(setup.params().rotor_speed, setup.regime_time_constant_s,
                                        setup.speed_source, p["samples_per_rev"]),
                             p["samples_per_rev"])
    aligner = SampleAligner(len(codec.channels), [s.key for s in codec.streams],
                            p["samples_per_rev"], p["revs_per_run"], 1e9, 10**9,
                            bool(p.get("wait_for_tacho")) or inputs is not None)
    warm = evidence = None
    if as_flown and setup.warm_start_revs:
        warm = WarmStart(inputs, setup.warm_start_revs, p["samples_per_rev"],
                         setup.params().rotor_speed, setup.regime_time_constant_s,
                         setup.speed_source)
    if as_flown:
        evidence = flown_evidence_decision(setup)
    mmae = OnlineMMAE(bank, p["samples_per_rev"], p["revs_per_run"], inputs=inputs,
                      warm_start=warm, evidence=evidence)
    pulses_ns, last_index = [], -1
    events = []
    for s in codec.streams:
        for t, m in flight["msgs"].get(s.topic, []):
            events.append((t, 1, s, m))
    for t, m in flight["msgs"].get(system_topics.TACHO_TOPIC, []):
        events.append((t, 0, None, m))
    events.sort(key=lambda e: (e[0], e[1]))
    samples, decisions, zs = [], [], {}
    dt_ns = None

    def drain(now):
        for rs in aligner.poll(now):
            zs[rs.stamp_ns] = rs.z.copy()
            so, do = mmae.process(rs, dt_ns)
            samples.extend(so)
            decisions.extend(do)

    for t, kind, s, m in events:
        now = t / 1e9
        if kind == 0:
            try:
                pulse = sm.tacho_from_msg(m)
            except sm.SensorMessageError:
                aligner.reject("tacho_inconsistent")
                continue
            if pulse.before_flight:   # the tacho's history before run 0 (the node's too)
                if add_history_pulse(aligner, inputs, pulse):
                    pulses_ns.append(int(pulse.stamp_ns))
                continue
            if aligner.add_tacho(pulse):
                dt_ns = pulse.dt_ns
                for q in aligner.pulses:   # the node's _add_pulse: what the aligner took
                    if q.sample_index > last_index:
                        pulses_ns.append(int(q.stamp_ns))
                        last_index = q.sample_index
                        if inputs is not None:
                            inputs.add_pulse(q.stamp_ns, q.sample_index)
        else:
            try:
                stamp, idx, v = s.from_msg(m)
            except sm.SensorMessageError:
                aligner.reject("bad_message")
                continue
            aligner.add(s.key, stamp, idx, v, now)
        drain(now)
    # release what is left (the node does it at shutdown)
    aligner.timeout = -1.0
    drain(float("inf"))
    rejected = dict(aligner.counts)
    for k, v in mmae.counts.items():
        rejected[k] = rejected.get(k, 0) + v
    return {"samples": samples, "decisions": decisions, "z": zs,
            "rejected": {k: v for k, v in rejected.items() if v},
            "pulses_ns": np.asarray(pulses_ns, dtype=np.int64)}


def flight_inputs(off, setup, stamps_ns) -> np.ndarray | None:
    """u (runs, samples, 2) of a bank with known inputs (E16) on runs of the recorded flight,
    from its accepted tacho pulses and the runs' sample stamps (integer ns), exactly as the MMAE
    node computes them (BankSetup.inputs_from_stamps); NaN where the node has none (the flight's
    first revolution). None for a bank without known inputs: nothing is asked of the user."""
    if setup.known_inputs == "none":
        return None
    return setup.inputs_from_stamps(off["pulses_ns"], np.asarray(stamps_ns, dtype=np.int64))


def flown_evidence_decision(setup):
    """E31's or E37's decision the node flew (core/decisions.EvidenceDecision or
    core/innovation_decision.InnovationTSADecision, its calibration's statistics; of a file of
    several regimes the first's), None for E11."""
    if setup.decision == "argmax":
        return None
    cal_set = setup.calibration_set()
    return setup.evidence_decision(None if cal_set is None else cal_set.calibrations[0])


def batch_runs(off, setup, bank, n_per_run) -> dict:
    """FilterBank.run on every complete run of the offline stream."""
    from hums_mmae.core.decisions import fitness_per_revolution

    by_run: dict = {}
    for so in off["samples"]:
        by_run.setdefault(so.run, []).append(so)
    out = {}
    n_rev = setup.samples_per_rev
    innovations = setup.decision == "innovation_tsa"   # E37 averages the baseline's innovations
    for run, ss in sorted(by_run.items()):
        if len(ss) != n_per_run or [s.sample for s in ss] != list(range(n_per_run)):
            continue
        z = np.stack([off["z"].get(s.stamp_ns, np.full(len(bank.channels), np.nan)) for s in ss])
        stamps = [s.stamp_ns for s in ss]
        u = flight_inputs(off, setup, [stamps])
        # E30: the node's start from the recorded tacho before the run (None without)
        u_hist = None if not setup.warm_start_revs else \
            setup.history_from_stamps(off["pulses_ns"], stamps[:1])[0]
        if u is None:
            hist = bank.run(z[None], phase0=0, store_residuals=innovations)
        else:   # E16; the node's rule: a sample without its inputs is predict-only
            zu = np.where(np.isfinite(u[0]).all(axis=-1)[:, None], z, np.nan)
            hist = bank.run(zu[None], phase0=0, store_residuals=innovations, u=u, u_history=u_hist)
        q = fitness_per_revolution(hist.prob, n_rev)[0]
        out[run] = {"prob": hist.prob[0], "fitness": q, "stamps": stamps, "z": z,
                    "u": None if u is None else u[0],
                    "log_lik": hist.log_lik[0], "used": hist.rejected[0] == 0}
        if innovations:   # E36's samples: accepted with every channel, as the node averages
            out[run].update({"innovations": hist.norm_residual[0, :, 0, :], "phase": hist.phase,
                             "complete": (hist.rejected[0] == 0) & ~hist.missing[0].any(axis=-1)})
    return out
