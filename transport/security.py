"""CurveZMQ for every role: the one place that knows about keys and ZAP.

A keys directory (made by ``prehension keys generate DIR``, see docs/security.md)::

    DIR/server.key           the motion server's public key (copy to every host)
    DIR/server.key_secret    the motion server's key pair (server host only)
    DIR/<name>.key           public key of identity <name> (glove, viewer, ctl, ...)
    DIR/<name>.key_secret    key pair of <name> (only on the host that runs it)
    DIR/clients/<name>.key   public keys allowed to connect (to the server and daemons)

Who is the CURVE server: whoever binds. The motion server binds its PUB and ROUTER
(identity ``server``, allows ``clients/*.key``); a glove daemon binds its PUB
(identity ``glove`` by default, allows ``server.key`` and ``clients/*.key``). Whoever
connects is a CURVE client with its own key pair and the binder's public key; the
motion server connects to daemons with its ``server`` key pair.

A client whose key is not allowed fails the ZAP handshake: ZeroMQ never delivers a
single message from it, nor to it, so a SUB receives nothing and a REQ's request
never reaches the ROUTER (the client sees only a silent socket).

Only this module imports ``zmq.auth``; sockets come from the caller. Errors are
:class:`KeysError` (a missing directory or file, a file without a key).
"""

from __future__ import annotations

import ipaddress
import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from prehension.transport.errors import BindError, KeysError

log = logging.getLogger(__name__)

SERVER_IDENTITY = "server"
DAEMON_IDENTITY = "glove"
CLIENT_IDENTITY = "client"
ALLOWED_DIR = "clients"
#: ZAP domain for every CURVE server socket (one authenticator per context serves it).
ZAP_DOMAIN = "*"

__all__ = ["KeysError", "KeyPair", "Keys", "load_keys", "generate_keys", "curve_server", "curve_client",
           "stop_authenticator", "SERVER_IDENTITY", "DAEMON_IDENTITY", "CLIENT_IDENTITY", "ALLOWED_DIR"]


@dataclass(frozen=True)
class KeyPair:
    """Z85-encoded CurveZMQ keys (40 ASCII bytes each); ``secret`` is None for a public-only file."""

    public: bytes
    secret: bytes | None


def _read_key(path: Path, need_secret: bool) -> KeyPair:
    import zmq.auth

    try:
        public, secret = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as exc:
        raise KeysError(f"cannot read key {path}: {exc}") from None
    if len(public) != 40 or (secret is not None and len(secret) != 40):
        raise KeysError(f"{path}: not a CurveZMQ key (want 40 Z85 characters)")
    if need_secret and secret is None:
        raise KeysError(f"{path}: no secret key in it (want the .key_secret file)")
    return KeyPair(public, secret)


@dataclass(frozen=True)
class Keys:
    """A keys directory. Files are read when asked for, so a host holds only what it uses."""

    directory: Path

    def pair(self, name: str) -> KeyPair:
        """Own key pair of identity ``name`` (``DIR/<name>.key_secret``)."""
        return _read_key(self.directory / f"{name}.key_secret", need_secret=True)

    def public(self, name: str) -> bytes:
        """Public key of identity ``name`` (``DIR/<name>.key``, else its ``.key_secret``)."""
        path = self.directory / f"{name}.key"
        if not path.exists() and (self.directory / f"{name}.key_secret").exists():
            path = self.directory / f"{name}.key_secret"
        return _read_key(path, need_secret=False).public

    def allowed(self, *extra_identities: str) -> frozenset[bytes]:
        """Public keys in ``DIR/clients/`` plus those of ``extra_identities`` that exist."""
        folder = self.directory / ALLOWED_DIR
        keys = {_read_key(p, need_secret=False).public for p in sorted(folder.glob("*.key"))} \
            if folder.is_dir() else set()
        for name in extra_identities:
            if (self.directory / f"{name}.key").exists():
                keys.add(self.public(name))
        return frozenset(keys)


def load_keys(directory: str | Path) -> Keys:
    """Open a keys directory; raises KeysError unless it exists and holds ``server.key``."""
    path = Path(directory)
    if not path.is_dir():
        raise KeysError(f"keys directory {path} does not exist (make one with: prehension keys generate {path})")
    if not (path / f"{SERVER_IDENTITY}.key").exists() and not (path / f"{SERVER_IDENTITY}.key_secret").exists():
        raise KeysError(f"{path}: no {SERVER_IDENTITY}.key in it (not a prehension keys directory?)")
    return Keys(path)


def generate_keys(directory: str | Path, names: list[str] | tuple[str, ...] = ()) -> list[Path]:
    """Create the server key pair if missing, and a key pair per name in ``names``
    (each also allowed: its public key copied to ``clients/``). A new directory also gets
    ``glove`` (the daemons' identity) and ``client`` (allowed). Never overwrites:
    an existing identity raises KeysError. Returns the files written. Secret files are
    made readable by the owner only."""
    import os

    import zmq.auth

    path = Path(directory)
    for name in names:
        if not name or "/" in name or name.startswith(".") or name in (SERVER_IDENTITY, ALLOWED_DIR):
            raise KeysError(f"bad key name {name!r}")
        if (path / f"{name}.key_secret").exists():
            raise KeysError(f"{path / (name + '.key_secret')} exists: not overwriting it")
    fresh = not (path / f"{SERVER_IDENTITY}.key_secret").exists()
    (path / ALLOWED_DIR).mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def make(name: str, allowed: bool) -> None:
        public, secret = zmq.auth.create_certificates(path, name)
        os.chmod(secret, 0o600)
        written.extend((Path(public), Path(secret)))
        if allowed:
            copy = path / ALLOWED_DIR / f"{name}.key"
            copy.write_bytes(Path(public).read_bytes())
            written.append(copy)

    if fresh:
        make(SERVER_IDENTITY, allowed=False)
        for name, allowed in ((DAEMON_IDENTITY, False), (CLIENT_IDENTITY, True)):
            if name not in names:
                make(name, allowed)
    for name in names:
        make(name, allowed=True)
    return written


class _AllowList:
    """ZAP credentials provider: a client key is allowed iff it is in the set."""

    def __init__(self, allowed: frozenset[bytes]):
        self.allowed = allowed
        self.refused = 0
        self._last_warned: dict[bytes, float] = {}

    def callback(self, domain: str, key: bytes) -> bool:
        import time

        if key in self.allowed:
            return True
        self.refused += 1
        now = time.monotonic()  # a refused peer retries every ~0.1 s: warn once per key per minute
        if now - self._last_warned.get(key, -1e9) >= 60.0:
            self._last_warned[key] = now
            log.warning("refused a CURVE client with an unknown key %s...", key[:8].decode("ascii", "replace"))
        return False


_authenticators: dict[int, tuple[Any, _AllowList]] = {}
_auth_lock = threading.Lock()


def _ensure_authenticator(ctx: Any, allowed: frozenset[bytes]) -> None:
    """One ThreadAuthenticator per context, domain '*', started before any CURVE server
    socket binds (without a ZAP handler libzmq would accept every client key)."""
    from zmq.auth.thread import ThreadAuthenticator

    with _auth_lock:
        known = _authenticators.get(id(ctx))
        if known is not None and known[0].context is ctx:
            if known[1].allowed != allowed:
                raise KeysError("one context serves one set of allowed keys; use another zmq.Context")
            return
        auth = ThreadAuthenticator(ctx, log=logging.getLogger("prehension.transport.security.zap"))
        auth.start()
        provider = _AllowList(allowed)
        auth.configure_curve_callback(domain=ZAP_DOMAIN, credentials_provider=provider)
        _authenticators[id(ctx)] = (auth, provider)


def stop_authenticator(ctx: Any) -> None:
    """Stop the context's authenticator (before ``ctx.term()``); a no-op if none."""
    with _auth_lock:
        known = _authenticators.pop(id(ctx), None)
    if known is not None:
        known[0].stop()


def curve_server(sock: Any, keys: Keys, identity: str = SERVER_IDENTITY,
                 also_allow: tuple[str, ...] = ()) -> frozenset[bytes]:
    """Make ``sock`` (before it binds) a CURVE server with identity's key pair, accepting
    only ``clients/*.key`` and the public keys of ``also_allow``. Returns the allowed set.
    Raises KeysError for missing keys, or an empty allowed set (nobody could connect)."""
    import zmq

    pair = keys.pair(identity)
    allowed = keys.allowed(*also_allow)
    if not allowed:
        raise KeysError(f"{keys.directory}/{ALLOWED_DIR}/ holds no public keys: nobody could connect "
                        f"(add one with: prehension keys generate {keys.directory} --name NAME)")
    _ensure_authenticator(sock.context, allowed)
    sock.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN.encode())
    sock.setsockopt(zmq.CURVE_SECRETKEY, pair.secret)
    sock.setsockopt(zmq.CURVE_PUBLICKEY, pair.public)
    sock.setsockopt(zmq.CURVE_SERVER, 1)
    return allowed


def curve_client(sock: Any, keys: Keys, identity: str, server_identity: str = SERVER_IDENTITY) -> None:
    """Make ``sock`` (before it connects) a CURVE client: own key pair ``identity``, and
    the public key of ``server_identity`` (whoever binds the other end)."""
    import zmq

    pair = keys.pair(identity)
    server_public = keys.public(server_identity)
    sock.setsockopt(zmq.CURVE_SECRETKEY, pair.secret)
    sock.setsockopt(zmq.CURVE_PUBLICKEY, pair.public)
    sock.setsockopt(zmq.CURVE_SERVERKEY, server_public)


def daemon_identity(keys: Keys, glove: str) -> str:
    """Identity whose public key the motion server expects from glove ``glove``'s daemon:
    ``<glove>`` when ``DIR/<glove>.key`` exists (one identity per daemon), else ``glove``."""
    if (keys.directory / f"{glove}.key").exists() or (keys.directory / f"{glove}.key_secret").exists():
        return glove
    return DAEMON_IDENTITY


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP literals; any other name or address
    (including the wildcards ``0.0.0.0`` and ``*``) may be reachable from other hosts."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_bind(endpoint: str, insecure: bool, keys: Any = None) -> None:
    """The one bind rule of every role: refuse to bind a non-loopback address unless
    CURVE ``keys`` are given (only allowed keys may then connect) or ``insecure``.
    ``ipc://`` and ``inproc://`` are local. Raises :class:`BindError`."""
    parts = urlsplit(endpoint)
    if parts.scheme in ("ipc", "inproc"):
        return
    if parts.scheme != "tcp" or not parts.netloc:
        raise BindError(f"bind address {endpoint!r} must look like tcp://127.0.0.1:7301")
    if is_loopback(parts.netloc.rsplit(":", 1)[0]) or keys is not None:
        return
    if insecure:
        log.warning("binding %s without authentication (--insecure): anyone who can reach it may connect",
                    endpoint)
        return
    raise BindError(f"refusing to bind {endpoint}: not a loopback address; give --keys DIR (CURVE, "
                    "see docs/security.md) or --insecure to accept unauthenticated peers on that network")
