"""`prehension record` as a real process against a real PUB socket, killed with SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import zmq

from prehension import protocol
from prehension.protocol.recording import RecordingError, read_recording
from tests.support.processes import ROOT, cli_env

RATE_HZ = 200.0


def _posture(seq: int) -> list[bytes]:
    msg = protocol.Posture("ann", seq, time.time_ns(), np.zeros(3), np.zeros((2, 3)),
                           np.zeros((1, 4)), np.zeros(1, bool), {"right": {"phase": "idle"}})
    return protocol.encode(msg)


def _recorded_seqs(path) -> list[int]:
    return [m.seq for _, _, m in read_recording(path) if isinstance(m, protocol.Posture)]


def _seqs_so_far(path) -> list[int]:
    """The recorded seqs while the recorder runs: none until its header is on disk."""
    try:
        return _recorded_seqs(path) if path.exists() else []
    except RecordingError:  # created, header not written yet
        return []


def test_sigkill_loses_only_the_last_moments(tmp_path, free_tcp_port):
    """docs/clients.md: records reach the kernel within the 50 ms flush interval (plus a
    poll wake-up: "well under 100 ms"), so a SIGKILL loses only the newest messages.
    Two checks, both with headroom for a loaded 2-core machine: while it records, the
    file lags the stream by a median of under 150 ms (a 0.5 s flush interval would lag
    by ~250 ms); after the kill, nothing sent more than 250 ms before it is missing."""
    out = tmp_path / "k.rec"
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(endpoint)
    proc = subprocess.Popen([sys.executable, "-m", "prehension", "record", "--server", endpoint,
                             "--out", str(out)], env=cli_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    sent: list[tuple[int, float]] = []  # (seq, monotonic send time)
    lags: list[float] = []  # age of the oldest message not yet in the file, sampled while recording
    try:
        seq = 0
        period = 1.0 / RATE_HZ
        next_t = time.monotonic()
        deadline = next_t + 20.0
        connected_at = None
        next_sample = 0.0
        while True:
            now = time.monotonic()
            assert now < deadline, "the recorder never wrote a posture"
            if now >= next_t:
                pub.send_multipart(_posture(seq))
                sent.append((seq, time.monotonic()))
                seq += 1
                next_t += period
            if now >= next_sample:  # the handshake (the first posture on disk), then lag samples
                next_sample = now + 0.04
                recorded = _seqs_so_far(out)
                if recorded and connected_at is None:
                    connected_at = now
                elif recorded and recorded[-1] + 1 < len(sent):
                    lags.append(now - sent[recorded[-1] + 1][1])
                elif recorded:
                    lags.append(0.0)
            if connected_at is not None and now - connected_at >= 1.0:
                break
            time.sleep(max(0.0, min(next_t - time.monotonic(), 0.002)))
        t_kill = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        pub.close(0)
    assert proc.returncode == -signal.SIGKILL
    reader = read_recording(out)
    seqs = _recorded_seqs(out)
    assert reader.invalid == 0
    first, last = seqs[0], seqs[-1]
    assert seqs == list(range(first, last + 1)), "a gap inside the recording"
    assert len(lags) >= 15 and float(np.median(lags)) < 0.15, sorted(lags)
    lost = [(s, t) for s, t in sent if s > last and t < t_kill]
    assert all(t_kill - t <= 0.25 for _, t in lost), (
        f"lost {len(lost)} messages, the oldest sent {1000 * (t_kill - lost[0][1]):.0f} ms before the kill")
    assert len(lost) <= 0.25 * RATE_HZ + 1
    assert last - first >= 0.5 * RATE_HZ  # it really recorded for a while


def test_duration_and_summary(run_cli, tmp_path, free_tcp_port):
    out = tmp_path / "d.rec"
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(endpoint)
    proc = subprocess.Popen([sys.executable, "-m", "prehension", "record", "--server", endpoint,
                             "--out", str(out), "--duration", "1.5", "--json"], env=cli_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 10
        seq = 0
        while proc.poll() is None and time.monotonic() < t_end:
            pub.send_multipart(_posture(seq))
            pub.send_multipart([b"event", b"not msgpack at all"])  # invalid: dropped, counted
            pub.send_multipart(protocol.encode(protocol.Event("tick", time.time_ns(), {"seq": seq})))
            seq += 1
            time.sleep(0.01)
        stdout, stderr = proc.communicate(timeout=10)
    finally:
        pub.close(0)
    assert proc.returncode == 0, stderr
    import json

    summary = json.loads(stdout)
    assert summary["by_type"]["posture"] > 10 and summary["invalid"] > 10
    assert summary["by_type"]["posture"] == len(_recorded_seqs(out))
    r = read_recording(out)
    kinds = {type(m).__name__ for _, _, m in r}
    assert kinds == {"Posture", "Event"} and r.tail_error is None


def test_refuses_existing_file(run_cli, tmp_path):
    out = tmp_path / "e.rec"
    out.write_text("keep me")
    res = run_cli("record", "--out", out, "--duration", "0.1")
    assert res.returncode == 2 and "exists" in res.stderr
    assert out.read_text() == "keep me"


def test_sigterm_closes_the_file_cleanly(tmp_path, free_tcp_port):
    out = tmp_path / "t.rec"
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    pub = zmq.Context.instance().socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(endpoint)
    proc = subprocess.Popen([sys.executable, "-m", "prehension", "record", "--server", endpoint, "--out", str(out)],
                            env=cli_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 20
        seq = 0
        while time.monotonic() < t_end:
            pub.send_multipart(_posture(seq))
            seq += 1
            time.sleep(0.01)
            if seq % 20 == 0 and out.exists() and len(_recorded_seqs(out)) > 10:
                break
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        pub.close(0)
    assert proc.returncode == 0, err
    assert "recorded" in err
    r = read_recording(out)
    assert len(list(r)) > 10 and r.tail_error is None and r.dropped_bytes == 0
