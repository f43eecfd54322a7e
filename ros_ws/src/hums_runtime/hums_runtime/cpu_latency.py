"""CPU wake-up latency: hold the kernel's CPU-latency PM QoS request while a flight runs.

An idle CPU goes into an idle state, and waking it costs that state's exit latency. On the
virtual machine this project is developed on, the idle state is ``haltpoll``: the virtual CPU
halts and the hypervisor has to schedule it again, which ``stall_probe`` measures as 0.5-3 ms
gaps about 6 times a second per CPU on the idle machine. A sample crosses three wake-ups on its
way (the truth node's pacing sleep, the MMAE node's receive, the consumer's receive), so those
gaps are most of the 1x latency tail between p90 and p99.

Linux lets a process ask for a bound on that exit latency: it writes the bound (in us) to
``/dev/cpu_dma_latency`` and keeps the file open; the request holds until the file is closed,
and the kernel applies the smallest bound any process holds (``Documentation/power/pm_qos_
interface.rst``). 0 keeps idle CPUs polling instead of halting. This is what latency tools do
while they measure (cyclictest holds 0 by default). It costs power on a real machine and host
CPU on a virtual one, only while held, and it needs write access to the device (root).

ROS-free; the launch script holds it for a flight when asked (``--cpu-latency-us``).
"""

from __future__ import annotations

import os
import struct

DEVICE = "/dev/cpu_dma_latency"


class CpuLatencyRequest:
    """``with CpuLatencyRequest(0) as req:`` holds the bound (us) until the block ends.

    Never raises for a machine that does not allow it: ``status()`` says whether the request is
    held, and why not (no device, no permission), so a flight can go on and report it.
    """

    def __init__(self, max_us: int, device: str = DEVICE):
        if isinstance(max_us, bool) or not isinstance(max_us, int) or max_us < 0:
            raise ValueError(f"cpu latency bound must be an integer number of us >= 0, "
                             f"got {max_us!r}")
        self.max_us = max_us
        self.device = device
        self._fd: int | None = None
        self._error: str | None = None

    def acquire(self) -> CpuLatencyRequest:
        if self._fd is not None:
            return self
        try:
            fd = os.open(self.device, os.O_RDWR)
        except FileNotFoundError:
            self._error = f"{self.device} does not exist (kernel without PM QoS)"
            return self
        except PermissionError:
            self._error = f"no write access to {self.device} (needs root)"
            return self
        except OSError as e:
            self._error = f"{self.device}: {e.strerror or e}"
            return self
        try:
            os.write(fd, struct.pack("i", self.max_us))  # binary s32, the documented format
        except OSError as e:
            os.close(fd)
            self._error = f"{self.device}: write failed: {e.strerror or e}"
            return self
        self._fd, self._error = fd, None
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the file is what removes the request
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def status(self) -> dict:
        out = {"requested_us": self.max_us, "held": self.held, "device": self.device}
        if self._error:
            out["reason"] = self._error
        effective = current_bound_us(self.device)
        if effective is not None:
            out["effective_us"] = effective  # the smallest request of all processes
        return out

    def __enter__(self) -> CpuLatencyRequest:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def current_bound_us(device: str = DEVICE) -> int | None:
    """The bound the kernel applies now (the smallest held request; 2000000000 = none), or
    None when the device cannot be read."""
    try:
        fd = os.open(device, os.O_RDONLY)
    except OSError:
        return None
    try:
        raw = os.read(fd, 4)
    except OSError:
        return None
    finally:
        os.close(fd)
    return struct.unpack("i", raw)[0] if len(raw) == 4 else None
