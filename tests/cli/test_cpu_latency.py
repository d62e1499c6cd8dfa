"""``--low-latency``: the PM QoS request (cli/cpu_latency.py), on a stand-in file
and, where this user may write it, on the real /dev/cpu_dma_latency held by a real
server process."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import threading
import time

import pytest

from prehension import cpu_latency
from prehension.cli import CliError
from prehension.cpu_latency import CpuLatencyError, CpuLatencyRequest
from tests.support.processes import ROOT, cli_env, free_ports

REAL = cpu_latency.DEVICE
CAN_HOLD = os.path.exists(REAL) and os.access(REAL, os.W_OK)


def test_request_writes_the_bound_and_holds_the_file_until_released(tmp_path):
    dev = tmp_path / "qos"
    dev.write_bytes(b"")
    with CpuLatencyRequest(0, str(dev)) as req:
        assert req.held
        assert dev.read_bytes() == struct.pack("=i", 0)
        fd = req._fd
        os.fstat(fd)  # still open
    assert not req.held
    with pytest.raises(OSError):
        os.fstat(fd)
    req.release()  # idempotent


def test_request_errors_are_one_line_and_name_the_device(tmp_path):
    with pytest.raises(CpuLatencyError, match="no-such-device.*No such file"):
        CpuLatencyRequest(0, str(tmp_path / "no-such-device"))
    for bad in (-1, 1.5, "0"):
        with pytest.raises(CpuLatencyError, match="microseconds"):
            CpuLatencyRequest(bad, str(tmp_path / "x"))


def test_cli_helper_turns_a_failed_request_into_a_cli_error(tmp_path, monkeypatch):
    assert cpu_latency.hold_for_cli(False) is None
    monkeypatch.setattr(cpu_latency, "DEVICE", str(tmp_path / "missing"))
    with pytest.raises(CliError, match="cannot hold a CPU latency request"):
        cpu_latency.hold_for_cli(True)


def _current_bound() -> int:
    with open(REAL, "rb") as f:  # reading the device gives the bound in force now
        return struct.unpack("=i", f.read(4))[0]


@pytest.mark.e2e
@pytest.mark.skipif(not CAN_HOLD, reason=f"{REAL} is not writable by this user (needs root)")
def test_server_holds_the_request_while_it_runs():
    before = _current_bound()
    pub, cmd = free_ports(2)  # both checked free (free_tcp_port + 1 was not)
    proc = subprocess.Popen([sys.executable, "-m", "prehension", "server", "--low-latency",
                             "--bind-pub", f"tcp://127.0.0.1:{pub}", "--bind-cmd", f"tcp://127.0.0.1:{cmd}"],
                            env=cli_env(), cwd=ROOT, stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(60.0, proc.kill)  # a server that never starts ends the wait below
    watchdog.start()
    try:
        lines = []
        while not any("motion server:" in x for x in lines) and len(lines) < 50:
            lines.append(proc.stderr.readline())  # the start line comes once the request is held
            if not lines[-1]:
                break
        assert any("motion server:" in x and "low latency" in x for x in lines), lines
        assert _current_bound() == 0
    finally:
        watchdog.cancel()
        proc.terminate()
        proc.wait(timeout=30)
    assert proc.returncode == 0
    deadline = time.monotonic() + 5
    while _current_bound() != before and time.monotonic() < deadline:
        time.sleep(0.05)  # another holder (a parallel test) may still keep it at 0
    if before != 0:
        assert _current_bound() == before

