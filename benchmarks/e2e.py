"""End to end over loopback: glove capture to a subscriber's receipt, and capacity.

    python benchmarks/e2e.py [--seconds 6] [--json] [--quick]

1. Latency: a glove daemon on the synthetic glove at 120 frames/s drives one actor's
   hand on a motion server; a subscriber measures now - source.t_capture_ns of every
   posture the glove drove (median, p99). Targets: median <= 1 ms, p99 <= 5 ms.
2. Glove-driven actors: N daemons at 120 Hz each drive one actor while 16 viewers
   subscribe; the largest N whose postures keep >= 90 % of the glove rate (target 32).
3. Scripted actors: N actors with a grasp each at a 60 Hz tick while 16 viewers
   subscribe; the largest N for which the server keeps >= 54 Hz (target 64).
Every process is real and on 127.0.0.1; every loop is bounded in time.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time

from _common import ROOT, format_table, load_average, machine, single_core, verdict

single_core()

import numpy as np  # noqa: E402
import zmq  # noqa: E402

import protocol  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "prehension", *argv], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=ROOT)


def stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


class Client:
    def __init__(self, ctx, endpoint):
        self.s = ctx.socket(zmq.REQ)
        self.s.setsockopt(zmq.LINGER, 0)
        self.s.connect(endpoint)

    def call(self, cmd, timeout=60, **args):
        self.s.send(protocol.encode_request(protocol.Request(1, cmd, args)))
        if not self.s.poll(timeout * 1000):
            raise TimeoutError(cmd)
        r = protocol.decode_reply(self.s.recv())
        if not r.ok:
            raise RuntimeError(f"{cmd}: {r.error.code} {r.error.message}")
        return r.result


def server(ctx, rate=60):
    pub, cmd = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    proc = start("server", "--bind-pub", pub, "--bind-cmd", cmd, "--rate", str(rate))
    client = Client(ctx, cmd)
    client.call("ping")
    return proc, pub, client


def viewers(ctx, pub, n):
    socks = []
    for _ in range(n):
        s = ctx.socket(zmq.SUB)
        s.setsockopt(zmq.SUBSCRIBE, b"posture/")
        s.setsockopt(zmq.RCVHWM, 100)
        s.connect(pub)
        socks.append(s)
    return socks


def drain(socks, seconds, on_message=None):
    poller = zmq.Poller()
    for s in socks:
        poller.register(s, zmq.POLLIN)
    end = time.monotonic() + seconds
    counts = [0] * len(socks)
    while time.monotonic() < end:
        for s, _ in poller.poll(50):
            i = socks.index(s)
            while True:
                try:
                    frames = s.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                counts[i] += 1
                if on_message is not None and i == 0:
                    on_message(frames, time.time_ns())
    return counts


def latency(ctx, seconds):
    proc, pub, c = server(ctx)
    glove_ep = f"tcp://127.0.0.1:{free_port()}"
    glove = start("glove", "--device", "sim:?rate=120", "--name", "g0", "--bind", glove_ep)
    procs = [proc, glove]
    try:
        c.call("add_actor", name="a0")
        c.call("attach_glove", actor="a0", side="right", glove="g0", endpoint=glove_ep)
        lat = []

        def on(frames, now):
            msg = protocol.decode(frames)
            if msg.source is not None:
                lat.append((now - msg.source.t_capture_ns) / 1e6)

        drain(viewers(ctx, pub, 1), 1.0)  # warm-up: compile, connect
        drain(viewers(ctx, pub, 1), seconds, on)
        return np.array(lat)
    finally:
        stop(procs)


def glove_capacity(ctx, n, seconds, n_viewers=16):
    proc, pub, c = server(ctx)
    procs = [proc]
    try:
        for i in range(n):
            ep = f"tcp://127.0.0.1:{free_port()}"
            procs.append(start("glove", "--device", "sim:?rate=120", "--name", f"g{i}", "--bind", ep))
            c.call("add_actor", name=f"a{i}", position=[0.0, 1.5 * i, 0.0])
            c.call("attach_glove", actor=f"a{i}", side="right", glove=f"g{i}", endpoint=ep)
        socks = viewers(ctx, pub, n_viewers)
        drain(socks, 1.5)
        sourced = [0]

        def on(frames, now):
            if protocol.decode(frames).source is not None:
                sourced[0] += 1

        drain(socks, seconds, on)
        return sourced[0] / seconds / (120.0 * n)
    finally:
        stop(procs)


def scripted_capacity(ctx, n, seconds, n_viewers=16):
    proc, pub, c = server(ctx)
    try:
        for i in range(n):
            c.call("add_actor", name=f"a{i}", position=[0.0, 1.5 * i, 0.0])
            c.call("add_object", name=f"o{i}", shape="sphere", params={"radius": 0.03},
                   pose=[[1, 0, 0, 0.4], [0, 1, 0, 1.5 * i - 0.18], [0, 0, 1, 1.0], [0, 0, 0, 1]])
            c.call("grasp", actor=f"a{i}", object=f"o{i}", duration=1.0)
        socks = viewers(ctx, pub, n_viewers)
        drain(socks, 2.0)
        before = c.call("stats")
        t0 = time.monotonic()
        drain(socks, seconds)
        after = c.call("stats")
        return (after["ticks"] - before["ticks"]) / (time.monotonic() - t0)
    finally:
        stop([proc])


def largest(test, candidates, ok):
    best, trail = 0, []
    for n in candidates:
        value = test(n)
        trail.append((n, value))
        if not ok(value):
            break
        best = n
    return best, trail


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--quick", action="store_true", help="latency only")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    ctx = zmq.Context()
    lat = latency(ctx, args.seconds)
    out = {"machine": machine(), "load": load_average(), "latency_frames": int(lat.size),
           "latency_ms": {"median": float(np.median(lat)) if lat.size else None,
                          "p99": float(np.percentile(lat, 99)) if lat.size else None}}
    if not args.quick:
        g_best, g_trail = largest(lambda n: glove_capacity(ctx, n, args.seconds / 2), (1, 2, 4, 8, 16, 32),
                                  lambda v: v >= 0.9)
        s_best, s_trail = largest(lambda n: scripted_capacity(ctx, n, args.seconds / 2), (1, 4, 8, 16, 32, 64),
                                  lambda v: v >= 54)
        out.update({"glove_actors_120hz": g_best, "glove_trail": g_trail,
                    "scripted_actors_60hz": s_best, "scripted_trail": s_trail})
    ctx.destroy(0)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    m = out["latency_ms"]
    rows = [["latency median (ms)", f"{m['median']:.2f}" if m["median"] is not None else "-", "<= 1",
             verdict(m["median"] or 1e9, 1.0, higher_is_better=False)],
            ["latency p99 (ms)", f"{m['p99']:.2f}" if m["p99"] is not None else "-", "<= 5",
             verdict(m["p99"] or 1e9, 5.0, higher_is_better=False)]]
    if not args.quick:
        rows += [["glove-driven actors at 120 Hz, 16 viewers", out["glove_actors_120hz"], ">= 32",
                  verdict(out["glove_actors_120hz"], 32, higher_is_better=True)],
                 ["scripted actors at 60 Hz, 16 viewers", out["scripted_actors_60hz"], ">= 64",
                  verdict(out["scripted_actors_60hz"], 64, higher_is_better=True)]]
    print(f"# end to end, {machine()}, load {load_average():.1f}, {out['latency_frames']} frames")
    print(format_table(["figure", "value", "target", ""], rows))
    if not args.quick:
        print("glove trail (actors, fraction of 120 Hz kept):", out["glove_trail"])
        print("scripted trail (actors, tick Hz):", out["scripted_trail"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
