"""The clients package's exceptions: one root, :class:`ClientError`."""

from __future__ import annotations

__all__ = ["ClientError", "ExportError"]


class ClientError(Exception):
    """Root of every error raised by the clients package (recorder, exporters, renderer,
    monitor, control, web viewer)."""


class ExportError(ClientError):
    """A recording cannot be exported (no actor, unknown actor, unknown model layout)."""
