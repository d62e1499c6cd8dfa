"""The glove daemon's exceptions: one root, :class:`GloveDaemonError`.

Bad bytes from a device are never exceptions (packetizers count them); these are for
contract breaks a user can fix (a bad spec, a bad calibration file) and for a device
that cannot be reached (which the daemon handles by retrying).
"""

from __future__ import annotations

__all__ = ["GloveDaemonError", "SpecError", "CalibrationError", "DeviceUnavailable"]


class GloveDaemonError(Exception):
    """Root of every error raised by the glove_daemon package."""


class SpecError(GloveDaemonError):
    """A device spec (``scheme:path?key=value``) that names no driver or has bad options."""


class CalibrationError(GloveDaemonError):
    """A calibration file that cannot be read or breaks the format (docs/glove_daemon.md)."""


class DeviceUnavailable(GloveDaemonError):
    """The device cannot be opened or went away (unplugged, pty closed, read error)."""
