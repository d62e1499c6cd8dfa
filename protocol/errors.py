"""The protocol package's exceptions: one root, a few kinds, each with a machine code.

Every failure of :func:`protocol.decode` (and of building a message from bad values)
is a :class:`ProtocolError`. ``code`` is what the server puts in an error reply
(docs/protocol.md, "Errors": ``bad_request``, ``unsupported_version``); ``reason`` is a finer tag for
rejection counters and logs (``too_large``, ``bad_msgpack``, ``missing_key``, ...);
``field`` names the offending key path when there is one (``"values"``,
``"objects[2].pose"``).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ProtocolError",
    "DecodeError",
    "ValidationError",
    "UnsupportedVersion",
    "MessageTooLarge",
    "CommandError",
]


class ProtocolError(Exception):
    """Root of every error raised by the protocol package.

    Attributes:
        code: short machine code for an error reply (``bad_request`` unless a subclass
            says otherwise).
        reason: finer machine tag for counters (e.g. ``non_finite``).
        field: key path of the offending value, or ``None``.
        request_id: for :func:`protocol.decode_request` failures after the payload was
            read as a map: the request's ``id`` when it had a usable one (so the server
            can answer on it), else ``None``.
    """

    code: str = "bad_request"
    default_reason: str = "bad_request"

    def __init__(self, message: str, *, reason: str | None = None, field: str | None = None):
        super().__init__(message)
        self.message = message
        self.reason = reason or self.default_reason
        self.field = field
        self.request_id: Any = None

    def __str__(self) -> str:
        if self.field:
            return f"{self.field}: {self.message}"
        return self.message


class DecodeError(ProtocolError):
    """The frames are not a protocol message at all: wrong frame count, non-ASCII topic,
    bytes that are not msgpack, trailing bytes, a payload that is not a map, msgpack
    limits exceeded."""

    default_reason = "bad_msgpack"


class ValidationError(ProtocolError):
    """The payload is a msgpack map but breaks the contract: missing key, wrong type,
    bool where an int is expected, negative counter, non-finite number, wrong array
    length, unknown ``type``, topic that does not match the content."""

    default_reason = "invalid"


class UnsupportedVersion(ProtocolError):
    """``v`` is an integer this reader does not speak (this package speaks 1)."""

    code = "unsupported_version"
    default_reason = "unsupported_version"


class MessageTooLarge(ProtocolError):
    """A frame is larger than the configured size limit; nothing of it was parsed."""

    default_reason = "too_large"


class CommandError(ProtocolError):
    """A command that cannot be accepted (:mod:`prehension.protocol.commands`): ``code``
    is ``unknown_command`` or ``bad_request``, ``message`` names the field."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code

    def to_error(self) -> dict[str, str]:
        """The reply's ``error`` map: ``{"code": ..., "message": ...}``."""
        return {"code": self.code, "message": self.message}
