"""The glove daemon: serial glove and tracker drivers, calibration, publishing hand frames.

Layout (only ``drivers``, ``emulators`` and ``daemon`` touch serial ports, ptys or
sockets; the rest is pure):

- ``packetizers`` — bytes in (any chunking), raw reports out, rejects counted.
- ``spec`` — ``scheme:path?key=value`` device specs.
- ``drivers`` — one interface over serial gloves/trackers, ``sim:`` and ``replay:``.
- ``calibration`` — raw readings to the 16-value frame; TOML files.
- ``profiles`` — channel count, raw scale and default flex mapping per device.
- ``scripted`` — the scripted reach–grasp–release the emulators and ``sim:`` play.
- ``device_bytes`` — the bytes each device sends (emulators and tests).
- ``emulators`` — pty emulators of every serial device.
- ``daemon`` — the publishing loop (ZeroMQ PUB), reconnection, recording
  (:mod:`prehension.protocol.recording`).
"""

from __future__ import annotations

from prehension.glove_daemon.errors import (
    CalibrationError,
    DeviceUnavailable,
    GloveDaemonError,
    SpecError,
)

__all__ = ["GloveDaemonError", "SpecError", "CalibrationError", "DeviceUnavailable"]
