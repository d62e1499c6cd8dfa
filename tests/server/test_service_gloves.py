"""The service's glove path, in process, over real ZeroMQ TCP sockets on 127.0.0.1: a
lagging loop uses the newest frame of each glove and counts the ones it skipped, and a
tick does not send again the posture a glove frame just sent."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zmq

from prehension import protocol
from prehension.server.engine import POSTURE_EVERY_S
from prehension.server.service import MotionServer
from prehension.server.warm_up import warm_up


def _recv_all(sub, seconds=0.5):
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        if sub.poll(50):
            while True:
                try:
                    out.append(protocol.decode(sub.recv_multipart(zmq.NOBLOCK)))
                except zmq.Again:
                    break
    return out


@pytest.fixture
def rig():
    ctx = zmq.Context()
    glove = ctx.socket(zmq.PUB)
    glove.setsockopt(zmq.LINGER, 0)
    port = glove.bind_to_random_port("tcp://127.0.0.1")
    srv = MotionServer(bind_pub="tcp://127.0.0.1:0", bind_cmd="tcp://127.0.0.1:0", context=ctx,
                       gloves={"g0": f"tcp://127.0.0.1:{port}"})
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"posture/")
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(srv.pub_endpoint)
    assert srv.handle(protocol.Request(1, "add_actor", {"name": "ann"})).ok
    assert srv.handle(protocol.Request(2, "attach_glove", {"actor": "ann", "side": "right", "glove": "g0"})).ok
    time.sleep(0.3)  # both subscriptions reach their publishers
    yield srv, glove, sub
    srv.close()
    for s in (glove, sub):
        s.close(0)
    ctx.term()


def _frame(seq: int) -> list[bytes]:
    values = np.zeros(16, np.float32)
    values[10:13] = (0.35, -0.2, 1.0)  # a palm in front of the actor
    return protocol.encode(protocol.Hand("g0", "s1", seq, time.time_ns(), time.time_ns(), True, values))


def test_a_lagging_loop_uses_the_newest_frame_and_counts_the_rest(rig):
    srv, glove, sub = rig
    for seq in range(5):
        glove.send_multipart(_frame(seq))
    assert srv.sub.poll(5000)
    time.sleep(0.5)  # all five wait in the queue, as for a loop that fell behind
    srv._drain_gloves()
    assert srv.counts["glove_frames_in"] == 5
    assert srv.stats()["frames_superseded"] == 4 and srv.stats()["drops_total"] == 0
    sourced = [m for m in _recv_all(sub) if m.source is not None]
    assert [m.source.seq for m in sourced] == [4]


def test_a_tick_does_not_resend_what_a_glove_frame_just_sent(rig):
    srv, glove, sub = rig
    srv.tick(1 / 60)  # the actor's first posture
    glove.send_multipart(_frame(0))
    deadline = time.monotonic() + 5
    while srv.counts["glove_frames_in"] < 1 and time.monotonic() < deadline:
        if srv.sub.poll(100):
            srv._drain_gloves()
    for _ in range(5):
        srv.tick(1 / 60)
    got = _recv_all(sub)
    sourced = [m for m in got if m.source is not None]
    assert len(sourced) == 1
    after = [m for m in got if m.seq > sourced[0].seq]
    assert after == [], "ticks re-sent a posture that had not changed"
    time.sleep(POSTURE_EVERY_S + 0.05)
    srv.tick(1 / 60)  # ... but once a second it goes out again, for viewers that joined since
    again = _recv_all(sub)
    assert [m.source for m in again] == [None] and again[0].seq == sourced[0].seq + 1


def test_attach_glove_sets_the_fl3_coupling(rig):
    srv, glove, sub = rig
    r = srv.handle(protocol.Request(3, "attach_glove", {"actor": "ann", "side": "right", "glove": "g0",
                                                        "fl3_per_fl2": 0.0}))
    assert r.ok and r.result["attached"]["fl3_per_fl2"] == 0.0
    values = np.zeros(16, np.float32)
    values[:10] = 90.0  # a fist
    values[10:13] = (0.35, -0.2, 1.0)
    glove.send_multipart(protocol.encode(protocol.Hand("g0", "s2", 0, time.time_ns(), time.time_ns(), True, values)))
    deadline = time.monotonic() + 5
    while srv.counts["glove_frames_in"] < 1 and time.monotonic() < deadline:
        if srv.sub.poll(100):
            srv._drain_gloves()
    a = srv.scene.actors["ann"]
    assert a.q[a.model.dof("r_index_fl2")] < -30  # the fingers closed (free space)...
    assert a.q[a.model.dof("r_index_fl3")] == 0.0  # ... but fl3 stays straight with the ratio 0
    for bad in (-0.1, 2.0, "x"):
        r = srv.handle(protocol.Request(4, "attach_glove", {"actor": "ann", "side": "right", "glove": "g0",
                                                            "fl3_per_fl2": bad}))
        assert not r.ok and r.error.code == "bad_request", bad


def test_frames_of_several_gloves_read_at_once_go_out_together_in_order():
    """A drain that finds frames of two gloves (a busy loop) sends both postures at its
    end, in the order it handled the frames, and counts their latency to that moment."""
    ctx = zmq.Context()
    gloves = [ctx.socket(zmq.PUB) for _ in range(2)]
    ports = []
    for g in gloves:
        g.setsockopt(zmq.LINGER, 0)
        ports.append(g.bind_to_random_port("tcp://127.0.0.1"))
    srv = MotionServer(bind_pub="tcp://127.0.0.1:0", bind_cmd="tcp://127.0.0.1:0", context=ctx,
                       gloves={f"g{i}": f"tcp://127.0.0.1:{p}" for i, p in enumerate(ports)})
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"posture/")
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(srv.pub_endpoint)
    try:
        for i, name in enumerate(("ann", "bob")):
            assert srv.handle(protocol.Request(1, "add_actor", {"name": name, "position": [0.0, 1.5 * i, 0.0]})).ok
            assert srv.handle(protocol.Request(2, "attach_glove", {"actor": name, "side": "right",
                                                                    "glove": f"g{i}"})).ok
        time.sleep(0.3)  # subscriptions reach their publishers
        values = np.zeros(16, np.float32)
        values[10:13] = (0.35, -0.2, 1.0)
        for i, g in enumerate(gloves):
            g.send_multipart(protocol.encode(protocol.Hand(f"g{i}", "s1", 0, time.time_ns(), time.time_ns(),
                                                           True, values)))
        deadline = time.monotonic() + 5
        while not srv.sub.poll(10) and time.monotonic() < deadline:
            pass
        time.sleep(0.2)  # both frames queued at the server
        before_lat, before_out = len(srv.latency_ns), srv.counts["postures_out"]
        order = []
        handle, send = srv._glove_frame, srv._send_frames
        srv._glove_frame = lambda msg, now: (order.append("frame"), handle(msg, now))
        srv._send_frames = lambda topic, payload: (order.append("send"), send(topic, payload))
        srv._drain_gloves()
        assert order == ["frame", "frame", "send", "send"]  # both handled, then both sent
        assert srv.engine.outbox == [] and srv.engine.captures == []
        assert srv.counts["postures_out"] - before_out == 2
        assert len(srv.latency_ns) - before_lat == 2
        got = [m for m in _recv_all(sub) if m.source is not None]
        assert [(m.actor, m.source.glove) for m in got] == [("ann", "g0"), ("bob", "g1")]
    finally:
        srv.close()
        for s in (*gloves, sub):
            s.close(0)
        ctx.term()


def test_warm_up_compiles_every_kernel_a_real_glove_frame_runs():
    """After ``warm_up`` a glove frame as the service gets it (a decoded Hand: read-only
    float32 values) and a scripted grasp add no compiled specialization to any kernel:
    on a machine with no numba cache yet, one left out compiles inside the running loop
    (seconds, glove frames waiting)."""
    from numba.core.registry import CPUDispatcher

    from prehension.protocol.commands import parse_command
    from prehension.server.kernels import fk as fk_kernel
    from prehension.server.kernels import hand as hand_kernel
    from prehension.server.kernels import ik as ik_kernel
    from prehension.server.kernels import live as live_kernel
    from prehension.server.kernels import primitives as primitive_kernel
    from prehension.server.live.mapping import GloveMapping
    from prehension.server.scene import Scene

    warm_up()
    kernels = [k for m in (fk_kernel, hand_kernel, ik_kernel, live_kernel, primitive_kernel)
               for k in vars(m).values() if isinstance(k, CPUDispatcher)]
    before = {k.__name__: len(k.signatures) for k in kernels}
    glove = Scene()
    glove.apply(parse_command("add_actor", {"name": "ann"}))
    values = np.zeros(16, np.float32)
    values[10:13] = (0.35, -0.2, 1.0)
    hand = protocol.decode(protocol.encode(protocol.Hand("g0", "s1", 0, time.time_ns(), time.time_ns(), True, values)))
    glove.drive_glove("ann", "right", hand.values, GloveMapping())
    scripted = Scene()
    scripted.apply(parse_command("add_actor", {"name": "bob"}))
    scripted.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.04},
                                                "position": [0.45, -0.25, 1.0]}))
    scripted.apply(parse_command("grasp", {"actor": "bob", "object": "ball", "duration": 0.1}))
    for _ in range(20):
        scripted.step(0.05)
    assert scripted.holders("ball") == [("bob", "right")]
    assert {k.__name__: len(k.signatures) for k in kernels} == before
