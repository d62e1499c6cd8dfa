"""The wire contract, version 1: pure encode/decode of ZeroMQ multipart messages (no sockets).

Published messages (PUB/SUB) are ``[topic, payload]`` frames::

    frames = protocol.encode(protocol.Hand(...))   # [b"hand/right", b"\\x89..."]
    msg = protocol.decode(frames)                    # -> Hand, or raises ProtocolError

Every failure is a :class:`ProtocolError` with a machine ``code`` for error replies.
See docs/protocol.md for every type, field, encoding and limit.
"""

from __future__ import annotations

from protocol.codec import (
    DEFAULT_MAX_SIZE,
    MAX_TOPIC_LEN,
    decode,
    decode_map,
    encode,
    stream_unpacker,
)
from protocol.errors import (
    DecodeError,
    MessageTooLarge,
    ProtocolError,
    UnsupportedVersion,
    ValidationError,
)
from protocol.fields import MAX_DEPTH, MAX_NAME_LEN, FrozenMap
from protocol.messages import HAND_VALUES, VERSION, Hand, Message

__all__ = [
    "VERSION",
    "DEFAULT_MAX_SIZE",
    "MAX_TOPIC_LEN",
    "MAX_DEPTH",
    "MAX_NAME_LEN",
    "HAND_VALUES",
    "ProtocolError",
    "DecodeError",
    "ValidationError",
    "UnsupportedVersion",
    "MessageTooLarge",
    "FrozenMap",
    "Message",
    "Hand",
    "encode",
    "decode",
    "decode_map",
    "stream_unpacker",
]
