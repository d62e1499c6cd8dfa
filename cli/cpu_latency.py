"""``--low-latency``: keep this machine's CPUs awake while a process runs.

An idle CPU halts, and waking it for the next glove frame costs time: on a virtual
machine a halted vCPU leaves the guest, and comes back with cold caches. Each hop of
a glove frame (daemon, the server's I/O thread, its main thread, a viewer) may find
its CPU halted; on the 2-core VM the benchmarks run on that is ~30 % of the
capture-to-viewer latency (docs/performance.md).

Linux's PM QoS interface lets a process ask for a bound on that wake-up latency:
writing a 32-bit integer (microseconds) to ``/dev/cpu_dma_latency`` and keeping the
file open holds the request; closing it (or the process ending, however it ends)
drops it. A bound of 0 keeps idle CPUs polling instead of halting. It is the
mechanism ``tuned``'s latency-performance profile and ``cyclictest`` use. The cost:
idle CPUs spin (power, and on a VM, host CPU time), machine-wide while the request
is held. It needs write access to the device (root, or a udev rule granting a group).
"""

from __future__ import annotations

import os
import struct

DEVICE = "/dev/cpu_dma_latency"


class CpuLatencyError(Exception):
    """The request could not be made (no such device, no permission)."""


class CpuLatencyRequest:
    """Hold a PM QoS CPU wake-up latency bound until :meth:`release` (or the end of a
    ``with`` block). ``microseconds``: the bound, 0 = never halt an idle CPU.
    Raises CpuLatencyError with a one-line reason when the device cannot be written."""

    def __init__(self, microseconds: int = 0, device: str = DEVICE):
        if not isinstance(microseconds, int) or not 0 <= microseconds <= 2_000_000_000:
            raise CpuLatencyError(f"latency bound must be 0..2e9 microseconds, got {microseconds!r}")
        self.microseconds = microseconds
        self.device = device
        try:
            self._fd: int | None = os.open(device, os.O_WRONLY)
        except OSError as exc:
            hint = " (needs root, or a udev rule giving this user write access)" \
                if isinstance(exc, PermissionError) else ""
            raise CpuLatencyError(f"cannot hold a CPU latency request: {device}: {exc.strerror}{hint}") from None
        try:
            os.write(self._fd, struct.pack("=i", microseconds))
        except OSError as exc:
            self.release()
            raise CpuLatencyError(f"cannot hold a CPU latency request: {device}: {exc.strerror}") from None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Drop the request (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyRequest:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


#: The ``--low-latency`` option's help, shared by the commands that take it.
HELP = ("keep this machine's idle CPUs from halting while running (a PM QoS request on "
        "/dev/cpu_dma_latency; needs root or a udev rule): ~30 %% less glove-to-viewer latency on a "
        "VM, at the cost of idle CPUs spinning (docs/performance.md)")


def hold_for_cli(wanted: bool) -> CpuLatencyRequest | None:
    """The request of a command's ``--low-latency`` (None when not wanted); a CliError
    when it cannot be held: asked for explicitly, it must not silently do nothing."""
    if not wanted:
        return None
    from prehension.cli import CliError

    try:
        return CpuLatencyRequest(0, DEVICE)
    except CpuLatencyError as exc:
        raise CliError(str(exc)) from None
