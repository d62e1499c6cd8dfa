"""The command channel (server ROUTER, clients REQ/DEALER): Request and Reply.

A command travels as ONE payload frame after the ZeroMQ envelope (the sockets handle
the envelope; this module sees only the payload bytes). Wire maps (docs/protocol.md):

    request: {"v": 1, "type": "request", "id": any, "cmd": str, <command fields>...}
    reply:   {"v": 1, "type": "reply", "id": same, "ok": true,  "result": {...}}
             {"v": 1, "type": "reply", "id": same, "ok": false,
              "error": {"code": str, "message": str}}

Command fields sit at the top level of the request map, as docs/protocol.md shows them;
:class:`Request` gathers them into ``args``. ``type`` is written by the encoder but
optional when reading (hand-written clients may omit it). Decoding a request checks
only the envelope (``v``, ``id``, ``cmd``, every value finite and bounded); the server
checks each command's own fields.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from prehension.protocol.codec import DEFAULT_MAX_SIZE, pack_map, unpack_map
from prehension.protocol.errors import ProtocolError, ValidationError
from prehension.protocol.fields import MAX_DEPTH, FrozenMap, check_bool, check_str, freeze
from prehension.protocol.messages import VERSION, Record, check_version, missing_key

__all__ = [
    "RESERVED_KEYS",
    "MAX_ID_DEPTH",
    "Request",
    "Reply",
    "ErrorInfo",
    "encode_request",
    "decode_request",
    "encode_reply",
    "decode_reply",
]

#: Top-level request keys that are not command fields: the decoder takes them out of
#: ``args`` and :func:`prehension.protocol.commands.parse_command` ignores them (a whole
#: request map can be parsed as it is, ``type`` included, even strictly).
RESERVED_KEYS = frozenset({"v", "type", "id", "cmd"})
#: An ``id`` is any msgpack value, but a small one: at most this deep.
MAX_ID_DEPTH = 4
_MAX_CMD_LEN = 64
_MISSING = object()


def _check_id(value: Any) -> Any:
    return freeze(value, "id", depth_limit=MAX_ID_DEPTH)


@dataclass(frozen=True, slots=True, eq=False)
class Request(Record):
    """A command: ``id`` (any small msgpack value, echoed in the reply; lists become
    tuples), ``cmd`` (command name, 1..64 chars) and ``args`` (read-only map of the
    command's fields, e.g. ``{"actor": "ann", "object": "cup"}``; nested lists arrive
    as tuples). ``args`` may not use the reserved keys ``v``, ``type``, ``id``, ``cmd``.
    """

    id: Any
    cmd: str
    args: Mapping[str, Any] = field(default_factory=FrozenMap)

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", _check_id(self.id))
        check_str(self.cmd, "cmd")
        if not 0 < len(self.cmd) <= _MAX_CMD_LEN:
            raise ValidationError(f"command name must be 1..{_MAX_CMD_LEN} characters",
                                  reason="bad_name", field="cmd")
        if not isinstance(self.args, Mapping):
            raise ValidationError(f"expected a map, got {type(self.args).__name__}",
                                  reason="wrong_type", field="args")
        clash = RESERVED_KEYS.intersection(self.args)
        if clash:
            raise ValidationError(f"reserved keys in args: {sorted(clash)}",
                                  reason="reserved_key", field="args")
        # The request map itself is one level, so args get one level less.
        object.__setattr__(self, "args", freeze(self.args, "args", depth_limit=MAX_DEPTH - 1))

    def to_wire(self) -> dict[str, Any]:
        return {"v": VERSION, "type": "request", "id": self.id, "cmd": self.cmd, **self.args}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Request:
        try:
            req_id, cmd = data["id"], data["cmd"]
        except KeyError as exc:
            raise missing_key(exc) from None
        args = {k: v for k, v in data.items() if k not in RESERVED_KEYS}
        return cls(req_id, cmd, args)


@dataclass(frozen=True, slots=True, eq=False)
class ErrorInfo(Record):
    """Why a command failed: machine ``code`` (``bad_request``, ``unknown_command``,
    ``unknown_actor``, ``unknown_object``, ``unreachable``, ``busy``,
    ``unsupported_version``, ...) and a one-line human ``message``."""

    code: str
    message: str

    def __post_init__(self) -> None:
        check_str(self.code, "error.code")
        check_str(self.message, "error.message")

    def to_wire(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message}


@dataclass(frozen=True, slots=True, eq=False)
class Reply(Record):
    """The answer to a Request: ``id`` (the request's), ``ok``, and either ``result``
    (read-only map, when ok) or ``error`` (ErrorInfo, when not ok), never both.

    Build with :meth:`success`, :meth:`failure` or :meth:`from_error`.
    """

    id: Any
    ok: bool
    result: Mapping[str, Any] | None = None
    error: ErrorInfo | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", _check_id(self.id))
        check_bool(self.ok, "ok")
        if self.ok:
            if self.error is not None:
                raise ValidationError("a successful reply carries no error",
                                      reason="invalid", field="error")
            result = FrozenMap() if self.result is None else self.result
            if not isinstance(result, Mapping):
                raise ValidationError(f"expected a map, got {type(result).__name__}",
                                      reason="wrong_type", field="result")
            object.__setattr__(self, "result", freeze(result, "result",
                                                      depth_limit=MAX_DEPTH - 1))
        else:
            if self.result is not None:
                raise ValidationError("a failed reply carries no result",
                                      reason="invalid", field="result")
            if not isinstance(self.error, ErrorInfo):
                raise ValidationError("a failed reply needs an error {code, message}",
                                      reason="wrong_type", field="error")

    @classmethod
    def success(cls, id: Any, result: Mapping[str, Any] | None = None) -> Reply:
        return cls(id, True, FrozenMap() if result is None else result)

    @classmethod
    def failure(cls, id: Any, code: str, message: str) -> Reply:
        return cls(id, False, None, ErrorInfo(code, message))

    @classmethod
    def from_error(cls, id: Any, exc: ProtocolError) -> Reply:
        """The reply to a request that failed to decode (``exc.code`` and its text)."""
        return cls.failure(id, exc.code, str(exc))

    def to_wire(self) -> dict[str, Any]:
        out: dict[str, Any] = {"v": VERSION, "type": "reply", "id": self.id, "ok": self.ok}
        if self.ok:
            out["result"] = self.result
        else:
            out["error"] = self.error.to_wire()  # type: ignore[union-attr]
        return out

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Reply:
        try:
            reply_id, ok = data["id"], data["ok"]
            check_bool(ok, "ok")
            if ok:
                return cls(reply_id, True, data["result"])
            error = data["error"]
        except KeyError as exc:
            raise missing_key(exc) from None
        if type(error) is not dict:
            raise ValidationError("expected a map {code, message}", reason="wrong_type",
                                  field="error")
        try:
            info = ErrorInfo(error["code"], error["message"])
        except KeyError as exc:
            raise missing_key(exc, "error.") from None
        return cls(reply_id, False, None, info)


def _check_type(data: Mapping[str, Any], expected: str) -> None:
    typ = data.get("type", _MISSING)
    if typ is not _MISSING and typ != expected:
        shown = repr(typ[:40]) if type(typ) is str else type(typ).__name__
        raise ValidationError(f"expected type {expected!r}, got {shown}",
                              reason="unknown_type", field="type")


def encode_request(request: Request) -> bytes:
    """The payload frame of a request."""
    return pack_map(request.to_wire())


def decode_request(frame: Any, *, max_size: int = DEFAULT_MAX_SIZE) -> Request:
    """Decode a request payload frame (envelope checks only).

    Raises ProtocolError; once the payload is a map, the error's ``request_id`` is the
    request's ``id`` if it had a usable one, so the server can answer on it with
    ``Reply.from_error(exc.request_id, exc)``.
    """
    data = unpack_map(frame, max_size)
    try:
        check_version(data)
        _check_type(data, "request")
        return Request.from_wire(data)
    except ProtocolError as exc:
        try:
            exc.request_id = _check_id(data.get("id"))
        except ProtocolError:
            exc.request_id = None
        raise


def encode_reply(reply: Reply) -> bytes:
    """The payload frame of a reply."""
    return pack_map(reply.to_wire())


def decode_reply(frame: Any, *, max_size: int = DEFAULT_MAX_SIZE) -> Reply:
    """Decode a reply payload frame; raises ProtocolError."""
    data = unpack_map(frame, max_size)
    check_version(data)
    _check_type(data, "reply")
    return Reply.from_wire(data)
