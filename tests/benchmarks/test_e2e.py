"""The e2e benchmark's stand-ins are faithful: the load generator's frames are the
real daemon's, the viewers' byte test agrees with protocol.decode, the scripted
scenario is a valid scenario file. (Speed is the benchmark's business, not tested.)"""

from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zmq

from prehension import protocol
from tests.support.processes import ROOT, cli_env

BENCH = ROOT / "benchmarks"


def _load(name: str):
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _frames(endpoint: str, count: int, timeout: float = 20.0) -> list[protocol.Hand]:
    ctx = zmq.Context.instance()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"hand/")
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(endpoint)
    out = []
    end = time.monotonic() + timeout
    try:
        while len(out) < count and time.monotonic() < end:
            if sub.poll(100):
                out.append(protocol.decode(sub.recv_multipart()))
    finally:
        sub.close()
    return out


def test_generator_values_are_the_daemons(free_tcp_port):
    """A real `prehension glove --device sim:?rate=120` frame k carries exactly the
    values the generator's table holds for k (bitwise)."""
    gloves = _load("_e2e_gloves")
    table = gloves.cycle_values(120.0, 4.0)
    assert len(table) == 480
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    daemon = subprocess.Popen([sys.executable, "-m", "prehension", "glove", "--device", "sim:?rate=120",
                               "--name", "g0", "--bind", endpoint], env=cli_env(), cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        frames = _frames(endpoint, 30)
    finally:
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(timeout=10)
    assert len(frames) == 30
    for f in frames:
        assert f.tracked
        assert f.values.tobytes() == table[f.seq % 480], f.seq
    # the table is not constant: the hand really moves over a cycle
    assert len(set(table)) > 300  # (the hand pauses at rest part of a cycle)


def test_generator_publishes_n_gloves_and_reports():
    """N endpoints, N sessions, seq increasing, each glove its own phase; the exit report
    counts the window between SIGUSR1 and SIGUSR2."""
    proc = subprocess.Popen([sys.executable, str(BENCH / "_e2e_gloves.py"), "--gloves", "3", "--seconds", "20"],
                            env=cli_env(), cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        first = json.loads(proc.stdout.readline())
        assert sorted(first["endpoints"]) == ["g0", "g1", "g2"]
        assert len(set(first["sessions"].values())) == 3
        per_glove = {name: _frames(ep, 12) for name, ep in first["endpoints"].items()}
        proc.send_signal(signal.SIGUSR1)
        time.sleep(0.5)
        proc.send_signal(signal.SIGUSR2)
        proc.send_signal(signal.SIGTERM)
        report = json.loads(proc.stdout.readline())
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
    table = _load("_e2e_gloves").cycle_values(120.0, 4.0)
    for i, (name, frames) in enumerate(sorted(per_glove.items())):
        assert {f.glove for f in frames} == {name}
        assert {f.session for f in frames} == {first["sessions"][name]}
        seqs = [f.seq for f in frames]
        # +1 per frame; a frame may be missing when this test process lags on a busy box
        # (the generator's SNDHWM 8, like the daemon's, drops for a slow subscriber)
        assert all(b > a for a, b in zip(seqs, seqs[1:])) and seqs[-1] - seqs[0] < 2 * len(seqs)
        # sent after capture, and not from a stale clock (~0.1 ms apart; the bound is
        # functional, the generator's speed is measured by benchmarks/e2e.py)
        assert all(0 <= f.t_send_ns - f.t_capture_ns < 1_000_000_000 for f in frames)
        offset = i * 480 // 3
        assert all(f.values.tobytes() == table[(f.seq + offset) % 480] for f in frames)
    w = report["window"]
    assert report["gloves"] == 3 and report["schedule"] == "staggered"
    assert 0.4 < w["seconds"] < 10.0  # SIGUSR1 and SIGUSR2 0.5 s apart (signal delivery may lag)
    assert w["frames_due"] == pytest.approx(w["seconds"] * 360, abs=2)
    assert 0 < w["frames_sent"] <= report["frames_sent"]


def _posture(source):
    from prehension.protocol.commands import parse_command
    from prehension.server.scene import Scene

    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "a0"}))
    p = s.posture_message("a0", time.time_ns())
    if source is not None:
        import dataclasses
        p = dataclasses.replace(p, source=source)
    return protocol.encode(p)


def test_viewers_byte_test_agrees_with_decode():
    viewers = _load("_e2e_viewers")
    plain = _posture(None)
    driven = _posture(protocol.SourceFrame("g0", 7, time.time_ns()))
    assert protocol.decode(plain).source is None and not viewers.sourced(plain[1])
    assert protocol.decode(driven).source is not None and viewers.sourced(driven[1])


def test_scripted_scenario_is_valid():
    from prehension.protocol.commands import Grasp, Release
    from prehension.server.scenario.file import parse_scenario

    e2e = _load("e2e")
    sc = parse_scenario(e2e.scripted_scenario(4, 7.0), "e2e")
    grasps = [c for _, c in sc.timeline if isinstance(c, Grasp)]
    releases = [c for _, c in sc.timeline if isinstance(c, Release)]
    assert {c.actor for c in grasps} == {"a0", "a1", "a2", "a3"}
    assert len(grasps) >= 8 and len(releases) == len(grasps)  # each actor grasps again
    times = [t for t, _ in sc.timeline]
    assert times == sorted(times) and times[-1] > 7.0 - 3.0
    centre = np.array(e2e.ball_centre(1))
    assert centre[1] == pytest.approx(1.5 - 0.10)


def test_capacity_search_decides_each_n_by_the_median_window(monkeypatch):
    """``largest`` with ``repeat``: the window with the median kept fraction decides
    each N; the search stops at the first N whose median window falls short."""
    e2e = _load("e2e")
    monkeypatch.setattr(e2e, "summary_line", lambda r: "")
    monkeypatch.setattr(e2e, "log", lambda msg: None)
    windows = {1: [0.99, 0.5, 0.98], 2: [0.95, 0.7, 0.91], 4: [0.95, 0.8, 0.85], 8: [1.0, 1.0, 1.0]}
    seen = []

    def test(n):
        kept = windows[n][sum(1 for m in seen if m == n)]
        seen.append(n)
        return {"actors": n, "kept": kept, "verdict": "ok" if kept >= e2e.KEEP else "short"}

    best, trail, invalid = e2e.largest(test, [1, 2, 4, 8], repeat=3)
    assert (best, invalid) == (2, False)  # N = 4's median window keeps 0.85 < 0.9
    assert [r["kept"] for r in trail] == [0.98, 0.91, 0.85]
    assert trail[0]["kept_runs"] == [0.5, 0.98, 0.99]
    assert 8 not in seen
