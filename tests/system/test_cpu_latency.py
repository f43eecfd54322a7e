"""The CPU-latency PM QoS request (hums_runtime.cpu_latency): held while open, released on close,
never an exception for a machine that does not allow it."""

import os

import pytest

from hums_runtime import cpu_latency
from hums_runtime.cpu_latency import CpuLatencyRequest

writable = os.access(cpu_latency.DEVICE, os.W_OK)


@pytest.mark.skipif(not writable, reason="needs write access to /dev/cpu_dma_latency (root)")
def test_request_is_held_while_open_and_released_on_close():
    before = cpu_latency.current_bound_us()
    assert before is not None and before > 0
    with CpuLatencyRequest(0) as req:
        st = req.status()
        assert st["held"] is True and st["requested_us"] == 0
        assert st["effective_us"] == 0 == cpu_latency.current_bound_us()
        # the kernel applies the smallest request: a looser one on top changes nothing
        with CpuLatencyRequest(50) as looser:
            assert looser.held and cpu_latency.current_bound_us() == 0
        assert cpu_latency.current_bound_us() == 0
    assert not req.held
    assert cpu_latency.current_bound_us() == before


@pytest.mark.skipif(not writable, reason="needs write access to /dev/cpu_dma_latency (root)")
def test_acquire_twice_and_release_twice_are_harmless():
    before = cpu_latency.current_bound_us()
    req = CpuLatencyRequest(7)
    req.acquire().acquire()
    assert req.held and cpu_latency.current_bound_us() == min(before, 7)
    req.release()
    req.release()
    assert cpu_latency.current_bound_us() == before


def test_missing_device_is_a_status_not_an_exception(tmp_path):
    req = CpuLatencyRequest(0, device=str(tmp_path / "no_such_device")).acquire()
    st = req.status()
    assert st["held"] is False and "does not exist" in st["reason"]
    assert "effective_us" not in st
    req.release()  # nothing held: nothing to do


def test_unwritable_device_is_a_status_not_an_exception(tmp_path):
    dev = tmp_path / "dev"
    dev.write_bytes(b"")
    dev.chmod(0o400)
    if os.access(dev, os.W_OK):  # root writes anyway: a directory cannot be opened for writing
        dev = tmp_path
    st = CpuLatencyRequest(0, device=str(dev)).acquire().status()
    assert st["held"] is False and st["reason"]


@pytest.mark.parametrize("bad", [-1, 1.5, "0", True, None])
def test_bad_bound_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="integer number of us >= 0"):
        CpuLatencyRequest(bad)
