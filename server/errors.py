"""The server package's root exception: every error the server core raises derives from it."""

from __future__ import annotations


class ServerError(Exception):
    """Root of the server package's exceptions (a broken contract, not an expected failure)."""
