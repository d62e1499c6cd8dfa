"""The published message types of protocol version 1 (DESIGN.md "Wire contract").

Each type is a frozen, slotted dataclass whose constructor validates and normalises its
fields (numpy arrays become read-only float32 of the documented shape), so a message
that exists is a valid one. ``to_wire()`` gives the msgpack map, ``from_wire(map)``
builds one from a decoded map (unknown keys ignored); :func:`protocol.encode` and
:func:`protocol.decode` add the topic frame and the byte-level limits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from protocol.errors import UnsupportedVersion, ValidationError
from protocol.fields import (
    FrozenMap,
    check_bool,
    check_float,
    check_int_list,
    check_name,
    check_optional_str,
    check_str,
    check_str_list,
    check_uint,
    f4_bytes,
    flag_array,
    float_array,
    freeze,
)

__all__ = [
    "VERSION",
    "Message",
    "Hand",
    "HAND_VALUES",
    "Model",
    "Posture",
    "HandState",
    "SourceFrame",
    "Scene",
    "SceneObject",
    "Event",
    "require",
    "check_version",
]

#: The protocol version this package reads and writes.
VERSION = 1
#: Number of values in a hand frame (DESIGN.md table: 10 flexions, 3 position, 3 angles).
HAND_VALUES = 16

_MISSING = object()


def require(data: Mapping[str, Any], key: str, prefix: str = "") -> Any:
    """``data[key]``, or ValidationError(reason="missing_key")."""
    value = data.get(key, _MISSING)
    if value is _MISSING:
        raise ValidationError("required key missing", reason="missing_key", field=prefix + key)
    return value


def missing_key(exc: KeyError, prefix: str = "") -> ValidationError:
    """The ValidationError for a ``KeyError`` raised by ``data[key]``."""
    return ValidationError("required key missing", reason="missing_key",
                           field=prefix + str(exc.args[0]))


def check_version(data: Mapping[str, Any]) -> None:
    """``v`` must be the integer 1: another int is UnsupportedVersion, anything else
    (missing, str, bool, float) is a ValidationError."""
    v = require(data, "v")
    if type(v) is not int:
        raise ValidationError(f"expected an integer version, got {type(v).__name__}",
                              reason="wrong_type", field="v")
    if v != VERSION:
        raise UnsupportedVersion(f"protocol version {v} is not supported (this reader speaks "
                                 f"{VERSION})", field="v")


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


class Message:
    """Base of every message: equality that understands numpy fields, no hashing."""

    __slots__ = ()
    TYPE: ClassVar[str] = ""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for f in fields(self):  # type: ignore[arg-type]
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
                        and a.shape == b.shape and np.array_equal(a, b)):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    @property
    def topic(self) -> str:
        """The ZeroMQ topic (frame 0) this message is published under."""
        raise NotImplementedError

    def to_wire(self) -> dict[str, Any]:
        """The msgpack map (frame 1) as a plain dict, arrays as f4 ``bytes``."""
        raise NotImplementedError

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Message:
        """Build from a decoded map whose ``v`` and ``type`` were already checked."""
        raise NotImplementedError


@dataclass(frozen=True, slots=True, eq=False)
class Hand(Message):
    """One calibrated glove frame, topic ``hand/<glove>``.

    Fields:
        glove: glove name (topic-safe name, e.g. ``right``).
        session: opaque id, new at every daemon start (any str).
        seq: frame counter, +1 per frame within a session (uint64).
        t_capture_ns: ``time.time_ns()`` when the report's first byte arrived.
        t_send_ns: ``time.time_ns()`` when the frame was handed to the socket.
        tracked: True when the palm values (10..15) come from a tracker.
        values: (16,) float32, read-only: 0..9 finger flexions in degrees (thumb, index,
            middle, ring, pinky; proximal then distal), 10..12 palm position in metres in
            the tracker frame, 13..15 palm azimuth, elevation, roll in degrees (Z-Y-X).
    """

    glove: str
    session: str
    seq: int
    t_capture_ns: int
    t_send_ns: int
    tracked: bool
    values: np.ndarray

    TYPE: ClassVar[str] = "hand"

    def __post_init__(self) -> None:
        check_name(self.glove, "glove")
        check_str(self.session, "session")
        check_uint(self.seq, "seq")
        check_uint(self.t_capture_ns, "t_capture_ns")
        check_uint(self.t_send_ns, "t_send_ns")
        check_bool(self.tracked, "tracked")
        _set(self, "values", float_array(self.values, (HAND_VALUES,), "values"))

    @property
    def topic(self) -> str:
        return "hand/" + self.glove

    def to_wire(self) -> dict[str, Any]:
        return {
            "v": VERSION,
            "type": "hand",
            "glove": self.glove,
            "session": self.session,
            "seq": self.seq,
            "t_capture_ns": self.t_capture_ns,
            "t_send_ns": self.t_send_ns,
            "tracked": self.tracked,
            "values": f4_bytes(self.values),
        }

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Hand:
        try:  # one try block, not seven lookups-and-compares: this is the hot path
            return cls(data["glove"], data["session"], data["seq"], data["t_capture_ns"],
                       data["t_send_ns"], data["tracked"], data["values"])
        except KeyError as exc:
            raise missing_key(exc) from None
