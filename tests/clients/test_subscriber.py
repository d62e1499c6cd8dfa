"""The one SUB read loop: transport.sockets (connect, drain) and clients.subscriber (decode, count)."""

from __future__ import annotations

import time

import pytest
import zmq

from prehension import protocol
from prehension.clients.subscriber import Subscriber
from prehension.transport.errors import TransportError
from prehension.transport.sockets import drain, subscriber
from tests.support import samples


@pytest.fixture
def pub():
    sock = zmq.Context.instance().socket(zmq.PUB)
    sock.setsockopt(zmq.LINGER, 0)
    port = sock.bind_to_random_port("tcp://127.0.0.1")
    yield sock, f"tcp://127.0.0.1:{port}"
    sock.close(0)


def _connected(sub: Subscriber, pub_sock) -> None:
    """Publish probes until one arrives (ZeroMQ's slow joiner), then swallow stragglers."""
    end = time.monotonic() + 5
    while not list(sub.messages(0.05)) and time.monotonic() < end:
        pub_sock.send_multipart(protocol.encode(samples.event()))
    list(sub.messages(0.1))


def _collect(sub: Subscriber, want: int) -> list:
    got: list = []
    end = time.monotonic() + 5
    while len(got) < want and time.monotonic() < end:
        got += list(sub.messages(0.05))
    return got


def test_messages_are_decoded_stamped_and_invalid_ones_counted(pub):
    pub_sock, endpoint = pub
    good = protocol.encode(samples.event())
    frames = [good, [b"event", b"not msgpack"], protocol.encode(samples.scene()), [b"hand/right", b"\x80"]]
    with Subscriber(endpoint, topics=(b"event", b"scene", b"hand/")) as sub:
        _connected(sub, pub_sock)
        received, invalid = sub.received, sub.invalid
        before = time.time_ns()
        for f in frames:
            pub_sock.send_multipart(f)
        got = _collect(sub, 4)
        assert [type(g.message).__name__ for g in got] == ["Event", "DecodeError", "Scene", "ValidationError"]
        assert got[0].message == samples.event() and got[0].frames == good
        assert all(before <= g.t_ns <= time.time_ns() for g in got)
        assert (sub.received - received, sub.invalid - invalid) == (4, 2)
        assert list(sub.messages(0.0)) == []  # nothing queued, no wait


def test_topics_filter_and_drain_stops_at_its_limit(pub):
    pub_sock, endpoint = pub
    sock = subscriber(endpoint, [b"event"])
    try:
        end = time.monotonic() + 5
        while not sock.poll(20) and time.monotonic() < end:
            pub_sock.send_multipart(protocol.encode(samples.event()))
        list(drain(sock))
        for _ in range(5):
            pub_sock.send_multipart(protocol.encode(samples.scene()))  # not subscribed
            pub_sock.send_multipart(protocol.encode(samples.event()))
        time.sleep(0.2)
        assert len(list(drain(sock, 3))) == 3
        rest = list(drain(sock))
        assert len(rest) == 2 and all(f[0] == b"event" for f in rest)
    finally:
        sock.close(0)


def test_a_bad_endpoint_is_a_transport_error():
    with pytest.raises(TransportError, match="cannot connect to 'nowhere'"):
        Subscriber("nowhere")
