"""`prehension view text --once` against a real PUB socket."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import zmq

from prehension import protocol
from tests.support.clients import scene_message
from tests.support.processes import ROOT, cli_env


def test_text_once_shows_actor_phase_and_holds(free_tcp_port):
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    pub = zmq.Context.instance().socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(endpoint)
    proc = subprocess.Popen([sys.executable, "-m", "prehension", "view", "text", "--server", endpoint,
                             "--once", "--window", "1", "--timeout", "15"], env=cli_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seq = 0
        t_end = time.monotonic() + 20
        while proc.poll() is None and time.monotonic() < t_end:
            now = time.time_ns()
            pub.send_multipart(protocol.encode(protocol.Posture(
                "ann", seq, now, np.zeros(2), np.zeros((2, 3)), np.zeros((1, 4)), np.zeros(1, bool),
                {"right": {"phase": "holding", "object": "cup", "strategy": "wrap"}, "left": {"phase": "idle"}})))
            if seq % 10 == 0:
                pub.send_multipart(protocol.encode(scene_message(now, ["ann"], held_by="ann")))
            seq += 1
            time.sleep(0.02)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        pub.close(0)
    assert proc.returncode == 0, err
    line = [row for row in out.splitlines() if row.startswith("ann")][0]
    assert "holding cup (wrap)" in line and line.rstrip().endswith("cup  (no model yet)")
    hz = float(line.split()[1])
    # published at up to 50 Hz (less on a loaded machine): a rate was measured, and not
    # more than was sent (a double count would show ~100)
    assert 1 < hz < 80


def test_text_once_without_server_exits_2(run_cli, free_tcp_port):
    res = run_cli("view", "text", "--server", f"tcp://127.0.0.1:{free_tcp_port}", "--once", "--timeout", "0.5")
    assert res.returncode == 2 and "no message" in res.stderr
