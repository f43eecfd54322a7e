"""Live input handling without ROS: alignment by stamp and tacho, bad input, gaps, run resets."""

import numpy as np
import pytest

from hums_mmae.nodes.align import OnlineMMAE, SampleAligner
from hums_sensors.messages import TachoPulse

N, R = 4, 2
DT = 1_000_000.0  # ns per sample (fake rotor)


def pulse(i, run=None, rev=None):
    rev_total = i // N
    return TachoPulse(stamp_ns=int(i * DT), run=rev_total // R if run is None else run,
                      revolution=rev_total % R if rev is None else rev,
                      revolution_count=rev_total, sample_index=i, samples_per_rev=N,
                      revs_per_run=R, rotor_speed_rad_s=2e9 * np.pi / (DT * N))


def aligner(streams=("a", "b"), timeout=0.5, wait_for_tacho=False):
    return SampleAligner(3, list(streams), N, R, sensor_timeout_s=timeout, max_pending=64,
                         wait_for_tacho=wait_for_tacho)


def feed(al, i, streams=("a", "b"), now=0.0, values=None):
    v = values if values is not None else [float(i), float(i) + 0.5, float(i) + 0.25]
    ok = True
    if "a" in streams:
        ok &= al.add("a", int(i * DT), [0, 1], v[:2], now)
    if "b" in streams:
        ok &= al.add("b", int(i * DT), [2], v[2:], now)
    return ok


def test_release_in_order_with_tacho():
    al = aligner()
    feed(al, 0)
    assert al.poll(0.0) == []  # no tacho yet: wait
    al.add_tacho(pulse(0))
    for i in range(1, 4):
        feed(al, i)
    out = al.poll(0.0)
    assert [r.phase for r in out] == [0, 1, 2, 3] and out[0].z.tolist() == [0.0, 0.5, 0.25]
    feed(al, 4)  # phase 0 of revolution 1: extrapolated from the last pulse, not held
    (r,) = al.poll(0.0)
    assert (r.run, r.revolution, r.phase, r.flight_index) == (0, 1, 0, 4)
    assert al.add_tacho(pulse(4)) and al.counts["tacho_mismatch"] == 0  # agrees
    for i in range(5, 9):
        feed(al, i)
    out = al.poll(0.0)
    assert [(r.run, r.revolution, r.phase) for r in out][-1] == (1, 0, 0)  # next run


def test_wait_for_tacho_holds_the_revolution():
    al = aligner(wait_for_tacho=True)
    al.add_tacho(pulse(0))
    for i in range(5):
        feed(al, i)
    assert len(al.poll(0.0)) == 4  # sample 4 waits for its pulse
    al.add_tacho(pulse(4))
    (r,) = al.poll(0.0)
    assert (r.revolution, r.phase) == (1, 0)
    assert len(aligner(wait_for_tacho=True).poll(0.0)) == 0


def test_tacho_mismatch_counted():
    al = aligner()
    al.add_tacho(pulse(0))
    assert al.add_tacho(pulse(4, rev=0))  # should be revolution 1
    assert al.counts["tacho_mismatch"] == 1


def test_incomplete_sample_waits_then_times_out():
    al = aligner()
    al.add_tacho(pulse(0))
    feed(al, 0, streams=("a",), now=0.0)
    assert al.poll(0.1) == []
    (r,) = al.poll(0.6)
    assert np.isnan(r.z[2]) and r.missing_streams == ("b",)
    assert al.counts["incomplete_sample"] == 1


def test_silent_stream_does_not_stall():
    al = aligner()
    al.add_tacho(pulse(0))
    feed(al, 0, now=0.0)
    al.poll(0.0)
    for i in range(1, 4):  # b stops
        feed(al, i, streams=("a",), now=1.0 + i * 0.001)
    out = al.poll(1.01)
    assert "b" in al.silent and [r.phase for r in out] == [1, 2, 3]
    assert all(np.isnan(r.z[2]) for r in out)
    feed(al, 4, now=1.02)  # b speaks again
    assert "b" not in al.silent


def test_out_of_order_duplicate_nonfinite_offgrid():
    al = aligner()
    al.add_tacho(pulse(0))
    feed(al, 0)
    feed(al, 1)
    al.poll(0.0)
    assert not al.add("a", int(1 * DT), [0, 1], [1.0, 1.0], 0.0)  # already released
    assert al.counts["duplicate_stamp"] == 1
    assert not al.add("a", int(0.5 * DT), [0, 1], [1.0, 1.0], 0.0)  # older, never seen
    assert al.counts["out_of_order"] == 1
    assert al.add("a", int(2 * DT), [0, 1], [np.inf, 2.0], 0.0)
    assert not al.add("a", int(2 * DT), [0, 1], [2.0, 2.0], 0.0)  # same stream twice
    assert al.counts["duplicate_stamp"] == 2 and al.counts["nonfinite_value"] == 1
    al.add("b", int(2 * DT), [2], [2.0], 0.0)
    (r,) = al.poll(0.0)
    assert np.isnan(r.z[0]) and r.z[1] == 2.0
    al.add("a", int(2.5 * DT), [0, 1], [1.0, 1.0], 0.0)
    al.add("b", int(2.5 * DT), [2], [1.0], 0.0)
    assert al.poll(0.0) == [] and al.counts["off_grid"] == 1


def test_tacho_checks_and_extrapolation():
    al = aligner()
    assert al.add_tacho(pulse(0))
    assert not al.add_tacho(pulse(0))  # duplicate
    bad = pulse(4)
    assert not al.add_tacho(TachoPulse(**{**bad.__dict__, "samples_per_rev": 8}))
    assert al.counts["tacho_out_of_order"] == 1 and al.counts["tacho_inconsistent"] == 1
    for i in range(0, 10):  # pulses of revolutions 1 and 2 lost
        feed(al, i, now=0.0)
    out = al.poll(0.0)
    assert [(r.revolution, r.phase) for r in out][4] == (1, 0)
    assert [(r.run, r.revolution) for r in out][8] == (1, 0)  # extrapolated into the next run
    assert al.counts["tacho_extrapolated"] == 2  # samples 8 and 9: two revolutions past


def test_before_first_tacho_dropped():
    al = aligner()
    feed(al, 0)
    al.add_tacho(pulse(1))
    feed(al, 1)
    out = al.poll(0.0)
    assert [r.flight_index for r in out] == [1] and al.counts["before_first_tacho"] == 1


class FakeBank:
    """Records what the bank is fed; probabilities follow a fixed sequence."""

    def __init__(self, m=3, j=2):
        self.names, self.channels, self.n_phases = ("baseline", "fault"), tuple("xyz")[:m], N
        self.fed, self.resets, self.j = [], 0, j

    def reset(self, n_runs, phase=0):
        self.resets += 1
        self.phase = phase

    def step(self, z, phase):
        from types import SimpleNamespace

        assert phase == self.phase, (phase, self.phase)
        self.phase = (phase + 1) % N
        self.fed.append((phase, z.copy()))
        missing = ~np.isfinite(z)
        p = np.array([[0.3, 0.7]])
        return SimpleNamespace(prob=p, log_lik=np.zeros((1, 2)), rejected=np.zeros(1, np.uint8),
                               missing=missing, norm_residual=np.ones((1, 2, 3)),
                               residual_norm_sq=None)


def rs(i, z=None):
    from hums_mmae.nodes.align import ReadySample

    k = i % (N * R)
    return ReadySample(int(i * DT), i, i // (N * R), k // N, k % N,
                       np.zeros(3) if z is None else z, (), 0.0)


def test_online_mmae_runs_gaps_and_decisions():
    bank = FakeBank()
    o = OnlineMMAE(bank, N, R)
    s, d = o.process(rs(3), DT)  # joined mid-run: skipped
    assert s == [] and o.counts["outside_run"] == 1
    outs, decs = [], []
    for i in [8, 9, 12, 13, 14, 15]:  # run 1; samples 10, 11 lost entirely
        a, b = o.process(rs(i), DT)
        outs += a
        decs += b
    assert bank.resets == 1 and [so.sample for so in outs] == [0, 1, 2, 3, 4, 5, 6, 7]
    assert [so.reason for so in outs][2:4] == ["missing_sample"] * 2
    assert np.isnan(bank.fed[2][1]).all()
    assert [(x.revolution, x.final) for x in decs] == [(0, False), (1, True)]
    assert decs[0].samples_rejected == 2 and decs[1].samples_used == 4
    assert decs[1].identified == 1 and decs[1].detected


def test_online_mmae_phase_mismatch_rejected():
    with pytest.raises(ValueError):
        OnlineMMAE(FakeBank(), N + 1, R)


def test_stream_behind_is_waited_for_skipped_one_is_not():
    al = aligner(timeout=0.5)
    al.add_tacho(pulse(0))
    feed(al, 0, now=0.0)
    al.poll(0.0)
    for i in (1, 2, 3):
        feed(al, i, streams=("a",), now=0.0)
    al.add("b", int(1 * DT), [2], [1.25], 0.55)  # b is working through its backlog
    out = al.poll(0.6)
    assert [r.flight_index for r in out] == [1]  # 2 and 3: b is behind, not lost: wait
    al.add("b", int(3 * DT), [2], [3.25], 0.65)  # b moves past sample 2: it skipped it
    out = al.poll(0.65)
    # 3 is a jump of b's timeline (issue 28.5a): held until b's next message confirms it
    assert [r.flight_index for r in out] == [2] and np.isnan(out[0].z[2])
    assert al.counts["incomplete_sample"] == 1
    feed(al, 4, streams=("a",), now=1.0)
    al.add("b", int(3 * DT), [2], [3.25], 1.0)  # keeps b alive (a duplicate), still behind
    assert al.poll(1.4) == []
    al.add("b", int(4 * DT), [2], [4.25], 1.45)  # b goes on from 3: the jump was real
    out = al.poll(1.45)
    assert [r.flight_index for r in out] == [3, 4] and out[0].z[2] == 3.25
    assert al.counts["incomplete_sample"] == 1 and al.counts["implausible_stamp"] == 0


def test_a_backlog_beyond_max_pending_is_waited_for_while_its_stream_is_behind():
    """A node that was frozen: the taken stream's whole backlog is in at once, the executed
    stream's comes a message at a time. Its samples beyond max_pending wait for it (it is
    behind, not lost) instead of going out incomplete, and its late messages are no
    out_of_order / duplicates (a 6 s freeze at 1x: 7073 of 12800 samples incomplete before)."""
    al = aligner(timeout=0.5)  # max_pending 64
    al.add_tacho(pulse(0))
    n = 200
    for i in range(n):
        feed(al, i, streams=("a",), now=1.0)
    out = []
    for i in range(n):
        al.add_tacho(pulse(i)) if i % N == 0 and i else None
        al.add("b", int(i * DT), [2], [i + 0.25], 1.6 + i * 1e-3)  # past the timeout
        out += al.poll(1.6 + i * 1e-3)
    assert [r.flight_index for r in out] == list(range(n))
    assert not any(r.missing_streams for r in out)
    assert al.counts["incomplete_sample"] == 0 and al.counts["out_of_order"] == 0


@pytest.mark.parametrize("forgiven", [True, False])
def test_a_stalled_node_does_not_count_its_own_stall_as_silence(forgiven):
    """The node was frozen 3 s: its first callback after is the poll timer, which takes the
    taken stream (a) while the executed stream's (b) messages still wait in the executor.
    With forgive_stall (the node's _awake) b is not silent and every sample goes out complete;
    without it b looks silent for 3 s and the backlog goes out without it."""
    al = aligner(timeout=0.5)
    al.add_tacho(pulse(0))
    feed(al, 0, now=0.0)
    assert len(al.poll(0.0)) == 1
    if forgiven:
        al.forgive_stall(3.0)
    for i in range(1, 40):
        feed(al, i, streams=("a",), now=3.0)
    out = al.poll(3.0)
    for i in range(1, 40):
        al.add_tacho(pulse(i), 3.0) if i % N == 0 else None
        al.add("b", int(i * DT), [2], [i + 0.25], 3.0 + i * 1e-4)
        out += al.poll(3.0 + i * 1e-4)
    incomplete = sum(bool(r.missing_streams) for r in out)
    if forgiven:
        assert [r.flight_index for r in out] == list(range(1, 40)) and incomplete == 0
        assert not al.counts
    else:  # what the node did before: the test bites
        assert incomplete > 0 and al.counts["incomplete_sample"] == incomplete


def test_completed_flag_says_when_a_poll_can_release():
    """add() sets ``completed`` only for the message that completes its sample (the MMAE node
    polls only then; its timer handles timeouts); a silent stream no longer counts."""
    al = SampleAligner(3, ["a", "b"], 4, 1, sensor_timeout_s=0.5)
    assert al.add("a", 100, [0], [1.0], 0.0) and not al.completed
    assert al.add("b", 100, [1, 2], [2.0, 3.0], 0.0) and al.completed
    assert not al.add("b", 100, [1, 2], [2.0, 3.0], 0.0) and not al.completed  # duplicate
    al.silent.add("b")
    assert al.add("a", 200, [0], [1.0], 1.0) and al.completed


def _flight_with_one_bad_stamp(bad_offset_ns, tacho_bad=False):
    """Two streams, 6 runs at a fake 1x clock; one message of stream a (or one tacho pulse)
    stamped bad_offset_ns in the future, on the sample grid. -> (aligner, flight indices out)."""
    al = aligner()
    released = []
    n = 6 * N * R
    for i in range(n):
        now = i * DT / 1e9  # the node's clock keeps pace with the stamps (1x)
        if i % N == 0:
            al.add_tacho(pulse(i), now)
            if tacho_bad and i == 2 * N:
                p = pulse(i + N)
                al.add_tacho(TachoPulse(**{**p.__dict__, "stamp_ns": p.stamp_ns + bad_offset_ns,
                                           "sample_index": i + 10_000}), now)
        feed(al, i, now=now)
        if i == 3 * N + 1:
            al.add("a", int(i * DT) + bad_offset_ns, [0, 1], [1.0, 1.0], now)
        released += [r.flight_index for r in al.poll(now)]
    released += [r.flight_index for r in al.poll(n * DT / 1e9 + 10.0)]
    return al, released, n


@pytest.mark.parametrize("offset_s", [3600.0, 5.0, -3600.0])
def test_one_future_stamp_does_not_blind_the_aligner(offset_s):
    """Issue 16: one message stamped +3600 s (or +5 s) used to be released, move last_released
    forward and make every later real sample out_of_order."""
    offset = int(round(offset_s * 1e9 / DT)) * int(DT)  # on the sample grid
    al, released, n = _flight_with_one_bad_stamp(offset)
    assert released == list(range(n))  # every real sample, in order, none blinded
    assert al.counts["out_of_order"] == (1 if offset < 0 else 0)  # a past stamp: out of order
    assert al.counts["implausible_stamp"] == (1 if offset > 0 else 0)
    assert al.counts["incomplete_sample"] == 0
    assert al.last_stamp["a"] == int((n - 1) * DT)  # the bad stamp never became the newest


def test_one_future_tacho_pulse_is_implausible_and_moves_nothing():
    al, released, n = _flight_with_one_bad_stamp(int(3600e9 / DT) * int(DT), tacho_bad=True)
    assert released == list(range(n))
    assert al.counts["implausible_stamp"] == 2 and al.counts["tacho_out_of_order"] == 0
    assert al.pulses[-1].sample_index == n - N


def test_future_stamp_queued_before_the_first_pulse_is_dropped_at_release():
    al = aligner()
    feed(al, 0)
    al.add("a", int(5000 * N * DT), [0, 1], [1.0, 1.0], 0.0)  # no reference yet: queued
    al.add("b", int(5000 * N * DT), [2], [1.0], 0.0)
    al.add_tacho(pulse(0), 0.0)
    feed(al, 1)
    out = al.poll(0.0)
    assert [r.flight_index for r in out] == [0, 1] and al.counts["implausible_stamp"] == 1
    assert al.last_released == int(1 * DT)  # the dropped stamp did not move it
    feed(al, 2)
    assert [r.flight_index for r in al.poll(0.0)] == [2]


def test_plausible_window_follows_the_node_clock_when_the_tacho_is_lost():
    """The tacho stops after run 0; the streams go on for 19 runs (0.16 s of the fake clock): the
    present moves on with the released samples, and a stream that was silent for a while is
    judged by the node's clock."""
    al = aligner()
    out = []
    for i in range(20 * N * R):
        now = i * DT / 1e9
        if i == 0:
            al.add_tacho(pulse(0), now)
        feed(al, i, now=now)
        out += al.poll(now)
    assert len(out) == 20 * N * R and al.counts["implausible_stamp"] == 0
    assert al.stamp_rate() == pytest.approx(1e9, rel=1e-6)
    gap = 3 * N * R  # 3 runs of nothing from either stream (beyond the 2-run window) ...
    i = 20 * N * R + gap
    feed(al, i, now=(i * DT) / 1e9)  # ... but the node's clock moved on as much: plausible
    assert al.counts["implausible_stamp"] == 0 and len(al.poll(i * DT / 1e9)) == 1


def test_a_backlog_behind_the_tacho_is_not_implausible():
    """The soak (hums bench --soak, a loaded machine): the executed tacho callbacks lagged
    seconds behind the taken sensor streams, whose messages were then judged against a stale
    pulse and dropped as implausible. A stream is judged against its own previous message."""
    al = aligner()
    al.add_tacho(pulse(0), 0.0)
    n = 6 * N * R
    for i in range(n):  # six runs of data arrive while the pulses are still queued
        feed(al, i, now=0.0)
    assert al.counts["implausible_stamp"] == 0
    for i in range(N, n, N):
        al.add_tacho(pulse(i), 0.0)
    assert [r.flight_index for r in al.poll(0.0)] == list(range(n))
    assert al.counts["implausible_stamp"] == 0 and al.counts["tacho_mismatch"] == 0


def test_a_new_timeline_is_accepted_after_a_revolution():
    """Another flight replayed into a running node: every stream and the tacho jump an hour
    ahead together. The next message of each stream, the next pulse, confirms the jump:
    nothing of it is lost."""
    al = aligner()
    jump = int(3600e9 / DT) * N  # whole revolutions: phase 0 stays phase 0
    for i in range(2 * N * R):
        if i % N == 0:
            al.add_tacho(pulse(i), 0.0)
        feed(al, i, now=0.0)
        al.poll(0.0)
    released = []
    for i in range(jump, jump + 2 * N * R):
        if i % N == 0:
            al.add_tacho(pulse(i), 0.0)
        feed(al, i, now=0.0)
        released += [r.flight_index for r in al.poll(1.0)]
    assert al.counts["implausible_stamp"] == 0
    assert released == list(range(jump, jump + 2 * N * R)) and al.counts["out_of_order"] == 0


def test_a_gap_from_an_overflowing_queue_is_not_implausible():
    """The second soak (load 8): a DDS queue overflowed and a stream skipped seconds of
    samples at once; the messages after the gap are real and must not be dropped."""
    al = aligner(streams=("a",))
    gap = 5 * N * R  # 5 runs skipped, with no node-clock time between the two messages
    out = []
    for i in [*range(2 * N * R), *range(2 * N * R + gap, 4 * N * R + gap)]:
        if i % N == 0:
            al.add_tacho(pulse(i), 0.0)
        al.add("a", int(i * DT), [0, 1], [float(i), 0.5], 0.0)
        out += [r.flight_index for r in al.poll(0.0)]
    assert al.counts["implausible_stamp"] == 0
    assert out[-1] == 4 * N * R + gap - 1 and len(out) == 4 * N * R


def _varying_speed_flight(n_per_rev=128, revs_per_run=4, omega0=34.0, rel=0.01, hz=0.5,
                          seconds=8.0):
    """Sample stamps uniform in azimuth (2 pi / N each) while Omega(t) = Omega0 (1 + rel
    sin(2 pi hz t)): the grid a phase-locked sensor delivers when the governor oscillates."""
    d_psi = 2 * np.pi / n_per_rev
    t, stamps = 0.0, []
    while t < seconds:
        stamps.append(int(round(t * 1e9)))
        # midpoint rule on dt = d_psi / Omega(t): far below a ns per step
        half = t + 0.5 * d_psi / omega0
        t += d_psi / (omega0 * (1 + rel * np.sin(2 * np.pi * hz * half)))
    n_samples = len(stamps) // (n_per_rev * revs_per_run) * n_per_rev * revs_per_run
    return np.array(stamps[:n_samples], dtype=np.int64)


def _run_aligner(stamps, n_per_rev, revs_per_run, omega0, wait_for_tacho=False):
    al = SampleAligner(1, ["a"], n_per_rev, revs_per_run, sensor_timeout_s=0.5,
                       max_pending=64, wait_for_tacho=wait_for_tacho)
    out = []
    for i, stamp in enumerate(stamps):
        if i % n_per_rev == 0:  # the pulse carries the nominal speed (as truth_node does)
            rev = i // n_per_rev
            assert al.add_tacho(TachoPulse(
                stamp_ns=int(stamp), run=rev // revs_per_run, revolution=rev % revs_per_run,
                revolution_count=rev, sample_index=i, samples_per_rev=n_per_rev,
                revs_per_run=revs_per_run, rotor_speed_rad_s=omega0))
        assert al.add("a", int(stamp), [0], [float(i)], 0.0)
        out += al.poll(0.0)
    return al, out


@pytest.mark.parametrize("wait_for_tacho", [False, True])
def test_phase_follows_the_tacho_when_the_rotor_speed_varies(wait_for_tacho):
    n_per_rev, revs_per_run, omega0 = 128, 4, 34.0
    stamps = _varying_speed_flight(n_per_rev, revs_per_run, omega0)
    idx = np.arange(len(stamps))
    # the test bites: a nominal dt from the last pulse puts samples > dt/4 off the grid
    dt0 = 2e9 * np.pi / (omega0 * n_per_rev)
    pulse_stamps = stamps[idx - idx % n_per_rev]
    drift = (stamps - pulse_stamps) / dt0 - idx % n_per_rev
    assert np.abs(drift).max() > 0.5
    al, out = _run_aligner(stamps, n_per_rev, revs_per_run, omega0, wait_for_tacho)
    if wait_for_tacho:  # the last revolution waits for a pulse that never comes
        out += al.poll(10.0)
    assert len(out) == len(stamps)
    assert [r.flight_index for r in out] == idx.tolist()
    assert [r.phase for r in out] == (idx % n_per_rev).tolist()
    assert [r.revolution for r in out] == (idx // n_per_rev % revs_per_run).tolist()
    assert [r.run for r in out] == (idx // (n_per_rev * revs_per_run)).tolist()
    assert [r.z[0] for r in out] == idx.astype(float).tolist()
    for reason in ("off_grid", "tacho_mismatch", "tacho_extrapolated", "before_first_tacho"):
        assert al.counts[reason] == 0, reason


def test_varying_speed_still_rejects_a_stamp_between_grid_points():
    n_per_rev, revs_per_run, omega0 = 128, 4, 34.0
    stamps = _varying_speed_flight(n_per_rev, revs_per_run, omega0, seconds=2.0)
    bad = 3 * n_per_rev + 70  # mid-revolution, half a sample late
    stamps = stamps.copy()
    stamps[bad] = (stamps[bad] + stamps[bad + 1]) // 2
    al, out = _run_aligner(stamps, n_per_rev, revs_per_run, omega0)
    assert al.counts["off_grid"] == 1 and al.counts["tacho_mismatch"] == 0
    phases = {r.flight_index: r.phase for r in out}
    assert bad not in phases and phases[bad + 1] == (bad + 1) % n_per_rev


# ---------------------------------------------------------------- batched intake (add_block)
STREAMS3 = ("a", "b", "c")
IDX3 = {"a": np.array([0, 1]), "b": np.array([2]), "c": np.array([3])}


def _random_flight(rng, n_samples, faults):
    """(kind, stream, stamp, values, arrival) in publishing order: a tacho pulse each
    revolution, then streams a, b, c of each sample; ``faults`` injects NaN values, dropped,
    duplicated and swapped messages, a lost pulse and a future stamp."""
    events, t = [], 0.0
    for i in range(n_samples):
        if i % N == 0 and not (faults and rng.random() < 0.1):
            events.append(("tacho", None, pulse(i), None, t))
        for s in STREAMS3:
            t += 1e-5
            v = rng.normal(size=len(IDX3[s]))
            stamp = int(i * DT)
            if faults:
                u = rng.random()
                if u < 0.02:
                    v[0] = np.nan
                elif u < 0.04:
                    continue  # a lost message
                elif u < 0.05:
                    stamp += int(5 * R * N * DT)  # far in the future
                elif u < 0.06:
                    events.append(("msg", s, stamp, v, t))  # duplicated
            events.append(("msg", s, stamp, v, t))
        if faults and rng.random() < 0.03 and len(events) > 4:
            events[-1], events[-2] = events[-2], events[-1]  # two messages swapped
        t += 1e-3
    return events


def _feed_per_message(al, events, polls):
    out = []
    for j, (kind, s, stamp, v, t) in enumerate(events):
        if kind == "tacho":
            al.add_tacho(stamp, t)
        else:
            al.add(s, stamp, IDX3[s], v, t)
        if j in polls:
            out += al.poll(t)
    return out + al.poll(1e3)


def _feed_blocks(al, events, polls, per_message=False):
    """The node's batched intake: at each poll, every stream's messages since the last poll
    (stream by stream, in order), the tacho as it comes (its own subscription); with
    ``per_message`` the same messages in the same order through ``add``, then ``poll``."""
    out, queued = [], {s: [] for s in STREAMS3}

    def take(t):
        blocks = [(s, np.array([m[0] for m in q], dtype=np.int64), IDX3[s],
                   np.array([m[1] for m in q]).reshape(len(q), len(IDX3[s])),
                   np.array([m[2] for m in q])) for s, q in queued.items() if q]
        for q in queued.values():
            q.clear()
        if per_message:
            for s, stamps, idx, values, arrival in blocks:
                for j in range(len(stamps)):
                    al.add(s, int(stamps[j]), idx, values[j], float(arrival[j]))
            return al.poll(t)
        return al.add_block(blocks, t) if blocks else al.poll(t)

    for j, (kind, s, stamp, v, t) in enumerate(events):
        if kind == "tacho":
            out += take(t)  # the tacho callback runs between two polls: what came before it
            al.add_tacho(stamp, t)
        else:
            queued[s].append((stamp, v, t))
        if j in polls:
            out += take(t)
    return out + take(1e3)


def _same_release(a, b, arrival=True):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.stamp_ns, x.flight_index, x.run, x.revolution, x.phase, x.missing_streams) \
            == (y.stamp_ns, y.flight_index, y.run, y.revolution, y.phase, y.missing_streams)
        assert x.arrival == y.arrival or not arrival
        np.testing.assert_array_equal(x.z, y.z)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("faults", [False, True])
def test_add_block_releases_what_add_and_poll_release(seed, faults):
    """Property: the batched intake (add_block) and message-by-message add + poll release
    the same samples (stamps, phases, values, missing streams, arrival) and count the same
    rejections, on clean flights and on flights with lost, duplicated, swapped, non-finite
    and far-future messages and lost pulses, polled at random points (partial samples)."""
    rng = np.random.default_rng(seed)
    events = _random_flight(rng, 6 * N * R, faults)
    polls = set(np.flatnonzero(rng.random(len(events)) < 0.15).tolist())
    als = [SampleAligner(4, STREAMS3, N, R, sensor_timeout_s=0.5, max_pending=64)
           for _ in range(3)]
    block = _feed_blocks(als[0], events, polls)
    same_order = _feed_blocks(als[1], events, polls, per_message=True)
    live = _feed_per_message(als[2], events, polls)  # as the messages came, interleaved
    _same_release(block, same_order)
    # the order within a poll only decides which message completed a sample (its arrival)
    _same_release(block, live, arrival=not faults)
    for al in als[1:]:
        assert al.counts == als[0].counts and al.received == als[0].received
    assert len(block) > (0.8 if faults else 1.0) * 6 * N * R - 1


def test_add_block_takes_the_common_path_on_a_clean_stream():
    """On a clean flight polled mid-sample the block path is the usual one (the
    message-by-message fallback only around a partial sample); the test would pass with the
    fallback alone, so count which path ran."""
    rng = np.random.default_rng(0)
    events = _random_flight(rng, 8 * N * R, False)
    polls = set(range(12, len(events), 7))  # every 7 events: often in the middle of a sample
    al = SampleAligner(4, STREAMS3, N, R, sensor_timeout_s=0.5, max_pending=64)
    calls = {"fast": 0, "fallback": 0}
    ok = al._block_ok

    def counting(blocks):
        r = ok(blocks)
        calls["fast" if r is not None else "fallback"] += 1
        return r
    al._block_ok = counting
    out = _feed_blocks(al, events, polls)
    assert len(out) == 8 * N * R and not al.counts
    assert calls["fast"] > calls["fallback"] > 0


# ---------------------------------------------------------------- one whole sample (add_sample)
def _feed_samples(al, events, whole=True):
    """The node's wake-up on a sample's last stream (c): the messages of a and b queued since
    the previous wake-up are taken, then c's; the tacho as it comes. ``whole``: through
    ``add_sample`` when each of a and b has exactly one (its fallback, and every other case,
    message by message), else always message by message, then ``poll``; every message of a
    wake-up at its time. Returns (released, add_sample calls that took the common path)."""
    out, queued, common = [], {"a": [], "b": []}, 0
    for kind, s, stamp, v, t in events:
        if kind == "tacho":
            al.add_tacho(stamp, t)
            out += al.poll(t)
        elif s != "c":
            queued[s].append((stamp, v))
        else:
            msgs = [(q, st, IDX3[q], val) for q in ("a", "b") for st, val in queued[q]]
            msgs.append(("c", stamp, IDX3["c"], v))
            for q in queued.values():
                q.clear()
            ready = al.add_sample(msgs, t) if whole and len(msgs) == 3 else None
            if ready is None:
                for q, st, idx, val in msgs:
                    al.add(q, st, idx, val, t)
                ready = al.poll(t)
            else:
                common += 1
            out += ready
    return out + al.poll(1e3), common


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("faults", [False, True])
@pytest.mark.parametrize("wait_for_tacho", [False, True])
def test_add_sample_releases_what_add_and_poll_release(seed, faults, wait_for_tacho):
    """Property: the node's one-sample path (add_sample) and message-by-message add + poll of
    the same messages at the same wake-ups release the same samples (stamps, phases, values,
    missing streams, arrival) and leave the same state (counts, received, newest stamps,
    pending), on clean flights and on flights with lost, duplicated, swapped, non-finite and
    far-future messages and lost pulses; on a clean flight the common path is the usual one."""
    rng = np.random.default_rng(seed)
    events = _random_flight(rng, 6 * N * R, faults)
    als = [SampleAligner(4, STREAMS3, N, R, sensor_timeout_s=0.5, max_pending=64,
                         wait_for_tacho=wait_for_tacho) for _ in range(2)]
    whole, common = _feed_samples(als[0], events)
    each, none = _feed_samples(als[1], events, whole=False)
    assert none == 0
    _same_release(whole, each)
    a, b = als
    assert a.counts == b.counts and a.received == b.received
    assert (a.last_stamp, a.last_released, a._order, a.silent, a._anchor) == \
        (b.last_stamp, b.last_released, b._order, b.silent, b._anchor)
    assert (a.last_seen, a._prev_seen) == (b.last_seen, b._prev_seen)
    assert len(whole) > (0.8 if faults else 1.0) * 6 * N * R - 1
    if not faults:
        assert common > 0.9 * 6 * N * R
