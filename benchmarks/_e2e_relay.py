"""A stand-in motion server that does no motion work, to measure ``e2e.py``'s own ceiling.

    python benchmarks/_e2e_relay.py --bind-pub EP --bind-cmd EP [--rate 60] [--seconds 300]

``e2e.py --ceiling`` runs its glove-driven part against this instead of ``prehension
server``: the same generator, the same viewers, the same commands, but each glove frame
only becomes a pre-built posture (a real ``protocol.Posture`` of a rest actor, encoded
once; per frame only ``seq``, ``t_ns`` and ``source`` change, then ``prehension.protocol.codec.pack_map``), and
a tick publishes an unsourced posture of an actor no glove frame moved for a second, as
the server does (it sends postures of actors that changed). So the
largest N it passes is what the harness itself can drive and count on this box: if the
real server's figure is far below it, the server is the bottleneck, not the harness.

Commands: ``ping``, ``add_actor``, ``add_object``, ``attach_glove``, ``stats`` (the
fields ``e2e.py`` reads); anything else gets a ``bad_request`` reply. Bounded by
``--seconds``; SIGTERM stops it.
"""

from __future__ import annotations

import argparse
import collections
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import single_core  # noqa: E402

single_core()

import zmq  # noqa: E402

from prehension import protocol  # noqa: E402
from prehension.protocol.codec import pack_map  # noqa: E402


def template() -> dict:
    """The wire map of a real posture (rest actor), to be re-packed per message."""
    from prehension.protocol.commands import parse_command
    from prehension.server.scene import Scene

    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "a0"}))
    return s.posture_message("a0", time.time_ns()).to_wire()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bind-pub", required=True)
    ap.add_argument("--bind-cmd", required=True)
    ap.add_argument("--rate", type=float, default=60.0)
    ap.add_argument("--seconds", type=float, default=300.0)
    args = ap.parse_args()

    wire = template()
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.SNDHWM, 1000)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind(args.bind_pub)
    router = ctx.socket(zmq.ROUTER)
    router.setsockopt(zmq.LINGER, 0)
    router.bind(args.bind_cmd)
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"hand/")
    sub.setsockopt(zmq.RCVHWM, 1000)
    sub.setsockopt(zmq.LINGER, 0)
    poller = zmq.Poller()
    poller.register(router, zmq.POLLIN)
    poller.register(sub, zmq.POLLIN)

    actors: dict[str, int] = {}  # name -> seq
    glove_actor: dict[str, str] = {}
    counts: collections.Counter = collections.Counter()
    started = time.monotonic()
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))

    last_sent: dict[str, float] = {}

    def publish(actor: str, source) -> None:
        actors[actor] += 1
        wire["actor"], wire["seq"], wire["t_ns"], wire["source"] = actor, actors[actor], time.time_ns(), source
        pub.send_multipart([b"posture/" + actor.encode(), pack_map(wire)], zmq.NOBLOCK)
        counts["postures_out"] += 1
        last_sent[actor] = time.monotonic()

    def handle(req: protocol.Request) -> protocol.Reply:
        a = req.args
        if req.cmd == "ping":
            return protocol.Reply.success(req.id, {"pong": True})
        if req.cmd == "add_actor":
            actors[a["name"]] = 0
            return protocol.Reply.success(req.id, {"actor": a["name"]})
        if req.cmd == "add_object":
            return protocol.Reply.success(req.id, {"object": a["name"]})
        if req.cmd == "attach_glove":
            sub.connect(a["endpoint"])
            glove_actor[a["glove"]] = a["actor"]
            return protocol.Reply.success(req.id, {"attached": {"glove": a["glove"], "actor": a["actor"]}})
        if req.cmd == "stats":
            return protocol.Reply.success(req.id, {
                "uptime_s": time.monotonic() - started, "ticks": counts["ticks"], "ticks_skipped": 0,
                "tick_ms_mean": 0.0, "frames_in": counts["frames_in"], "postures_out": counts["postures_out"],
                "messages_out": counts["postures_out"], "drops": {}, "latency_capture_to_publish_ms": {},
                "gloves": {}})
        return protocol.Reply.failure(req.id, "bad_request", f"the relay does not do {req.cmd}")

    period = 1.0 / args.rate
    next_tick = time.monotonic()
    end = started + args.seconds
    while not stop[0] and time.monotonic() < end:
        events = dict(poller.poll(max(0, int((next_tick - time.monotonic()) * 1000))))
        if router in events:
            while True:
                try:
                    frames = router.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                reply = handle(protocol.decode_request(frames[-1]))
                router.send_multipart([*frames[:-1], protocol.encode_reply(reply)])
        if sub in events:
            while True:
                try:
                    frames = sub.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                counts["frames_in"] += 1
                hand = protocol.decode(frames)
                actor = glove_actor.get(hand.glove)
                if actor is not None:
                    publish(actor, {"glove": hand.glove, "seq": hand.seq, "t_capture_ns": hand.t_capture_ns})
        if time.monotonic() >= next_tick:
            now = time.monotonic()
            for actor in actors:  # as the server: only what changed, a still actor once a second
                if now - last_sent.get(actor, -1e9) >= 1.0:
                    publish(actor, None)
            counts["ticks"] += 1
            next_tick += period
            if time.monotonic() - next_tick > 5 * period:
                next_tick = time.monotonic() + period
    ctx.destroy(0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
