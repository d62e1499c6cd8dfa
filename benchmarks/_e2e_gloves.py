"""Load generator for ``e2e.py``: one process standing in for N glove daemons.

    python benchmarks/_e2e_gloves.py --gloves N [--rate 120] [--period 4] [--seconds 60]
                                     [--prefix g] [--burst]

For each glove ``<prefix><i>`` it binds its own PUB socket on ``tcp://127.0.0.1:*`` (as
N daemons would: separate endpoints, separate glove names, each its own random
``session``) and publishes ``protocol.Hand`` frames exactly as ``prehension glove
--device sim:?rate=120`` does: the values of frame k are the sim driver's reading of
``prehension.glove_daemon.scripted.reach_grasp_release(k / rate, period)`` (flexion × 1000 raw,
palm position in metres, palm rotation from the angles) through the daemon's own
default calibration for the sim glove (``calibration.frame_bytes``: flexion 0-1000 raw
→ 0-90°, identity tracker transform, so values 10-12 are the position and 13-15 the
angles), ``tracked`` True, ``seq`` +1 per frame, ``t_capture_ns = time.time_ns()`` when
the frame is created and ``t_send_ns`` just before the send, encoded by
``protocol.encode`` and sent with ``send_multipart`` (SNDHWM 8, as the daemon).

The motion is periodic (``period × rate`` frames a cycle, 480 at 4 s and 120 Hz), so
the 64-byte value blocks of one cycle are computed once at start: the per-frame work is
what the daemon does after calibration (build the Hand, encode, send). Glove i runs
``i / N`` of a cycle ahead of glove 0, so the hands do not all grasp at once.

Schedule: every glove at ``rate`` on one clock. By default the N frames of a period are
**staggered** evenly (glove i at ``t0 + k / rate + i / (rate N)``): N independent
daemons have unrelated phases, so their frames reach the server spread over the period,
not in one burst; ``--burst`` sends all N frames of an instant together (the worst case
for the server's poll loop). Like the sim driver, a late frame is sent late, never
skipped, so a generator that cannot keep up shows as lag and a shortfall in frames.

Protocol with ``e2e.py`` (one JSON object a line on stdout):
  - at start: ``{"endpoints": {glove: endpoint}, "sessions": {...}}``;
  - SIGUSR1 starts the measurement window, SIGUSR2 ends it;
  - on exit (SIGTERM, SIGINT or ``--seconds`` elapsed): ``{"frames_sent", "window":
    {"seconds", "frames_due", "frames_sent", "lag_ms": {"median", "p99", "max"},
    "late_frames"}, "cpu_s"}``; ``late_frames`` counts frames sent more than one period
    after their due time. Lag = send time - due time, milliseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import single_core  # noqa: E402

single_core()

import numpy as np  # noqa: E402
import zmq  # noqa: E402

from prehension import protocol  # noqa: E402
from prehension.glove_daemon import profiles  # noqa: E402
from prehension.glove_daemon.calibration import PalmSample, default_calibration, rotation_from_angles  # noqa: E402
from prehension.glove_daemon.scripted import reach_grasp_release  # noqa: E402

#: The daemon's send high-water mark (prehension.glove_daemon.daemon.DEFAULT_SNDHWM).
SNDHWM = 8


def cycle_values(rate: float, period: float) -> list[bytes]:
    """The 64-byte f4 value blocks of one motion cycle, frame k at time k / rate, as the
    daemon computes them for the sim glove (driver reading → default calibration)."""
    frames = max(1, round(rate * period))
    cal = default_calibration(profiles.SIM)
    out = []
    for k in range(frames):
        pose = reach_grasp_release(k / rate, period)
        data, tracked = cal.frame_bytes(pose.flexion * 1000.0,
                                        PalmSample(pose.position, rotation_from_angles(*pose.angles)))
        assert tracked
        out.append(data)
    return out


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gloves", type=int, required=True)
    ap.add_argument("--rate", type=float, default=120.0, help="frames per second per glove")
    ap.add_argument("--period", type=float, default=4.0, help="seconds per reach-grasp-release cycle")
    ap.add_argument("--seconds", type=float, default=60.0, help="hard bound on the run")
    ap.add_argument("--prefix", default="g")
    ap.add_argument("--burst", action="store_true", help="send the N frames of an instant together")
    args = ap.parse_args()
    n, rate = args.gloves, args.rate

    ctx = zmq.Context()
    names = [f"{args.prefix}{i}" for i in range(n)]
    socks, endpoints = [], {}
    for name in names:
        s = ctx.socket(zmq.PUB)
        s.setsockopt(zmq.SNDHWM, SNDHWM)
        s.setsockopt(zmq.LINGER, 0)
        s.bind("tcp://127.0.0.1:*")
        socks.append(s.send_multipart)
        endpoints[name] = s.getsockopt_string(zmq.LAST_ENDPOINT)
    sessions = [uuid.uuid4().hex for _ in names]
    table = cycle_values(rate, args.period)
    cycle = len(table)
    offsets = [(i * cycle) // n for i in range(n)]  # glove i is i/N of a cycle ahead

    state = {"stop": False, "window": None, "marks": []}

    def on_stop(*_):
        state["stop"] = True

    def on_mark(signum, _frame):
        state["marks"].append(time.monotonic())

    signal.signal(signal.SIGTERM, on_stop)
    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGUSR1, on_mark)
    signal.signal(signal.SIGUSR2, on_mark)
    print(json.dumps({"endpoints": endpoints, "sessions": dict(zip(names, sessions))}), flush=True)

    period = 1.0 / rate
    slot = 0.0 if args.burst else period / n
    # (due, lag) of every frame, kept compactly: the window is cut out at the end.
    dues = np.zeros(int(args.seconds * rate * n) + n + 16)
    lags = np.zeros_like(dues)
    sent = 0
    Hand, encode, clock, wall = protocol.Hand, protocol.encode, time.monotonic, time.time_ns
    t0 = clock() + 0.05
    end = t0 + args.seconds
    k = 0
    i = 0
    while not state["stop"]:
        due = t0 + k * period + i * slot
        if due >= end:
            break
        wait = due - clock()
        if wait > 0.0005:
            time.sleep(wait - 0.0003 if wait > 0.001 else wait)  # sleep overshoots ~0.1 ms
            continue
        # One frame for glove i, as the daemon's publish_reading builds it.
        t_capture = wall()
        hand = Hand(names[i], sessions[i], k, t_capture, wall(), True, table[(k + offsets[i]) % cycle])
        socks[i](encode(hand))
        now = clock()
        if sent < dues.size:
            dues[sent] = due
            lags[sent] = now - due
        sent += 1
        i += 1
        if i == n:
            i, k = 0, k + 1
    ctx.destroy(0)

    report = {"gloves": n, "rate_hz": rate, "schedule": "burst" if args.burst else "staggered",
              "frames_sent": sent, "cpu_s": _cpu_s(), "window": None}
    marks = state["marks"]
    if len(marks) >= 2:
        a, b = marks[0], marks[1]
        m = min(sent, dues.size)
        inside = (dues[:m] >= a) & (dues[:m] < b)
        lag_ms = lags[:m][inside] * 1e3
        report["window"] = {
            "seconds": b - a, "frames_due": round((b - a) * rate * n), "frames_sent": int(inside.sum()),
            "lag_ms": {"median": float(np.median(lag_ms)) if lag_ms.size else None,
                       "p99": float(np.percentile(lag_ms, 99)) if lag_ms.size else None,
                       "max": float(lag_ms.max()) if lag_ms.size else None},
            "late_frames": int((lag_ms > period * 1e3).sum())}
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
