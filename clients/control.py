"""The control client: turn ``--field value`` pairs into a command, send it to the
server's ROUTER socket over a REQ socket, and wait (bounded) for the reply.

Field values: ``--name ann`` is the string ``"ann"``; anything that parses as JSON is
taken as JSON (``--height 1.8`` a number, ``--position '[1, 0, 0]'`` a list,
``--wait true`` a bool, ``--params '{"radius": 0.03}'`` a map, ``--name '"123"'`` the
string "123"); a flag followed by another flag or by nothing is ``true``
(``--wait``); ``@PATH`` reads the text of a file (``--scenario @demo.toml``).
Dashes in field names become underscores (``--hand-length`` is ``hand_length``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from prehension.clients.errors import ClientError
from prehension.transport.client_keys import ClientKeys, silence_hint

log = logging.getLogger(__name__)

__all__ = ["ControlError", "NoReply", "parse_field_args", "send_request", "jsonable"]


class ControlError(ClientError):
    """Bad ``--field value`` arguments (the CLI turns it into exit status 2)."""


class NoReply(ClientError):
    """The server did not answer within the timeout, or answered something that is not
    a reply to our request."""


def parse_field_args(tokens: list[str]) -> dict[str, Any]:
    """``["--name", "ann", "--position", "[1,0,0]", "--wait"]`` -> a field map (see the
    module docstring). Raises ControlError for a stray value or a repeated field."""
    fields: dict[str, Any] = {}
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if not tok.startswith("--") or len(tok) == 2:
            raise ControlError(f"expected --FIELD VALUE, got {tok!r}")
        key, eq, inline = tok[2:].partition("=")
        key = key.replace("-", "_")
        if eq:
            raw: str | None = inline
            i += 1
        elif i + 1 < len(tokens) and not _is_flag(tokens[i + 1]):
            raw = tokens[i + 1]
            i += 2
        else:
            raw = None
            i += 1
        if key in fields:
            raise ControlError(f"field --{key} given twice")
        fields[key] = True if raw is None else parse_value(raw)
    return fields


def _is_flag(token: str) -> bool:
    # "--x" is a flag; "-1" or "-0.5" is a negative number
    return token.startswith("--") and len(token) > 2


def parse_value(raw: str) -> Any:
    """One field value: ``@PATH`` file text, else JSON, else the string itself."""
    if raw.startswith("@") and len(raw) > 1:
        path = Path(raw[1:])
        try:
            return path.read_text()
        except OSError as exc:
            raise ControlError(f"cannot read {path}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise ControlError(f"{path} is not UTF-8 text") from None
    try:
        return json.loads(raw)
    except ValueError:
        return raw


def send_request(endpoint: str, payload: bytes, request_id: Any, timeout: float,
                 keys: ClientKeys | None = None):
    """Send one request payload over a REQ socket and return the decoded Reply.

    ``keys``: connect as a CURVE client (a refused key is never answered: the request
    does not reach the server). Raises NoReply when nothing comes back within
    ``timeout`` seconds (its message says what to check about keys), or when the answer
    is not a valid reply with our ``request_id``; prehension.transport.security.KeysError for
    unreadable keys.
    """
    import zmq

    from prehension import protocol

    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.MAXMSGSIZE, protocol.DEFAULT_MAX_SIZE + 1024)
    try:
        if keys is not None:
            keys.apply(sock)  # before connect: options apply to later connections
        try:
            sock.connect(endpoint)
        except zmq.ZMQError as exc:
            raise ControlError(f"cannot connect to {endpoint!r}: {exc.strerror}") from None
        sock.send(payload)
        if not sock.poll(int(timeout * 1000), zmq.POLLIN):
            raise NoReply(f"no answer from {endpoint} within {timeout:g} s: {silence_hint(keys)}")
        frames = sock.recv_multipart()
    finally:
        sock.close(0)
    if len(frames) != 1:
        raise NoReply(f"expected one reply frame, got {len(frames)}")
    try:
        reply = protocol.decode_reply(frames[0])
    except protocol.ProtocolError as exc:
        raise NoReply(f"the answer is not a valid reply: {exc}") from None
    if reply.id != request_id:
        raise NoReply(f"the reply's id {reply.id!r} is not our request's {request_id!r}")
    return reply


def jsonable(value: Any) -> Any:
    """A reply's values made JSON-able: bytes as hex strings, tuples as lists."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).hex()
    return value
