"""The server package's one root exception; every module derives its errors from it."""

from __future__ import annotations


class ServerError(Exception):
    """Root of every error the server package raises on a broken contract."""
