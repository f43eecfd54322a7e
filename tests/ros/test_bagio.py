"""Bag reading is tolerant: a bag cut at any byte reads up to its last complete record."""

import shutil
from pathlib import Path

import pytest

from hums_mmae.tools import bagio

REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it, installed or not
SAMPLE = REPO / "bags" / "sample_flight" / "bag"


@pytest.mark.parametrize("fraction", [0.0005, 0.1, 0.37, 0.5, 0.81, 0.999])
def test_cut_bag_reads_a_prefix(tmp_path, fraction):
    full = bagio.bag_info(SAMPLE)
    data = (SAMPLE / "bag.mcap").read_bytes()
    cut = tmp_path / "bag"
    cut.mkdir()
    (cut / "bag.mcap").write_bytes(data[: int(len(data) * fraction)])  # no metadata.yaml
    info = bagio.bag_info(cut)
    assert not info.complete
    for t, n in info.counts.items():
        assert n <= full.counts[t]
    msgs = list(bagio.read_bag(cut))
    assert len(msgs) == sum(info.counts.values())
    assert all(a.log_time_ns <= b.log_time_ns for a, b in zip(msgs, msgs[1:]))
    if msgs:
        out = bagio.recover_bag(cut, tmp_path / "fixed")
        assert bagio.bag_info(out).counts == {t: n for t, n in info.counts.items()}


def test_resolve_bag_accepts_flight_dir_and_mcap(tmp_path):
    assert bagio.resolve_bag(SAMPLE.parent) == SAMPLE
    assert bagio.resolve_bag(SAMPLE / "bag.mcap") == SAMPLE
    with pytest.raises(bagio.BagError):
        bagio.resolve_bag(tmp_path / "nothing")
    shutil.copytree(SAMPLE, tmp_path / "b")
    assert bagio.bag_info(tmp_path / "b").complete


def test_hums_bag_recover_cli(tmp_path):
    """`hums bag recover`: a cut-off bag (no metadata.yaml, MCAP cut mid-file) becomes a
    complete bag with every complete message; a second run refuses to overwrite."""
    import shutil
    import subprocess
    import sys


    sample = REPO / "bags" / "sample_flight" / "bag"
    cut = tmp_path / "cut"
    cut.mkdir()
    (mcap,) = sample.glob("*.mcap")
    data = mcap.read_bytes()
    (cut / mcap.name).write_bytes(data[: len(data) // 2])
    before = bagio.bag_info(cut)
    assert not before.complete and sum(before.counts.values()) > 0
    cmd = [sys.executable, "-m", "hums_mmae.cli", "bag", "recover", str(cut)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fixed = bagio.bag_info(tmp_path / "cut_recovered")
    assert fixed.complete and fixed.counts == before.counts
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "exists already" in r.stderr and "Traceback" not in r.stderr
    shutil.rmtree(tmp_path / "cut_recovered")
