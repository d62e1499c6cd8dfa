"""The glove daemon: serial glove and tracker drivers, calibration, publishing hand frames.

Layout (only ``drivers``, ``emulators`` and ``daemon`` touch serial ports, ptys or
sockets; the rest is pure):

- ``packetizers`` — bytes in (any chunking), raw reports out, rejects counted.
- ``spec`` — ``scheme:path?key=value`` device specs.
- ``drivers`` — one interface over serial gloves/trackers, ``sim:`` and ``replay:``.
- ``calibration`` — raw readings to the 16-value frame; TOML files.
- ``motion`` — the scripted reach–grasp–release the emulators and ``sim:`` play.
- ``emulators`` — pty emulators of every serial device.
- ``daemon`` — the publishing loop (ZeroMQ PUB), reconnection, recording.
"""

from __future__ import annotations

from prehension.glove_daemon.errors import (
    CalibrationError,
    DeviceUnavailable,
    GloveDaemonError,
    SpecError,
)

__all__ = ["GloveDaemonError", "SpecError", "CalibrationError", "DeviceUnavailable"]
