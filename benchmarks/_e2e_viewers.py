"""Viewer process for ``e2e.py``: V subscribers of a motion server's posture stream.

    python benchmarks/_e2e_viewers.py --pub ENDPOINT [--viewers 16] [--seconds 60]

Opens V SUB sockets (each its own TCP connection, as V viewer programs would),
subscribed to ``posture/``, plus one extra SUB to ``event`` (not a viewer: it counts
the server's events, e.g. ``grasped``, ``released``, ``glove_stale``). It counts, per
viewer, the postures and those that carry a ``source`` (driven by a glove frame).

To keep its own cost low (on the 2-core box it shares the CPU with the server; a
message costs about 4 µs of this process's CPU, libzmq's I/O thread included, so 16
viewers of 6,000 postures/s take ~0.4 core) only viewer 0 decodes.

- Viewer 0 is polled and read at once (its latency carries no batching delay). Every
  sourced posture is decoded by ``protocol.decode``: latency ``now -
  source.t_capture_ns`` and ``now - t_ns`` (the server's stamp, taken just before it
  encodes), the right hand's phases (approach, contact, holding: the workload really
  grasps), gaps in each glove's ``source.seq`` (glove frames that never became a
  posture viewer 0 saw: the server keeps only the newest frame per glove when it lags).
- Every viewer tells sourced from unsourced by the payload's bytes: the wire map holds
  ``"source": nil`` (msgpack ``a6 'source' c0``) for an unsourced posture and a map for
  a sourced one. Viewer 0 also decodes one unsourced posture in 16 and reports how often
  the byte test and the decoded ``source`` disagree (``cheap_check_mismatch``, 0
  expected): the shortcut is checked on the real stream.
- Viewers 1.. are drained every ``--batch-ms`` (2 ms), after one ``poll(0)`` of them
  all (a ``recv`` on an empty socket raises ``zmq.Again``, ~3.5 µs). Each message is
  read by two ``recv_into(NOBLOCK)`` calls (topic, payload) into preallocated buffers:
  on 2.7 kB postures, measured here at ~1.8 µs a message against ~2.4 µs for two
  ``recv``, ~6 µs for ``recv_multipart`` and ~8 µs for ``recv_multipart(copy=False)``
  (at this size a copy is cheaper than a zmq.Frame).

Protocol with ``e2e.py``: prints ``{"ready": true}`` once the sockets exist; SIGUSR1
starts the measurement window, SIGUSR2 ends it and makes it print its report (one JSON
line) and exit; SIGTERM/SIGINT or ``--seconds`` end it too (report with no window).
Only messages received inside the window are counted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import single_core  # noqa: E402

single_core()

import numpy as np  # noqa: E402
import zmq  # noqa: E402

from prehension import protocol  # noqa: E402

_KEY = b"\xa6source"
_NIL = 0xC0


def sourced(payload: bytes) -> bool:
    """True when the posture payload's ``source`` is not nil (cheap: a byte search)."""
    at = payload.rfind(_KEY)
    return at >= 0 and payload[at + len(_KEY)] != _NIL


def sourced_in(buf: bytearray, size: int) -> bool:
    """:func:`sourced` for a payload of ``size`` bytes received into ``buf``."""
    at = buf.rfind(_KEY, 0, min(size, len(buf)))
    return 0 <= at < size - len(_KEY) and buf[at + len(_KEY)] != _NIL


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pub", required=True, help="the server's PUB endpoint")
    ap.add_argument("--viewers", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=60.0, help="hard bound on the run")
    ap.add_argument("--rcvhwm", type=int, default=1000)
    ap.add_argument("--batch-ms", type=float, default=2.0,
                    help="viewers 1.. are drained every this many milliseconds")
    args = ap.parse_args()

    ctx = zmq.Context()
    socks = []
    for _ in range(args.viewers):
        s = ctx.socket(zmq.SUB)
        s.setsockopt(zmq.SUBSCRIBE, b"posture/")
        s.setsockopt(zmq.RCVHWM, args.rcvhwm)
        s.setsockopt(zmq.LINGER, 0)
        s.connect(args.pub)
        socks.append(s)
    events_sock = ctx.socket(zmq.SUB)
    events_sock.setsockopt(zmq.SUBSCRIBE, b"event")
    events_sock.setsockopt(zmq.LINGER, 0)
    events_sock.connect(args.pub)
    # Viewer 0 (and the event socket) are polled and read at once, so its latency
    # figures carry no batching delay; the others are drained every --batch-ms without
    # a poll (one wake-up then reads many messages: a wake-up per message costs more
    # than the message).
    poller = zmq.Poller()
    poller.register(socks[0], zmq.POLLIN)
    poller.register(events_sock, zmq.POLLIN)
    others = zmq.Poller()  # polled without waiting at each batch: an empty socket's recv raises, and that costs
    for s in socks[1:]:
        others.register(s, zmq.POLLIN)
    index = {s: i for i, s in enumerate(socks)}

    state = {"on": False, "done": False, "t": [None, None]}

    def on_start(*_):
        state["on"] = True
        state["t"][0] = time.monotonic()

    def on_end(*_):
        state["on"] = False
        state["done"] = True
        state["t"][1] = time.monotonic()

    signal.signal(signal.SIGUSR1, on_start)
    signal.signal(signal.SIGUSR2, on_end)
    signal.signal(signal.SIGTERM, on_end)
    signal.signal(signal.SIGINT, on_end)
    print(json.dumps({"ready": True}), flush=True)

    v = len(socks)
    total, with_source = [0] * v, [0] * v
    lat_capture, lat_publish = [], []
    phases: dict[str, int] = {}
    last_seq: dict[str, int] = {}
    seq_gaps = 0
    decode_errors = 0
    events: dict[str, int] = {}
    stale_gloves: set[str] = set()
    cpu0 = None
    end = time.monotonic() + args.seconds
    recv, decode, again, clock, wall = zmq.NOBLOCK, protocol.decode, zmq.Again, time.monotonic, time.time_ns
    batch = args.batch_ms / 1000.0
    # viewers 1.. read into these (recv_into: no bytes object allocated per message)
    topic_buf, payload_buf = bytearray(256), bytearray(protocol.DEFAULT_MAX_SIZE)
    next_batch = clock() + batch
    unsourced_seen = 0
    mismatch = 0
    while not state["done"] and clock() < end:
        try:
            # whole milliseconds, rounded up: zmq's poll would truncate 0.7 ms to 0 and spin
            ready = poller.poll(max(0, math.ceil((next_batch - clock()) * 1000.0)))
        except zmq.ZMQError:  # a signal during the poll
            continue
        on = state["on"]
        if on and cpu0 is None:
            cpu0 = os.times()
        for s, _ in ready:
            if s is events_sock:
                while True:
                    try:
                        frames = s.recv_multipart(recv)
                    except again:
                        break
                    if not on:
                        continue
                    try:
                        ev = decode(frames)
                    except protocol.ProtocolError:
                        decode_errors += 1
                        continue
                    events[ev.kind] = events.get(ev.kind, 0) + 1
                    if ev.kind == "glove_stale":
                        stale_gloves.add(str(ev.details.get("glove")))
                continue
            r = s.recv
            while True:  # viewer 0: every sourced posture fully decoded
                try:
                    topic = r(recv)
                    payload = r(recv)  # the second frame of a message arrives with the first
                except again:  # ~3.5 µs once per wake-up; EVENTS before each recv costs 1.7 µs a message
                    break
                if not on:
                    continue
                now = wall()
                total[0] += 1
                cheap = sourced(payload)
                if not cheap:
                    unsourced_seen += 1
                    if unsourced_seen % 16:
                        continue
                    # one unsourced posture in 16 is decoded too: checks the byte test
                try:
                    msg = decode([topic, payload])
                except protocol.ProtocolError:
                    decode_errors += 1
                    continue
                src = msg.source
                if (src is not None) != cheap:
                    mismatch += 1
                if src is None:
                    continue
                with_source[0] += 1
                lat_capture.append(now - src.t_capture_ns)
                lat_publish.append(now - msg.t_ns)
                hand = msg.hands.get("right")
                if hand is not None:
                    phases[hand.phase] = phases.get(hand.phase, 0) + 1
                prev = last_seq.get(src.glove)
                if prev is not None and src.seq > prev + 1:
                    seq_gaps += src.seq - prev - 1
                last_seq[src.glove] = src.seq
        if clock() < next_batch:
            continue
        next_batch = clock() + batch
        for s, _ in others.poll(0):  # the other viewers: count, and the byte test for a source
            i = index[s]
            r = s.recv_into
            n = m = 0
            while True:
                try:
                    r(topic_buf, flags=recv)
                    size = r(payload_buf, flags=recv)
                except again:
                    break
                n += 1
                if sourced_in(payload_buf, size):
                    m += 1
            if on:
                total[i] += n
                with_source[i] += m
    t_a, t_b = state["t"]
    cpu1 = os.times()
    ctx.destroy(0)

    def pct(values: list[int]) -> dict:
        if not values:
            return {"median": None, "p99": None}
        ms = np.asarray(values, dtype=float) / 1e6
        return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}

    window = None if t_a is None or t_b is None else t_b - t_a
    report = {
        "viewers": v, "window_s": window, "postures": total, "sourced": with_source,
        "viewer0": {"latency_capture_ms": pct(lat_capture), "latency_publish_ms": pct(lat_publish),
                    "cheap_check_mismatch": mismatch,
                    "right_hand_phases": phases, "gloves_seen": len(last_seq), "source_seq_gaps": seq_gaps,
                    "decode_errors": decode_errors},
        "events": events, "stale_gloves": sorted(stale_gloves),
        "cpu_s_window": None if cpu0 is None else (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system),
    }
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
