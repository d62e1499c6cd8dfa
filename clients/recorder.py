"""The recorder: subscribe to the server's PUB socket and append every message to a
recording file (protocol/recording.py) until a duration passes or it is told to stop.

The loop waits on the socket with a timeout no longer than the writer's next flush or
fsync deadline, so buffered records reach the kernel within ``flush_interval`` (50 ms)
even when the stream goes quiet: a recorder killed with SIGKILL loses < 100 ms.
Messages are validated with ``protocol.decode`` before they are written (an invalid
one is counted and logged, never recorded); the bytes written are the bytes received.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

from prehension.transport.client_keys import ClientKeys, silence_hint
from prehension.clients.errors import ClientError
from prehension.protocol.recording import RecordingWriter

log = logging.getLogger(__name__)

#: The server's topics (DESIGN.md): subscriptions match by prefix.
TOPICS = (b"model/", b"posture/", b"scene", b"event")


@dataclass
class RecorderStats:
    """What a recording session did: messages written per type, invalid drops, seconds."""

    written: dict[str, int] = field(default_factory=dict)
    invalid: int = 0
    seconds: float = 0.0
    bytes: int = 0

    @property
    def total(self) -> int:
        return sum(self.written.values())

    def to_dict(self) -> dict:
        return {"messages": self.total, "by_type": dict(self.written), "invalid": self.invalid,
                "seconds": round(self.seconds, 3), "bytes": self.bytes}


def open_subscriber(endpoint: str, max_size: int | None = None, keys: ClientKeys | None = None):
    """A zmq SUB socket connected to ``endpoint`` and subscribed to the server's topics
    (:data:`TOPICS`); frames over ``max_size`` (default the protocol's 1 MiB) plus the
    topic are refused by ZeroMQ itself. With ``keys`` the socket is a CURVE client of
    the server (a refused key receives nothing, never an error). Raises ClientError for
    a malformed endpoint, prehension.transport.security.KeysError for unreadable keys."""
    import zmq

    from prehension import protocol

    limit = protocol.DEFAULT_MAX_SIZE if max_size is None else max_size
    sock = zmq.Context.instance().socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVHWM, 100_000)
    sock.setsockopt(zmq.MAXMSGSIZE, limit + 4096)
    for topic in TOPICS:
        sock.setsockopt(zmq.SUBSCRIBE, topic)
    try:
        if keys is not None:
            keys.apply(sock)  # CURVE options apply to connections made after them
        sock.connect(endpoint)
    except zmq.ZMQError as exc:
        sock.close(0)
        raise ClientError(f"cannot connect to {endpoint!r}: {exc.strerror}") from None
    except BaseException:
        sock.close(0)
        raise
    return sock


def record(endpoint: str, path: str, *, duration: float | None = None, overwrite: bool = False,
           should_stop: Callable[[], bool] = lambda: False, flush_interval: float = 0.05,
           fsync_interval: float = 1.0, max_size: int | None = None, keys: ClientKeys | None = None,
           silence_after: float = 5.0) -> RecorderStats:
    """Record ``endpoint`` (``tcp://HOST:PORT``) into a new file ``path``.

    Stops after ``duration`` seconds (None: never) or when ``should_stop()`` is true
    (checked at least every 200 ms). The file is flushed and fsynced on return, even on
    KeyboardInterrupt. ``keys``: connect as a CURVE client. If nothing at all arrives
    within ``silence_after`` seconds, one warning is logged with what to check (a
    refused key sees only silence). Raises RecordingError if the file cannot be
    created or written.
    """
    import zmq

    from prehension import protocol

    limit = protocol.DEFAULT_MAX_SIZE if max_size is None else max_size
    stats = RecorderStats()
    sock = open_subscriber(endpoint, limit, keys)
    try:
        writer = RecordingWriter(path, meta={"source": endpoint, "tool": "prehension record"},
                                 flush_interval=flush_interval, fsync_interval=fsync_interval,
                                 overwrite=overwrite)
    except BaseException:
        sock.close(0)
        raise
    log.info("recording %s into %s", endpoint, path)
    start = time.monotonic()
    end = None if duration is None else start + duration
    poller = zmq.Poller()
    poller.register(sock, zmq.POLLIN)
    warned = False
    try:
        while not should_stop():
            now = time.monotonic()
            if end is not None and now >= end:
                break
            if not warned and now - start >= silence_after and stats.total == 0 and stats.invalid == 0:
                warned = True
                log.warning("nothing received from %s in %g s: %s", endpoint, silence_after, silence_hint(keys))
            waits = [0.2]
            deadline = writer.next_deadline()
            if deadline is not None:
                waits.append(deadline)
            if end is not None:
                waits.append(end - now)
            if poller.poll(max(0.0, min(waits)) * 1000):
                # Drain what is queued, but never past a flush deadline.
                for _ in range(1000):
                    try:
                        frames = sock.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    t_ns = time.time_ns()
                    try:
                        msg = protocol.decode(frames, max_size=limit)
                    except protocol.ProtocolError as exc:
                        stats.invalid += 1
                        if stats.invalid <= 10 or stats.invalid % 1000 == 0:
                            log.warning("dropped an invalid message (%d so far): %s", stats.invalid, exc)
                        continue
                    writer.write(frames[0], frames[1], t_ns)
                    stats.written[msg.TYPE] = stats.written.get(msg.TYPE, 0) + 1
                    if writer.next_deadline() == 0.0:
                        break
            writer.flush_if_due()
    finally:
        stats.seconds = time.monotonic() - start
        try:
            writer.close()
        finally:
            stats.bytes = writer.bytes_written
            sock.close(0)
    return stats
