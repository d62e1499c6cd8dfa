"""Issue 8's end to end: an emulated 5DT-16 glove and Fastrak tracker -> glove daemon ->
motion server -> two subscribers, all real processes over TCP on 127.0.0.1."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
import zmq

from prehension import protocol
from tests.support.processes import ROOT, cli_env, free_ports
from tests.support.processes import CommandClient as Client

pytestmark = pytest.mark.e2e


def start(*argv, stdout=subprocess.DEVNULL):
    return subprocess.Popen([sys.executable, "-m", "prehension", *argv], env=cli_env(), cwd=ROOT, stdout=stdout,
                            stderr=subprocess.DEVNULL, text=True)


#: The emulators' scripted reach-grasp-release cycle. Each emulator plays it from its own
#: start, so the glove's fingers and the tracker's palm are out of phase by the difference
#: of their start times: a long cycle keeps that offset small beside the grasp window.
PERIOD = 6.0


def emulate(*devices):
    """Start one emulator per device at once; return [(process, pty path)]."""
    procs = [start("glove", "emulate", d, "--period", str(PERIOD), stdout=subprocess.PIPE) for d in devices]
    out = []
    for device, proc in zip(devices, procs):
        path = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stdout.readline().strip()
            if line.startswith("/dev/"):
                path = line
                break
        assert path, f"{device} emulator printed no pty"
        out.append((proc, path))
    return out


def stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


def watch(socks, seconds, until=None):
    """Collect (phase per posture with a glove source, events) from every subscriber."""
    seen = [{"phases": [], "events": [], "sessions": set()} for _ in socks]
    poller = zmq.Poller()
    for s in socks:
        poller.register(s, zmq.POLLIN)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for s, _ in poller.poll(50):
            i = socks.index(s)
            msg = protocol.decode(s.recv_multipart())
            if isinstance(msg, protocol.Posture) and msg.source is not None:
                seen[i]["phases"].append(msg.hands["right"].phase)
            elif isinstance(msg, protocol.Event):
                seen[i]["events"].append((msg.kind, dict(msg.details)))
        if until and all(until(x) for x in seen):
            break
    return seen


def test_glove_and_tracker_drive_a_live_grasp_and_survive_a_daemon_restart():
    glove_port, pub_port, cmd_port = free_ports(3)
    glove_ep = f"tcp://127.0.0.1:{glove_port}"
    (g_emu, g_pty), (t_emu, t_pty) = emulate("5dt16", "fastrak")
    daemon_args = ("glove", "--device", f"5dt16:{g_pty}", "--tracker", f"fastrak:{t_pty}", "--name", "right",
                   "--bind", glove_ep)
    daemon = start(*daemon_args)
    server = start("server", "--bind-pub", f"tcp://127.0.0.1:{pub_port}", "--bind-cmd",
                   f"tcp://127.0.0.1:{cmd_port}", "--glove", f"right={glove_ep}")
    ctx = zmq.Context()
    procs = [g_emu, t_emu, daemon, server]
    try:
        c = Client(ctx, f"tcp://127.0.0.1:{cmd_port}")
        assert c.call("ping").ok
        assert c.call("add_actor", name="ann").ok
        # the scripted palm reaches (0.45, -0.10, 1.00) palm up: a ball just above it
        assert c.call("add_object", name="ball", shape="sphere", params={"radius": 0.03},
                      pose=[[1, 0, 0, 0.45], [0, 1, 0, -0.10], [0, 0, 1, 1.04], [0, 0, 0, 1]]).ok
        assert c.call("attach_glove", actor="ann", side="right", glove="right").ok
        subs = []
        for _ in range(2):
            s = ctx.socket(zmq.SUB)
            s.setsockopt(zmq.SUBSCRIBE, b"")
            s.connect(f"tcp://127.0.0.1:{pub_port}")
            subs.append(s)

        def full_cycle(x):
            kinds = [k for k, _ in x["events"]]
            return "grasped" in kinds and "released" in kinds

        seen = watch(subs, 3 * PERIOD, full_cycle)
        for x in seen:  # both subscribers saw the reach, the grasp and the release
            assert "approach" in x["phases"] and "holding" in x["phases"], set(x["phases"])
            kinds = [k for k, _ in x["events"]]
            assert "grasped" in kinds and "released" in kinds, kinds
            assert kinds.index("grasped") < len(kinds) - 1 - kinds[::-1].index("released")
        # kill the daemon mid-stream: the server says the glove went stale, then resumes
        daemon.kill()
        daemon.wait()
        stale = watch(subs[:1], 3, lambda x: any(k == "glove_stale" for k, _ in x["events"]))[0]
        assert any(k == "glove_stale" for k, _ in stale["events"])
        daemon = start(*daemon_args)
        procs[2] = daemon
        back = watch(subs[:1], 15, lambda x: any(k == "glove_connected" for k, _ in x["events"])
                     and len(x["phases"]) > 20)[0]
        assert any(k == "glove_connected" for k, _ in back["events"])
        assert len(back["phases"]) > 20  # postures driven by the new session
        stats = c.call("stats").result
        assert stats["frames_in"] > 40 and stats["gloves"]["right"]["frames"] > 20 and stats["drops_total"] == 0
    finally:
        ctx.destroy(0)
        stop(*procs)
