"""Live input handling of the MMAE node, rclpy-free so it is unit-testable and reusable offline.

``SampleAligner``: sensor messages (one per stream and sample, common stamp) and tacho pulses
-> complete samples z (m,) in stamp order with their run / revolution / phase.
``OnlineMMAE``: complete samples -> bank.step per sample (E6-E9) and one decision per
revolution (E10, E11), the bank reset at the start of every single run.
``KnownInputs``: with a bank of known inputs (E16, docs/method.md 2.1), each sample's u from the
tacho pulses and the sample stamps (core/tacho.py's ``TachoSpeed``, causal by stamp).

Alignment rules (documented in docs/ros.md):
* A sample is identified by its stamp; its flight index is ``pulse.sample_index +
  round((stamp - pulse.stamp) / dt)`` from the latest tacho pulse at or before it, its phase
  that index mod N. dt is the *measured* one of that revolution (the pulse interval / N, see
  ``_interval``), not the nominal one: the rotor speed varies (governor, ~1 %), and at N = 128
  a nominal dt slips ~1 sample a revolution. The offset is counted from the last released
  sample of the revolution when there is one (else from the pulse), so a speed change within
  the revolution not yet bracketed by its closing pulse costs a fraction of a sample per step,
  not per revolution. A stamp more than dt/4 off that grid is rejected ("off_grid").
* A sample is released when every live stream has delivered it, in stamp order. Its phase comes
  from the latest pulse, extrapolated over whole revolutions (the sample grid is exact); each new
  pulse is checked against that extrapolation ("tacho_mismatch" if it disagrees). With
  ``wait_for_tacho`` a sample also waits for its own revolution's pulse (up to the timeout). A
  sample two or more revolutions past the latest pulse counts "tacho_extrapolated" (pulse lost).
  A stream with no message for ``sensor_timeout_s`` is *silent*: samples
  are released without it (its channels NaN = missing for the bank) until it speaks again. A
  sample still incomplete after ``sensor_timeout_s`` is released with what it has; a revolution
  whose tacho pulse is lost is extrapolated from the previous pulse after ``sensor_timeout_s``.
* A message for a stamp already released is rejected ("duplicate_stamp" if that stamp was
  released, else "out_of_order"); a second message of one stream for a pending stamp is
  "duplicate_stamp". Nothing of it reaches the bank.
* Samples of a run whose start (revolution 0, phase 0) was not seen are skipped
  ("outside_run"); a gap inside a run is filled by predict-only steps (all channels missing,
  flagged rejected "missing_sample"), so the bank's phase never slips.
* A stamp must be plausible before it may move anything ("implausible_stamp" otherwise): at
  most ``max_ahead_runs`` single runs ahead of its reference, plus twice the stamps' measured
  rate times the node-clock time since that reference arrived (a silent stream or a lost pulse
  moves the window on with the node's clock, at any real-time factor). The reference of a
  message is its own stream's previous message (a backlog in the executor never makes a stream
  implausible), of a stream's first message the present (the latest pulse or released sample,
  whichever is later: the run in progress), of a pulse the previous pulse. An implausible
  message or pulse is counted and dropped: it is never released, never becomes a stream's
  newest stamp and never becomes the latest pulse, so one bad stamp cannot make every later
  sample "out_of_order". A message too far ahead is held until its stream's next message:
  if that one continues from it, the jump was real (messages lost in an overflowing queue, a new
  timeline) and both go in; if it continues the old timeline, the held one is dropped. Pulses
  likewise. A message inside the window but ahead of its stream's own timeline (more than a
  sample, more than the node's clock explains) is pending but never released until a later
  message of the stream confirms it, or the stream's message for that stamp replaces it (the
  outlier, "implausible_stamp"): one copy stamped ahead, or a NaN ahead, costs no real sample.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import math

import numpy as np

REASONS = ("out_of_order", "duplicate_stamp", "off_grid", "before_first_tacho", "outside_run",
           "tacho_mismatch",
           "unknown_channel", "wrong_length", "wrong_frame", "bad_message", "tacho_out_of_order",
           "tacho_inconsistent", "incomplete_sample", "tacho_extrapolated", "missing_sample",
           "nonfinite_value", "implausible_stamp", "input_missing")


@dataclasses.dataclass
class ReadySample:
    stamp_ns: int
    flight_index: int
    run: int
    revolution: int
    phase: int
    z: np.ndarray  # (m,), NaN where missing
    missing_streams: tuple
    arrival: float  # monotonic time of the message that completed it (latency reference)


_DROPPED = object()  # SampleAligner._ready: the sample was counted and dropped


class _Pending:
    __slots__ = ("z", "have", "first", "last", "checked", "jumped")

    def __init__(self, m, now):
        self.z = np.full(m, np.nan)
        self.have: set = set()
        self.first = now
        self.last = now
        self.checked = False
        self.jumped: set = set()  # streams whose message here jumped ahead of their timeline


class SampleAligner:
    def __init__(self, n_channels: int, streams, samples_per_rev: int, revs_per_run: int,
                 sensor_timeout_s: float = 0.5, max_pending: int = 256,
                 wait_for_tacho: bool = False, max_ahead_runs: float = 2.0):
        self.m = int(n_channels)
        self.streams = tuple(streams)
        self.N, self.R = int(samples_per_rev), int(revs_per_run)
        self.timeout = float(sensor_timeout_s)
        self.max_pending = int(max_pending)
        self.wait_for_tacho = bool(wait_for_tacho)
        self.max_ahead_runs = float(max_ahead_runs)
        self._pulse_arrival: float | None = None  # node clock when the latest pulse arrived
        self._released_arrival: float | None = None  # ... when the last released sample did
        self._rate_marks = collections.deque(maxlen=64)  # (stamp, node clock) of releases
        self._held: dict = {}  # stream -> (stamp, idx, values, now) of a message too far ahead,
        #                        "tacho" -> (pulse, now)
        self._jumps: dict = {}  # stream -> pending stamps its message reached by a jump (not
        #                         yet confirmed by a later message of the stream, issue 28.5a)
        self._prev_seen: dict = {}  # stream -> node clock of its message before the last
        self.completed = False  # the last add() completed its sample
        self.pending: dict[int, _Pending] = {}
        self._order: list[int] = []  # sorted pending stamps
        self.pulses: list = []  # recent TachoPulse, by sample_index
        self.last_released: int | None = None
        self._anchor: tuple | None = None  # (stamp, flight index) of the last released sample
        self._recent = collections.deque(maxlen=4096)
        self._recent_set: set = set()
        self.last_seen = {s: None for s in self.streams}
        self.last_stamp = {s: -1 for s in self.streams}  # newest stamp each stream delivered
        self.silent: set = set()
        self.counts = collections.Counter()
        self.received = collections.Counter()
        # add_sample's common path needs every step it takes (<= 1.5 samples) inside the
        # smallest window _stream_check allows (max_ahead_runs single runs)
        self._sample_path = self.max_ahead_runs * self.R * self.N >= 1.5 and self.max_pending >= 1

    # ------------------------------------------------------------------ inputs
    def reject(self, reason: str, n: int = 1) -> None:
        self.counts[reason] += n

    # ------------------------------------------------------------------ plausibility
    def stamp_rate(self) -> float | None:
        """Stamp nanoseconds per second of the node's clock, measured on released samples (the
        flight's real-time factor times 1e9); None until measured over at least 0.1 s."""
        if len(self._rate_marks) < 2:
            return None
        (s0, t0), (s1, t1) = self._rate_marks[0], self._rate_marks[-1]
        return (s1 - s0) / (t1 - t0) if t1 - t0 >= 0.1 and s1 > s0 else None

    def _allowed_ahead(self, dt_ns: float, since_s: float | None) -> float:
        """How far (ns) a stamp may lie ahead of its reference: ``max_ahead_runs`` single runs,
        plus twice the measured stamp rate times the node-clock time since the reference
        arrived."""
        allowed = self.max_ahead_runs * self.R * self.N * dt_ns
        rate = self.stamp_rate()
        if rate is not None and since_s is not None and since_s > 0:
            allowed += 2.0 * rate * since_s
        return allowed

    def plausible(self, stamp: int, now: float | None, dt_ns: float | None = None) -> bool:
        """Is ``stamp`` within the window of the present, the latest pulse or released sample
        (module docstring)? For a stream's first message, and for samples queued before there
        was any reference (True then: checked again before release)."""
        refs = []
        if self.pulses:
            refs.append((self.pulses[-1].stamp_ns, self._pulse_arrival))
            dt_ns = self.pulses[-1].dt_ns
        if self.last_released is not None and self._released_arrival is not None:
            refs.append((self.last_released, self._released_arrival))
        if not refs or dt_ns is None:
            return True
        ref, arrived = max(refs, key=lambda r: r[0])
        since = now - arrived if now is not None and arrived is not None else None
        return stamp - ref <= self._allowed_ahead(dt_ns, since)

    def _stream_check(self, stream: str, stamp: int, now: float, prev_seen) -> str:
        """"ok", "hold" or "confirm" for a message, against its own stream's previous one (one
        publisher: consecutive messages are a sample apart, so a backlog or a late tacho never
        makes them implausible); a stream's first message against the present. A message too
        far ahead is held ("hold"); the stream's next message decides: if it continues from the
        held one, the jump was real (messages lost in an overflowing queue, another flight
        replayed into the node) and both go in ("confirm"); if it continues the old timeline,
        the held one was an outlier and is dropped as implausible_stamp."""
        if not self.pulses:
            return "ok"  # no sample interval yet: checked before release
        dt = self.pulses[-1].dt_ns
        held = self._held.get(stream)
        if held is not None:
            since = now - held[3] if now is not None and held[3] is not None else None
            if 0 < stamp - held[0] <= self._allowed_ahead(dt, since):
                return "confirm"
        prev = self.last_stamp.get(stream, -1)
        if prev < 0:
            ok = self.plausible(stamp, now)
        else:
            since = now - prev_seen if now is not None and prev_seen is not None else None
            ok = stamp - prev <= self._allowed_ahead(dt, since)
        return "ok" if ok else "hold"

    def add_tacho(self, pulse, now: float | None = None) -> bool:
        if pulse.samples_per_rev != self.N or pulse.revs_per_run != self.R:
            self.reject("tacho_inconsistent")
            return False
        if self.pulses and pulse.sample_index <= self.pulses[-1].sample_index:
            self.reject("tacho_out_of_order")
            return False
        if self.pulses:  # against the previous pulse, held and confirmed like a message
            prev = self.pulses[-1]
            since = now - self._pulse_arrival if now is not None and \
                self._pulse_arrival is not None else None
            held = self._held.pop("tacho", None)
            if held is not None and 0 < pulse.sample_index - held[0].sample_index <= 2 * self.N \
                    and 0 < pulse.stamp_ns - held[0].stamp_ns <= self._allowed_ahead(
                        pulse.dt_ns, None if now is None or held[1] is None else now - held[1]):
                self._append_pulse(held[0], held[1])  # the next pulse agrees: a real jump
            elif pulse.stamp_ns - prev.stamp_ns > self._allowed_ahead(pulse.dt_ns, since):
                if held is not None:
                    self.reject("implausible_stamp")
                self._held["tacho"] = (pulse, now)
                return False
            elif held is not None:
                self.reject("implausible_stamp")  # the pulses went on from the old timeline
        self._append_pulse(pulse, now)
        return True

    def _append_pulse(self, pulse, now) -> None:
        if self.pulses:  # the pulse must agree with the phase extrapolated from the last one
            prev = self.pulses[-1]
            k, frac = self._offset(pulse.stamp_ns, prev)
            total = prev.revolution + k // self.N
            if (k != pulse.sample_index - prev.sample_index or k % self.N or frac > 0.25
                    or pulse.run != prev.run + total // self.R
                    or pulse.revolution != total % self.R):
                self.reject("tacho_mismatch")
        self.pulses.append(pulse)
        self._pulse_arrival = now
        if len(self.pulses) > 64:
            del self.pulses[:-32]
        self.received["tacho"] += 1

    def add(self, stream: str, stamp: int, idx, values, now: float) -> bool:
        """One stream's channels of the sample at ``stamp``; False if rejected (counted).
        ``completed`` then says whether this message completed its sample (every live stream
        has delivered it): only then can ``poll`` release something new."""
        self.completed = False
        self.received[stream] += 1
        prev_seen, self.last_seen[stream] = self.last_seen.get(stream), now
        self._prev_seen[stream] = prev_seen
        self.silent.discard(stream)
        verdict = self._stream_check(stream, stamp, now, prev_seen)  # before it can become
        held = self._held.pop(stream, None)                           # the newest stamp
        if verdict == "hold":
            if held is not None:
                self.reject("implausible_stamp")  # the one held before: never confirmed
            self._held[stream] = (stamp, idx, values, now)
            return False
        if verdict == "confirm":
            self._admit(stream, *held)
            completed = self.completed
            ok = self._admit(stream, stamp, idx, values, now)
            self.completed = self.completed or completed
            return ok
        if held is not None:
            self.reject("implausible_stamp")  # the stream went on from the old timeline
        return self._admit(stream, stamp, idx, values, now)

    def _admit(self, stream: str, stamp: int, idx, values, now: float) -> bool:
        self.completed = False
        prev = self.last_stamp.get(stream, -1)
        if stamp > prev:
            self.last_stamp[stream] = stamp
        if self.last_released is not None and stamp <= self.last_released:
            self.reject("duplicate_stamp" if stamp in self._recent_set else "out_of_order")
            return False
        jumps = self._jumps.get(stream)
        if jumps:
            half = self.pulses[-1].dt_ns / 2 if self.pulses else 0.0
            for j in sorted(jumps):
                if j == stamp:
                    continue  # the same stamp: replaced below
                ej = self.pending.get(j)
                if abs(stamp - j) <= half and ej is not None and stream in ej.jumped:
                    # the stream's own message for the sample the jumped one claimed (its stamp
                    # a few ns apart): that one was the outlier, dropped
                    jumps.discard(j)
                    ej.jumped.discard(stream)
                    ej.have.discard(stream)
                    ej.z[idx] = np.nan
                    if not ej.have:
                        self._order.remove(j)
                        del self.pending[j]
                    self.reject("implausible_stamp")
                elif j < stamp:  # a later message of the stream: the jump was real (a gap)
                    jumps.discard(j)
                    if ej is not None:
                        ej.jumped.discard(stream)
        e = self.pending.get(stamp)
        if e is None:
            e = self.pending[stamp] = _Pending(self.m, now)
            e.checked = bool(self.pulses)  # else: checked against the present before release
            bisect.insort(self._order, stamp)
        elif stream in e.have:
            if stream not in e.jumped or np.array_equal(e.z[idx], np.asarray(values, float),
                                                        equal_nan=True):
                self.reject("duplicate_stamp")  # (a copy of the jumped one confirms nothing)
                return False
            # the stream's timeline caught up with a message that had jumped ahead of it: that
            # one was the outlier (a copy stamped ahead, a NaN ahead), this is the real one
            self.reject("implausible_stamp")
            e.jumped.discard(stream)
            self._jumps[stream].discard(stamp)
            e.first = now
        if self.pulses and prev >= 0 and stream in self.streams and self._jump(
                stream, stamp - prev, now):
            # ahead of the stream's own timeline by more than a sample: held pending (never
            # released) until a later message of the stream confirms it, or the stream's
            # message for this stamp replaces it; the real samples before it go on meanwhile
            e.jumped.add(stream)
            self._jumps.setdefault(stream, set()).add(stamp)
        v = np.asarray(values, dtype=float)
        if not math.isfinite(v.sum()) and (bad := ~np.isfinite(v)).any():  # one call usually
            self.reject("nonfinite_value", int(bad.sum()))
            v = np.where(bad, np.nan, v)
        e.z[idx] = v
        e.have.add(stream)
        e.last = now
        # the caller need only poll when a sample became complete (timeouts: its periodic poll)
        self.completed = len(e.have) == len(self.streams) or bool(self.silent) and all(
            s in e.have for s in self.streams if s not in self.silent)
        return True

    # ------------------------------------------------------------------ releasing
    def _pulse_for(self, stamp: int):
        ps = self.pulses
        for p in reversed(ps):
            if p.stamp_ns <= stamp + p.dt_ns / 2:
                return p
        return None

    def _interval(self, pulse) -> float:
        """Sample spacing [ns] in the revolution(s) starting at ``pulse``: the mean over the
        pulse interval that brackets it when the next pulse is in, else over the interval that
        ends at it, else (first pulse) the nominal one from its rotor speed field."""
        ps = self.pulses
        i = next((j for j in range(len(ps) - 1, -1, -1) if ps[j] is pulse), None)
        if i is not None and i + 1 < len(ps):
            a, b = ps[i], ps[i + 1]
        elif i is not None and i > 0:
            a, b = ps[i - 1], ps[i]
        elif i is None and ps and ps[-1].sample_index < pulse.sample_index:
            a, b = ps[-1], pulse
        else:
            return pulse.dt_ns
        return (b.stamp_ns - a.stamp_ns) / (b.sample_index - a.sample_index)

    def _offset(self, stamp, pulse):
        """-> (k, frac): ``stamp`` is sample ``pulse.sample_index + k``, ``frac`` samples off
        the grid of the measured spacing, counted from the last released sample at or after
        the pulse (see the module doc), else from the pulse."""
        dt = self._interval(pulse)
        a = self._anchor
        if a is not None and a[1] >= pulse.sample_index and a[0] < stamp:
            base_stamp, base_k = a[0], a[1] - pulse.sample_index
        else:
            base_stamp, base_k = pulse.stamp_ns, 0
        off = (stamp - base_stamp) / dt
        j = int(round(off))
        return base_k + j, abs(off - j)

    def forgive_stall(self, now: float) -> None:
        """The node itself did not run for a while (frozen, starved of CPU): the streams it
        could not hear from meanwhile are not silent for that. Every stream heard from before
        (and not already silent) counts as seen ``now``: a silence is measured on the node's
        running time. Without this, after a 3 s freeze the executed stream (its messages still
        queued in the executor) was declared silent and its samples released without it."""
        for s, t in self.last_seen.items():
            if t is not None and s not in self.silent:
                self.last_seen[s] = max(t, now)

    def update_silence(self, now: float) -> None:
        """Mark the streams with no message for ``timeout`` as silent (poll does this first;
        the status report calls it too, so it never describes a silence it has not noticed)."""
        for s, t in self.last_seen.items():
            if t is not None and now - t > self.timeout:
                self.silent.add(s)
            elif t is None and self.pending and now - self.pending[self._order[0]].first > self.timeout:
                self.silent.add(s)

    def poll(self, now: float) -> list:
        """Samples that can be processed now, in stamp order."""
        self.update_silence(now)
        out = []
        required = [s for s in self.streams if s not in self.silent]
        while self._order:
            stamp = self._order[0]
            e = self.pending[stamp]
            complete = all(s in e.have for s in required)
            overdue = now - e.first > self.timeout or len(self._order) > self.max_pending
            if not complete and overdue and now - e.first <= 10 * self.timeout:
                # a stream that is merely behind (its newest stamp is older: the message is
                # still queued, e.g. a busy node) is waited for; one that has moved past this
                # stamp skipped it, and only then is the sample released without it. Also
                # beyond max_pending: after a node was frozen for 6 s (more than 4096 samples
                # at 1x) the executed stream's backlog came one message a callback while the
                # taken streams were in at once, and releasing on the count made 7073 of 12800
                # samples incomplete and their late messages out of order (a backlog is
                # bounded anyway, by the sensor topics' queue depth)
                behind = [s for s in required if s not in e.have and self.last_stamp[s] < stamp]
                if behind:
                    overdue = False
            if not (complete or overdue):
                break
            if e.jumped and not all(s in self.silent for s in e.jumped) \
                    and len(self._order) <= self.max_pending:
                break  # ahead of its stream's timeline, unconfirmed: the real samples first
            if not e.checked and not self.plausible(stamp, now):  # queued before any pulse
                self.reject("implausible_stamp")
                self._order.pop(0)
                self._forget_jumps(stamp, e)
                del self.pending[stamp]  # moves nothing: last_released stays
                continue
            missing = () if len(e.have) == len(self.streams) else \
                tuple(s for s in self.streams if s not in e.have)
            rs = self._ready(stamp, e.z, missing, e.last, overdue)
            if rs is None:
                break  # waits (for the first pulse, or with wait_for_tacho its own)
            self._order.pop(0)
            self._forget_jumps(stamp, e)
            del self.pending[stamp]
            if rs is not _DROPPED:
                out.append(rs)
        return out

    def _jump(self, stream: str, ahead_ns: int, now) -> bool:
        """Is a message ``ahead_ns`` past its stream's newest one a jump ahead of the stream's
        timeline: more than a sample and more than the node's clock explains since the stream's
        previous message (a silence of the whole flight moves the stamps on with the clock)?"""
        dt = self.pulses[-1].dt_ns
        if ahead_ns <= 1.5 * dt:
            return False
        rate, seen = self.stamp_rate(), self._prev_seen.get(stream)
        explained = rate * (now - seen) if rate and seen is not None and now is not None else 0.0
        return ahead_ns > 1.5 * dt + 1.5 * max(explained, 0.0)

    def _forget_jumps(self, stamp, e) -> None:
        for s in e.jumped:
            self._jumps.get(s, set()).discard(stamp)

    def _ready(self, stamp: int, z, missing: tuple, arrival: float, overdue: bool):
        """The oldest waiting sample -> its ReadySample (released: last_released, the rate
        marks and the anchor move on), _DROPPED (counted, released as dropped), or None
        (it waits: nothing moves). Shared by ``poll`` and ``add_block``."""
        pulse = self._pulse_for(stamp)
        if pulse is None:
            if not self.pulses and not overdue:
                return None  # wait for the first tacho pulse
            self._drop(stamp, "before_first_tacho")
            return _DROPPED
        k, frac = self._offset(stamp, pulse)
        if frac > 0.25:
            self._drop(stamp, "off_grid")
            return _DROPPED
        if k >= self.N and self.wait_for_tacho and not overdue:
            return None  # this revolution's tacho pulse has not arrived yet
        if k >= 2 * self.N:  # a whole revolution without its pulse: a pulse was lost
            self.reject("tacho_extrapolated")
        if missing:  # released without some stream (late or silent): its channels NaN
            self.reject("incomplete_sample")
        total = pulse.revolution + k // self.N
        rs = ReadySample(stamp_ns=stamp, flight_index=pulse.sample_index + k,
                         run=pulse.run + total // self.R, revolution=total % self.R,
                         phase=k % self.N, z=z, missing_streams=missing, arrival=arrival)
        self._mark_released(stamp)
        self._released_arrival = arrival
        if not self._rate_marks or stamp - self._rate_marks[-1][0] >= self.N * pulse.dt_ns:
            self._rate_marks.append((stamp, arrival))  # about one mark a revolution
        self._anchor = (stamp, rs.flight_index)
        return rs

    # ------------------------------------------------------------------ one whole sample
    def add_sample(self, messages, now: float):
        """Every stream's message of one sample at once (the MMAE node's wake-up on a sample's
        last stream: docs/mmae.md "The MMAE node's cost"): ``messages`` = [(stream, stamp, idx,
        values)] in stream order. Returns the samples that can be processed now, exactly what
        ``add`` of each message followed by ``poll(now)`` returns (the same counts, the same
        state after; tests/ros/test_align.py checks both), or None, having changed nothing,
        when the sample is not the common case: the caller then adds the messages one by one.

        The common case is ``_block_ok``'s for one sample: every stream once, in order, with
        one stamp; nothing pending, held, jumped or silent; a tacho pulse; the stamp past the
        last released and each stream's newest by at most 1.5 samples (no jump to hold, inside
        every plausibility window). Its messages then need none of ``add``'s checks: one z,
        one release (``_ready``), a few dict updates; ~1/4 of the per-message path's CPU."""
        streams = self.streams
        if self.pending or self._held or self.silent or not self.pulses \
                or not self._sample_path or len(messages) != len(streams):
            return None
        stamp = messages[0][1]
        if self.last_released is not None and stamp <= self.last_released:
            return None
        step = 1.5 * self.pulses[-1].dt_ns
        last_stamp = self.last_stamp
        for (stream, st, _, _), s in zip(messages, streams):
            if stream != s or st != stamp or self._jumps.get(s):
                return None
            prev = last_stamp[s]
            if prev < 0 or not 0 < stamp - prev <= step:
                return None
        z = np.full(self.m, np.nan)
        last_seen, prev_seen, received = self.last_seen, self._prev_seen, self.received
        for stream, _, idx, values in messages:   # what add / _admit do to an "ok" message
            received[stream] += 1
            prev_seen[stream] = last_seen[stream]
            last_seen[stream] = now
            last_stamp[stream] = stamp
            z[idx] = values
        if not math.isfinite(z.sum()):   # a non-finite value, or channels no stream carries:
            z[:] = np.nan                # _admit's count, message by message
            for _, _, idx, values in messages:
                v = np.asarray(values, dtype=float)
                if not math.isfinite(v.sum()) and (bad := ~np.isfinite(v)).any():
                    self.reject("nonfinite_value", int(bad.sum()))
                    v = np.where(bad, np.nan, v)
                z[idx] = v
        self.completed = True
        rs = self._ready(stamp, z, (), now, False)   # poll's release of the complete sample
        if rs is None:   # it waits (for a tacho pulse): pending and complete, as add leaves it
            e = self.pending[stamp] = _Pending(self.m, now)
            e.z, e.checked = z, True
            e.have.update(streams)
            self._order.append(stamp)
            return []
        return [] if rs is _DROPPED else [rs]

    # ------------------------------------------------------------------ batched intake
    def add_block(self, blocks, now: float) -> list:
        """Every stream's queued messages at once (the MMAE node's batched intake,
        intake_period_s): ``blocks`` = [(stream, stamps (k,) int64, idx, values (k, c),
        arrival (k,) node-clock s)] in stream order. Returns the samples that can be
        processed now, in stamp order: what ``add`` of every message followed by
        ``poll(now)`` releases, with the same counts (tests/ros/test_align.py checks both on
        clean and faulty flights).

        Three parts: the messages of samples already pending (a sample the last intake split)
        go message by message and are released; then, when nothing is left pending, the run of
        stamps every stream delivered is one block (``_block_ok``: a few numpy operations and
        one release per sample); the trailing messages of a sample not every stream has
        delivered yet (the intake caught the truth mid-sample) go message by message. Anything
        unusual (a gap, a duplicate, a jump, a silent stream) makes the block go message by
        message too."""
        out = []
        if self.pending:  # the head: what completes the samples the last intake split
            hi = self._order[-1]
            head = [(b, b[1] <= hi) for b in blocks]
            self._add_each([(s, st[h], i, v[h], a[h]) for (s, st, i, v, a), h in head])
            out = self.poll(now)
            blocks = [(s, st[~h], i, v[~h], a[~h]) for (s, st, i, v, a), h in head]
            if self.pending:
                self._add_each(blocks)
                return out + self.poll(now)
        n = min((len(b[1]) for b in blocks), default=0)
        tail = [(s, st[n:], i, v[n:], a[n:]) for s, st, i, v, a in blocks]
        blocks = [(s, st[:n], i, v[:n], a[:n]) for s, st, i, v, a in blocks]
        stamps = self._block_ok(blocks)
        if stamps is None:
            self._add_each(blocks + tail)
            return out + self.poll(now)
        z = np.full((n, self.m), np.nan)
        for stream, _, idx, values, arrival in blocks:
            self.received[stream] += n
            self.last_seen[stream] = float(arrival[-1])
            self.last_stamp[stream] = int(stamps[-1])
            z[:, idx] = values
        bad = ~np.isfinite(z)
        if bad.any():  # what _admit does per message: counted, stays NaN (= missing channel)
            self.reject("nonfinite_value", int(bad.sum()))
            z[bad] = np.nan
        # as ``add`` leaves them: a sample's first message is stream 0's, its last (the one
        # that completed it: the latency's reference) the last stream's
        first, last = blocks[0][4].tolist(), blocks[-1][4].tolist()
        stamp_list = stamps.tolist()
        for j, stamp in enumerate(stamp_list):
            rs = self._ready(stamp, z[j], (), last[j], False)
            if rs is None:  # waits: it and the rest are pending, complete, as add leaves them
                for i in range(j, n):
                    e = self.pending[stamp_list[i]] = _Pending(self.m, first[i])
                    e.last, e.checked = last[i], True
                    e.z[:] = z[i]
                    e.have.update(self.streams)
                    self._order.append(stamp_list[i])
                break
            if rs is not _DROPPED:
                out.append(rs)
        if any(len(b[1]) for b in tail):
            self._add_each(tail)
            return out + self.poll(now)
        self.completed = bool(out or self.pending)
        return out + self.poll(now) if self.pending else out

    def _add_each(self, blocks) -> None:
        for stream, stamps, idx, values, arrival in blocks:
            for j, stamp in enumerate(stamps.tolist()):
                self.add(stream, stamp, idx, values[j], float(arrival[j]))

    def _block_ok(self, blocks):
        """The block's stamps if ``add_block`` may take its common path, else None: every
        stream present once, in order, with the same strictly increasing stamps; nothing
        pending, held or silent; a tacho pulse; the first stamp past every stream's newest and
        the last released, each step within the plausible window of ``_stream_check``."""
        if self.pending or self._held or self.silent or not self.pulses \
                or len(blocks) != len(self.streams):
            return None
        stamps = blocks[0][1]
        if not 0 < len(stamps) <= self.max_pending or any(b[0] != s for b, s in zip(blocks, self.streams)) \
                or any(not np.array_equal(b[1], stamps) for b in blocks[1:]):
            return None
        first = int(stamps[0])
        if self.last_released is not None and first <= self.last_released:
            return None
        # the smallest window _stream_check can allow (no node-clock allowance): inside it,
        # every message of the block is "ok" there too
        # and a step of more than a sample (a gap, a stamp ahead) is what _admit holds as a
        # jump until confirmed: message by message too
        step = 1.5 * self.pulses[-1].dt_ns
        if len(stamps) > 1:
            steps = np.diff(stamps)
            if steps.min() <= 0 or steps.max() > step:
                return None
        for s in self.streams:
            prev = self.last_stamp[s]
            if prev < 0 or not 0 < first - prev <= step:
                return None  # a stream's first message, or a jump: checked message by message
        return stamps

    def _mark_released(self, stamp):
        self.last_released = stamp
        if len(self._recent) == self._recent.maxlen:
            self._recent_set.discard(self._recent[0])
        self._recent.append(stamp)
        self._recent_set.add(stamp)

    def _drop(self, stamp, reason):
        self.reject(reason)
        self._mark_released(stamp)


@dataclasses.dataclass
class SampleOutput:
    stamp_ns: int
    run: int
    revolution: int
    sample: int  # within the run
    phase: int
    prob: np.ndarray  # (J,)
    log_lik: np.ndarray  # (J,)
    norm_residual: np.ndarray  # (J,) sqrt(r^T A^-1 r / S)
    channels_used: int
    rejected: bool
    reason: str
    input_missing: bool = False  # E16: the rotor speed was unknown (rejected "input_missing")


@dataclasses.dataclass
class DecisionOutput:
    stamp_ns: int
    run: int
    revolution: int
    fitness: np.ndarray  # (J,)
    identified: int
    detected: bool
    final: bool
    samples_used: int
    samples_rejected: int
    # no baseline for the run's flight regime (core/regimes.py NO_BASELINE): not decided,
    # identified = -1, detected False, fitness NaN
    flagged: bool = False
    # the final decision's run evidence (E19): L_j summed over the run's accepted samples
    # (NaN for a flagged run), and the run's samples used / rejected; None before the last rev
    log_lik_sum: np.ndarray | None = None
    run_samples_used: int = 0
    run_samples_rejected: int = 0
    # the flag of a flagged decision ('' = NO_BASELINE) and why: a final decision E37 could
    # not make (core/innovation_average.NO_INNOVATION_AVERAGE: the run's average misses a
    # phase for a missing channel)
    flag: str = ""
    flag_reason: str = ""


class KnownInputs:
    """E16's known inputs u_k = [dOmega_k, Omega'_k] of the live samples (docs/method.md 2.1):
    core/tacho.py's ``TachoSpeed`` fed with the tacho pulses and the sample stamps in stamp
    order, whatever order they arrived in. A pulse goes in before the first sample at or after
    its stamp (the batch's "latest pulse at or before t", ``tacho_inputs``); a run's samples
    are the sample clock, every one of them in order (also the predict-only ones that fill a
    gap). So a flight's u is ``tacho_inputs`` of its pulses and sample stamps, sample for
    sample, whenever each sample's own revolution pulse is in before the sample is processed
    (the MMAE node waits for it: wait_for_tacho).

    u is missing (NaN: the node rejects the sample "input_missing", the bank predicts only)
    before two pulses (the first revolution of a flight) and for a sample a whole revolution or
    more past the latest pulse (``flight_index - pulse.sample_index >= N``: its own revolution's
    pulse is lost, the speed would be extrapolated beyond the revolution it was measured
    over)."""

    def __init__(self, speed, samples_per_rev: int):
        self.speed, self.N = speed, int(samples_per_rev)
        self._queue: collections.deque = collections.deque()  # (stamp, sample_index) not fed
        self._last_stamp: int | None = None  # newest pulse stamp taken
        self._last_index: int | None = None  # sample index of the latest pulse fed
        self.missing = 0  # samples whose inputs were missing
        self.last_missing = False  # the latest sample's
        # the latest pulses taken, for the warm start's history (E30, WarmStart): the
        # history's pulses plus room for pulses taken ahead of the run's start
        from hums_mmae.core.warm_start import FLIGHT_HISTORY_PULSES
        self.recent: collections.deque = collections.deque(maxlen=FLIGHT_HISTORY_PULSES + 1024)

    def add_pulse(self, stamp_ns: int, sample_index: int) -> bool:
        """A pulse the aligner accepted; False (ignored) if not after the newest one."""
        stamp_ns = int(stamp_ns)
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            return False
        self._last_stamp = stamp_ns
        self._queue.append((stamp_ns, int(sample_index)))
        self.recent.append(stamp_ns)
        return True

    def start_run(self) -> None:
        self.speed.start_run()

    def at(self, stamp_ns: int, flight_index: int) -> np.ndarray:
        """u (2,) of the run's next sample (NaN: missing, see the class docstring)."""
        queue, speed = self._queue, self.speed
        while queue and queue[0][0] <= stamp_ns:
            stamp, self._last_index = queue.popleft()
            speed.add_pulse(stamp)
        speed.add_sample(stamp_ns)
        lost = self._last_index is None or flight_index - self._last_index >= self.N
        u = np.full(2, np.nan) if lost else speed.inputs_at(stamp_ns)
        self.last_missing = lost or not np.isfinite(u).all()
        self.missing += self.last_missing
        return u


def add_history_pulse(aligner: SampleAligner, inputs, pulse) -> bool:
    """A tacho pulse from before the flight's first run (pulse.before_flight: the truth's
    pre-roll, docs/ros.md): the tacho's history, for the rotor speed (E16) from the flight's
    first sample and the warm start's history (E30), so it goes to ``inputs`` (a KnownInputs,
    None without known inputs: only counted) at sample index -revolution_count N, never to the
    aligner (the phase starts with the flight's own pulses). Once the flight's pulses have
    begun, or not after the previous history pulse, it is "tacho_out_of_order". The node and
    the offline stream (tools/offline.py) both take it here."""
    if aligner.pulses or (inputs is not None and not inputs.add_pulse(
            pulse.stamp_ns, -int(pulse.revolution_count) * aligner.N)):
        aligner.reject("tacho_out_of_order")
        return False
    aligner.received["tacho_history"] += 1
    return True


class WarmStart:
    """E30 for the live runs (docs/method.md 2.1, core/warm_start.py): at each run's start its
    filters' x0, each model's forced response to the known inputs of the ``revs`` revolutions
    before the run, from the tacho pulses the flight's KnownInputs took. The flight's history
    is what it is: the first run has none (x0 of the models, the paper's start; ``cold_runs``
    counts such runs), a run with fewer than ``revs`` revolutions before it gets the response
    from rest at the flight's first pulse (``short_runs``); offline the same x0 is
    BankSetup.history_from_stamps on the flight's pulses."""

    def __init__(self, inputs: KnownInputs, revs: int, samples_per_rev: int,
                 design_speed: float, regime_time_constant_s, speed_source: str):
        import scipy.interpolate  # noqa: F401  (the history's spline: imported at the build,
                                  # not at the first warm-started run, ~0.5 s)

        self.inputs, self.revs, self.N = inputs, int(revs), int(samples_per_rev)
        self._speed = (design_speed, regime_time_constant_s, speed_source)
        self._maps: dict = {}      # id(models) -> core/warm_start.revolution_maps, per bank
        self.last_revs = None      # revolutions of history of the latest run started
        self.last_reason = ""      # why it had fewer than revs
        self.runs = self.cold_runs = self.short_runs = 0

    def start(self, run_start_ns: int, models) -> np.ndarray | None:
        """(J, n_max) the run's x0 (None: the models' own, no history)."""
        from hums_mmae.core.errors import ParameterError
        from hums_mmae.core.warm_start import flight_history_inputs, input_response, revolution_maps

        self.runs += 1
        try:
            u, have = flight_history_inputs(np.fromiter(self.inputs.recent, np.int64),
                                            run_start_ns, self.revs, self.N, *self._speed)
        except ParameterError as e:   # the run's first pulse lost: nothing to start from
            u, have, self.last_reason = None, 0, str(e)
        else:
            self.last_reason = "" if have == self.revs else (
                "no tacho history before the flight's first run: x0 of the models"
                if have == 0 else f"{have} of {self.revs} revolutions of tacho history "
                "(the flight's start): the response from rest there")
        self.last_revs = have
        if have == 0:
            self.cold_runs += 1
            return None
        self.short_runs += have < self.revs
        key = id(models)
        if key not in self._maps:   # the bank's models live as long as the node: id is stable
            self._maps[key] = (models, revolution_maps(models))
        return input_response(models, u[None], self._maps[key][1])[0]


class OnlineMMAE:
    """Bank + per-revolution decisions for a live stream of complete samples; with
    ``inputs`` (a KnownInputs) the bank's known inputs of every sample (E16).

    With ``select`` (run -> the bank of the run's flight regime, or None: no baseline for it),
    called at the start of every run, each run is filtered by its regime's bank (banks of the
    same hypotheses and channels, built beforehand); a run without one is not filtered: its
    samples come out rejected ``no_baseline_for_regime`` (no probabilities) and its revolutions
    as flagged decisions (identified -1, not detected), never decided against another
    condition's baseline (docs/method.md 4.1, core/regime_decisions.py offline)."""

    def __init__(self, bank, samples_per_rev: int, revs_per_run: int, baseline: int = 0,
                 inputs: KnownInputs | None = None, select=None, keep_run_data: bool = False,
                 warm_start: WarmStart | None = None, evidence=None):
        from hums_mmae.core.bank import REJECT_REASONS
        from hums_mmae.core.decisions import RevolutionDecider

        self.bank, self.N, self.R, self.baseline = bank, int(samples_per_rev), int(revs_per_run), baseline
        if bank.n_phases != self.N:
            raise ValueError(f"bank has {bank.n_phases} phases, the tacho says N={self.N}")
        self._decider_cls = RevolutionDecider
        self._reasons = REJECT_REASONS
        self.names = tuple(bank.names)
        self.m = len(bank.channels)
        self._complete = getattr(bank, "_single_missing", None)  # see _step
        self.inputs = inputs
        bank_inputs = tuple(getattr(bank, "inputs", ()))
        if (inputs is None) != (not bank_inputs):
            raise ValueError(f"bank inputs {bank_inputs} need a KnownInputs" if bank_inputs
                             else "this bank takes no known inputs")
        self._all_missing = np.full(self.m, np.nan)
        self.run = None
        self.expected = None
        self.decider = None
        self.rev_used = 0
        self.rev_rejected = 0
        self.counts = collections.Counter()
        self.runs_started = 0
        self.select = select
        self.flagged_run = False   # the current run has no baseline (select gave None)
        self.flagged_runs = 0
        self.flagged_samples = 0
        self._nan_j = np.full(len(self.names), np.nan)
        self._nan_j.setflags(write=False)
        # keep_run_data: every step's z (as the bank got it: NaN where missing or its inputs
        # lost) and u of the current run, for what runs on a run after its final decision (the
        # severity sub-bank, E21)
        self.keep_run_data = bool(keep_run_data)
        self._run_z: list = []
        self._run_u: list = []
        self.first_stamp_ns = None
        # E30: each run's x0 from the tacho history before it (WarmStart); E31: the final
        # decision by the run's evidence (core/decisions.EvidenceDecision), E37 by its
        # innovation average (core/innovation_decision.InnovationTSADecision; a regime's bank
        # brings its own: the node's select sets it), else E11 on the last revolution
        self.warm_start = warm_start
        self.evidence = evidence
        # E37 (decision 'innovation_tsa'): the run's E36 average of the baseline filter's
        # whitened innovations, a running sum per phase and channel (core/innovation_average)
        self.innovation_average = None
        self.last_average = None   # the latest run's AverageDecision (E37)
        self.e31_fallback_runs = 0  # runs whose average missed a phase: E31 decided them
        self.undecided_runs = 0     # runs it missed one for a missing channel: not decided
        if evidence is not None:
            from hums_mmae.core.innovation_decision import InnovationTSADecision
            if isinstance(evidence, InnovationTSADecision):
                from hums_mmae.core.innovation_average import RunInnovationAverage
                self.innovation_average = RunInnovationAverage(self.N, self.m)

    def use_bank(self, bank) -> None:
        """Filter with another bank of the same hypotheses, channels and inputs (a regime's)."""
        if tuple(bank.names) != self.names or len(bank.channels) != self.m \
                or bank.n_phases != self.N:
            raise ValueError("a regime's bank must have the same hypotheses, channels, phases")
        self.bank = bank
        self._complete = getattr(bank, "_single_missing", None)

    def process(self, rs: ReadySample, dt_ns: float) -> tuple[list, list]:
        """-> ([SampleOutput ...], [DecisionOutput ...]) for one released sample (plus any
        predict-only samples that fill a gap before it)."""
        samples, decisions = [], []
        if rs.revolution == 0 and rs.phase == 0:
            if self.select is not None:
                bank = self.select(rs.run)
                self.flagged_run = bank is None
                if bank is None:
                    self.flagged_runs += 1
                elif bank is not self.bank:
                    self.use_bank(bank)
            x0 = None
            if self.warm_start is not None and not self.flagged_run:
                x0 = self.warm_start.start(rs.stamp_ns, self.bank.models)
            if x0 is None:
                self.bank.reset(1, 0)
            else:
                self.bank.reset(1, 0, x0[None])
            self.decider = self._decider_cls(self.N, self.baseline, self.R)
            self.run, self.expected = rs.run, rs.flight_index
            self.rev_used = self.rev_rejected = 0
            self.run_ll = np.zeros(len(self.names))   # E19: the run's summed ln f_j
            self.run_used = self.run_rejected = 0
            self.runs_started += 1
            self._run_z, self._run_u = [], []
            if self.first_stamp_ns is None:   # the flight's first run's start
                self.first_stamp_ns = rs.stamp_ns
            self.rev_ll = np.zeros(len(self.names))   # the revolution's summed ln f_j (E28)
            self.rev_stamp_ns = rs.stamp_ns
            self.run_revolutions = []   # per decided revolution (first stamp, ln f_j sums, used)
            if self.innovation_average is not None:
                self.innovation_average.reset()
            if self.inputs is not None:
                self.inputs.start_run()
        elif self.run is None or rs.run != self.run or rs.flight_index < self.expected:
            self.counts["outside_run"] += 1
            return samples, decisions
        run_start = rs.flight_index - (rs.revolution * self.N + rs.phase)
        while self.expected < rs.flight_index:  # gap: predict-only steps keep the phase
            gap_idx = self.expected
            k = gap_idx - run_start
            stamp = rs.stamp_ns - int(round((rs.flight_index - gap_idx) * dt_ns))
            self.counts["missing_sample"] += 1
            self._step(np.full(self.m, np.nan), stamp, rs.run, k, samples, decisions,
                       "missing_sample", gap_idx)
        self._step(rs.z, rs.stamp_ns, rs.run, rs.revolution * self.N + rs.phase, samples,
                   decisions, "", rs.flight_index)
        return samples, decisions

    def _step(self, z, stamp, run, k, samples, decisions, forced_reason, flight_index):
        phase, rev = k % self.N, k // self.N
        if self.flagged_run:
            self._flagged_step(stamp, run, k, phase, rev, samples, decisions, flight_index)
            return
        u, lost = None, False
        if self.inputs is not None:  # E16: b u and d u in every filter; u unknown: predict only
            u = self.inputs.at(stamp, flight_index)
            lost = self.inputs.last_missing
            if lost:
                z = self._all_missing
                forced_reason = forced_reason or "input_missing"
            u = u[None, :]
        res = self.bank.step(z[None, :], phase) if u is None else \
            self.bank.step(z[None, :], phase, u=u)
        if self.keep_run_data:
            self._run_z.append(np.array(z, dtype=float))  # rs.z may be a reused buffer
            if u is not None:
                self._run_u.append(u[0])
        if res.missing is self._complete:  # the bank's shared "nothing missing, accepted"
            code, used = 0, self.m
        else:
            code = int(res.rejected[0])
            used = self.m - int(np.count_nonzero(res.missing[0]))
        reason = forced_reason or (self._reasons.get(code, f"code_{code}") if code else "")
        if not reason and used == 0:
            reason = "no_channels"
        rejected = bool(reason)
        if res.residual_norm_sq is not None:  # the live step's own |w|^2 (E8)
            nres = np.sqrt(res.residual_norm_sq[0] / max(used, 1))
        else:
            w = res.norm_residual[0]  # (J, m) whitened residual, 0 on missing channels
            nres = np.sqrt((w * w).sum(axis=-1) / max(used, 1))
        # the bank's result arrays are new every step (never written again): no copies
        samples.append(SampleOutput(stamp, run, rev, k, phase, res.prob[0],
                                    res.log_lik[0] if used else np.full(len(self.names), np.nan),
                                    nres, used, rejected, reason, lost))
        if rejected:
            self.rev_rejected += 1
            self.run_rejected += 1
            self.counts[reason] += 1
        else:
            self.rev_used += 1
            self.run_used += 1
            self.run_ll += res.log_lik[0]   # E19: accepted samples only, as run_evidence offline
            self.rev_ll += res.log_lik[0]   # E28's revolution sums, the same samples
            if self.innovation_average is not None:
                if used == self.m:   # E36: the baseline filter's whitened innovation
                    self.innovation_average.add(phase, res.norm_residual[0, 0])
                else:                # whitened over the channels present: another statistic
                    self.innovation_average.skip()
        self.expected = (self.expected or 0) + 1
        if phase == 0:
            self.rev_stamp_ns = stamp
        d = self.decider.push(res.prob[0], phase)
        if d is not None:
            final = rev == self.R - 1
            self.run_revolutions.append((self.rev_stamp_ns, self.rev_ll, self.rev_used))
            self.rev_ll = np.zeros(len(self.names))
            identified, flag, why = int(d.identified), "", ""
            if final and self.innovation_average is not None:   # E37 on the run's average
                a = self.last_average = self.innovation_average.decide(self.evidence, self.run_ll)
                identified = a.identified
                self.e31_fallback_runs += not a.complete and not a.flagged
                self.undecided_runs += a.flagged
                if a.flagged:
                    from hums_mmae.core.innovation_average import NO_INNOVATION_AVERAGE
                    flag, why = NO_INNOVATION_AVERAGE, a.reason
            elif final and self.evidence is not None:   # E31 on the run's evidence (E19)
                identified = int(self.evidence.decide_sums(self.run_ll[None])[0])
            decisions.append(DecisionOutput(stamp, run, rev, np.asarray(d.fitness, float).copy(),
                                            identified, identified not in (self.baseline, -1),
                                            final, self.rev_used, self.rev_rejected, bool(flag),
                                            self.run_ll.copy() if final else None,
                                            self.run_used, self.run_rejected, flag, why))
            self.rev_used = self.rev_rejected = 0

    def run_data(self):
        """(z (K, m), u (K, n_u) or None) of the current run's steps so far (keep_run_data)."""
        if not self._run_z:
            return np.empty((0, self.m)), None
        z = np.array(self._run_z, dtype=float)
        return z, (np.array(self._run_u, dtype=float) if self._run_u else None)

    def _flagged_step(self, stamp, run, k, phase, rev, samples, decisions, flight_index):
        """A sample of a run with no baseline: no filter step, a flagged decision per revolution."""
        from hums_mmae.core.regimes import NO_BASELINE

        if self.inputs is not None:  # its causal speed estimate still follows the flight
            self.inputs.at(stamp, flight_index)
        samples.append(SampleOutput(stamp, run, rev, k, phase, self._nan_j, self._nan_j,
                                    self._nan_j, 0, True, NO_BASELINE))
        self.flagged_samples += 1
        self.rev_rejected += 1
        self.expected = (self.expected or 0) + 1
        if phase == self.N - 1:
            final = rev == self.R - 1
            decisions.append(DecisionOutput(stamp, run, rev, self._nan_j.copy(), -1, False,
                                            final, 0, self.rev_rejected, True,
                                            self._nan_j.copy() if final else None,
                                            0, (rev + 1) * self.N))
            self.rev_used = self.rev_rejected = 0
