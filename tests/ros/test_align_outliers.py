"""Issue 28.5a/5b: one bad message ahead of its stream's timeline costs at most its own sample.

A copy of a real hub message stamped +1000 (or +300) samples ahead, inside the plausibility
window, used to be released at once: the aligner's clock jumped to it and the next 999 real
samples were out_of_order (2 of 12 runs without a decision). A NaN message 20 samples ahead left
the 19 real samples before it as predict-only steps (channels_used 0). Now a message that jumps
ahead of its stream's own timeline waits, unreleased, until a later message of the stream
confirms the jump (a real gap) or the stream's message for that stamp replaces it (the outlier)."""

import numpy as np
import pytest

from hums_mmae.nodes.align import SampleAligner
from hums_sensors.messages import TachoPulse

N, R = 128, 5          # the node's defaults
DT = 1_443_746.0       # ns per sample at 34 rad/s
STREAMS = ("tip", "hub", "accel")
IDX = {"tip": np.array([0, 1]), "hub": np.array([2]), "accel": np.array([3])}


def _pulse(i):
    rev = i // N
    return TachoPulse(stamp_ns=int(i * DT), run=rev // R, revolution=rev % R,
                      revolution_count=rev, sample_index=i, samples_per_rev=N, revs_per_run=R,
                      rotor_speed_rad_s=2e9 * np.pi / (DT * N))


def _value(i, s):
    return np.full(len(IDX[s]), float(i) + {"tip": 0.0, "hub": 0.5, "accel": 0.25}[s])


def _events(n, streams, bad_after, ahead, nan=False, stream="hub", off_ns=0):
    """A clean flight of n samples (a pulse each revolution, each stream's message of each
    sample, 0.1 ms of node clock a message) with one extra message of ``stream`` right after
    sample ``bad_after``: a copy of it stamped ``ahead`` samples later (NaN values with nan)."""
    ev, t = [], 0.0
    for i in range(n):
        if i % N == 0:
            ev.append(("tacho", None, _pulse(i), None, t))
        for s in streams:
            t += 1e-4
            ev.append(("msg", s, int(i * DT), _value(i, s), t))
            if i == bad_after and s == stream:
                v = np.full(len(IDX[s]), np.nan) if nan else _value(i, s)
                ev.append(("msg", s, int((i + ahead) * DT) + off_ns, v, t))
    return ev


def _feed(al, ev, blocks=False, idx=IDX):
    out = []
    if not blocks:
        for kind, s, x, v, t in ev:
            if kind == "tacho":
                al.add_tacho(x, t)
            else:
                al.add(s, x, idx[s], v, t)
            out += al.poll(t)
        return out + al.poll(1e6)
    queued = {s: [] for s in al.streams}

    def take(t):
        bl = [(s, np.array([m[0] for m in q], dtype=np.int64), idx[s],
               np.array([m[1] for m in q]).reshape(len(q), len(idx[s])),
               np.array([m[2] for m in q])) for s, q in queued.items() if q]
        for q in queued.values():
            q.clear()
        return al.add_block(bl, t) if bl else al.poll(t)

    for j, (kind, s, x, v, t) in enumerate(ev):
        if kind == "tacho":
            out += take(t)
            al.add_tacho(x, t)
        else:
            queued[s].append((x, v, t))
        if j % 7 == 0:
            out += take(t)
    return out + take(1e6)


@pytest.mark.parametrize("off_ns", [0, -380, 380])   # a copy's stamp a few ns off the grid
@pytest.mark.parametrize("blocks", [False, True])
@pytest.mark.parametrize("streams", [("hub",), STREAMS])
@pytest.mark.parametrize("ahead,nan", [(1000, False), (300, False), (20, True), (3, False)])
def test_one_message_ahead_costs_no_real_sample(ahead, nan, streams, blocks, off_ns):
    n = 4 * N * R                        # 4 runs
    bad_after = N * R // 2               # mid run 0
    idx = {"hub": np.array([0])} if streams == ("hub",) else IDX
    al = SampleAligner(1 if streams == ("hub",) else 4, list(streams), N, R,
                       sensor_timeout_s=0.5, max_pending=4096)
    out = _feed(al, _events(n, streams, bad_after, ahead, nan, off_ns=off_ns), blocks, idx)
    col = int(idx["hub"][0])
    assert [r.flight_index for r in out] == list(range(n))   # every real sample, in order
    assert al.counts["out_of_order"] == 0 and al.counts["missing_sample"] == 0
    assert al.counts["incomplete_sample"] == 0
    assert al.counts["implausible_stamp"] == 1                 # the outlier, counted
    hub = np.array([r.z[col] for r in out])
    np.testing.assert_array_equal(hub, np.arange(n) + 0.5)     # the real values, none NaN


def test_a_real_gap_is_still_taken_after_one_message():
    """Messages lost in an overflowing queue (a gap of 300 samples in every stream): the
    message after the gap is held only until the stream's next message, then both go in."""
    al = SampleAligner(4, list(STREAMS), N, R, sensor_timeout_s=0.5, max_pending=4096)
    ev = [e for e in _events(3 * N * R, STREAMS, -1, 0)
          if e[0] == "tacho" or not N * R <= e[2] / DT < N * R + 300]
    ev = [e for e in ev if not (e[0] == "tacho" and N * R <= e[2].sample_index < N * R + 300)]
    out = _feed(al, ev)
    idx = [r.flight_index for r in out if not np.isnan(r.z).all()]
    assert idx == [*range(N * R), *range(N * R + 300, 3 * N * R)]
    assert al.counts["implausible_stamp"] == 0 and al.counts["out_of_order"] == 0
