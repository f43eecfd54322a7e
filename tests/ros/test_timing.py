"""The per-sample timing record of the latency audit (hums_sensors.timing): ring order, bounded
memory, atomic save and load by column name."""

import numpy as np
import pytest

from hums_sensors.timing import SampleTimes, load


def test_rows_in_arrival_order_and_bounded(tmp_path):
    t = SampleTimes(("a_ns", "b_ns"), capacity=4)
    assert t.rows().shape == (0, 3)
    for i in range(6):
        t.add(100 + i, 10 * i, 20 * i)
    rows = t.rows()
    assert rows.shape == (4, 3) and rows.dtype == np.int64
    np.testing.assert_array_equal(rows[:, 0], [102, 103, 104, 105])  # the most recent, in order
    np.testing.assert_array_equal(rows[:, 2], [40, 60, 80, 100])
    back = load(t.save(tmp_path / "sub" / "t.npy"))
    assert list(back) == ["stamp_ns", "a_ns", "b_ns"]
    np.testing.assert_array_equal(back["a_ns"], rows[:, 1])
    assert not list(tmp_path.glob("sub/*.tmp"))


def test_int64_nanoseconds_are_exact(tmp_path):
    t = SampleTimes(("wall_ns",))
    big = 1_797_159_940_123_456_789
    t.add(big, big + 1)
    back = load(t.save(tmp_path / "t.npy"))
    assert int(back["stamp_ns"][0]) == big and int(back["wall_ns"][0]) == big + 1


def test_bad_capacity_and_mismatched_columns(tmp_path):
    with pytest.raises(ValueError, match="capacity"):
        SampleTimes(("x",), capacity=0)
    p = SampleTimes(("x",)).save(tmp_path / "t.npy")
    p.with_name(p.name + ".columns").write_text("stamp_ns x y\n")
    with pytest.raises(ValueError, match="columns"):
        load(p)


@pytest.mark.parametrize("n", [5, 2048, 20000, 25000, 47001])
def test_mmae_latency_percentiles_over_the_ring_and_its_recent_window(n):
    """The MMAE node's latency record: percentiles over the values kept (the last 20000) and,
    for the 1 Hz diagnostics, over the latest 2048 only, also after the ring has wrapped."""
    from hums_runtime.diagnostics import Percentiles

    q, vals = Percentiles(20000), np.arange(n, dtype=float)
    for v in vals:
        q.add(v)
    assert q.q(50) == np.percentile(vals[-20000:], 50)
    assert q.q(99, recent=2048) == np.percentile(vals[-2048:], 99)
    assert np.isnan(Percentiles(10).q(50))
