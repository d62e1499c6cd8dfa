"""The transport package's one root exception and its kinds."""

from __future__ import annotations


class TransportError(Exception):
    """Root of every error the transport package raises."""


class KeysError(TransportError):
    """A keys directory or key file that cannot be used (missing, unreadable, malformed)."""


class BindError(TransportError):
    """An endpoint this process must not bind: a non-loopback address without CURVE keys
    or an explicit --insecure."""
