"""Glove daemon latency: a report's last byte written on the emulator pty → the frame
received by a subscriber over TCP on 127.0.0.1.

Runs a shipped emulator in this process, `prehension glove` as a real process on its
pty, and a blocking SUB socket here. Each frame is matched to the report it came from
(the newest report written before the frame's ``t_capture_ns``; reports are spaced
1/rate apart, far more than the latency). Prints median, p90, p99 and max, and the
split into daemon time (t_capture → t_send) and transport (t_send → receive).
Target: median ≤ 0.3 ms. Bounded: ``--frames`` frames or ``--timeout`` seconds.

    python benchmarks/glove.py [--device 5dt16|5dt5|cyberglove|text] [--rate 200] [--frames 2000]
"""

from __future__ import annotations

import argparse
import bisect
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import zmq  # noqa: E402

import protocol  # noqa: E402
from glove_daemon.emulators import make_emulator  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="5dt16", choices=("5dt16", "5dt5", "cyberglove", "text"))
    ap.add_argument("--rate", type=float, default=200.0, help="reports per second (default 200)")
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()

    port = free_port()
    # 115200 baud so 200 Hz fits the pacing limit for every device.
    em = make_emulator(args.device, rate=args.rate, baud=115200).start()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    daemon = subprocess.Popen([sys.executable, "-m", "prehension", "glove", "--device", f"{args.device}:{em.port}",
                               "--bind", f"tcp://127.0.0.1:{port}", "--log-level", "warning"],
                              env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"hand/")
    sub.setsockopt(zmq.RCVTIMEO, 2000)
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(f"tcp://127.0.0.1:{port}")
    frames = []
    try:
        deadline = time.monotonic() + args.timeout
        warmup = 50
        while len(frames) < args.frames + warmup and time.monotonic() < deadline:
            try:
                msg = sub.recv_multipart()
            except zmq.Again:
                continue
            t_recv = time.time_ns()
            frames.append((protocol.decode(msg), t_recv))
        frames = frames[warmup:]
    finally:
        daemon.send_signal(signal.SIGTERM)
        try:
            daemon.wait(5)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()
        sub.close()
        ctx.term()
        em.stop()
    sent = list(em.sent)
    firsts = [s.t_first_ns for s in sent]
    lat, daemon_us, transport_us, unmatched = [], [], [], 0
    for hand, t_recv in frames:
        i = bisect.bisect_right(firsts, hand.t_capture_ns) - 1
        if i < 0:
            unmatched += 1
            continue
        lat.append((t_recv - sent[i].t_last_ns) / 1e3)
        daemon_us.append((hand.t_send_ns - hand.t_capture_ns) / 1e3)
        transport_us.append((t_recv - hand.t_send_ns) / 1e3)
    if not lat:
        print("no frames received", file=sys.stderr)
        return 1
    lat_a = np.array(lat)
    print(f"glove latency, {args.device} emulator at {args.rate:g} Hz -> daemon -> SUB on 127.0.0.1 "
          f"({len(lat)} frames, {unmatched} unmatched, {len(sent)} reports sent)")
    print(f"  last byte -> subscriber: median {np.median(lat_a) / 1e3:.3f} ms, p90 {np.percentile(lat_a, 90) / 1e3:.3f} ms, "
          f"p99 {np.percentile(lat_a, 99) / 1e3:.3f} ms, max {lat_a.max() / 1e3:.3f} ms (target median <= 0.3 ms)")
    print(f"  daemon t_capture -> t_send: median {np.median(daemon_us):.0f} us; "
          f"t_send -> received: median {np.median(transport_us):.0f} us")
    print(f"  median/target ratio: {np.median(lat_a) / 300:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
