"""Drivers: every glove and tracker behind one interface, chosen by a spec.

A driver is opened, read repeatedly and closed by the daemon's supervisor::

    driver = open_driver(parse_spec("5dt16:/dev/ttyUSB0"))
    driver.open()                 # DeviceUnavailable if the port cannot be opened
    readings = driver.read()      # waits ≤ ~0.1 s; DeviceUnavailable when unplugged
    driver.close()

Serial drivers open the port with pyserial (``serial.serial_for_url``, so plain device
paths and pyserial URLs both work), send the device's init and poll bytes and feed
what they read to the device's pure packetizer. ``sim:`` synthesises a reach–grasp–
release; ``replay:`` plays a recording made with ``prehension glove --record``.
Bad bytes are never exceptions here: the packetizer counts them (``rejects``).
"""

from __future__ import annotations

import logging
import os
import select
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from prehension.glove_daemon import profiles
from prehension.glove_daemon.calibration import PalmSample, rotation_from_angles, rotation_from_quaternion
from prehension.glove_daemon.errors import DeviceUnavailable, SpecError
from prehension.glove_daemon.packetizers import (
    CyberGlovePacketizer,
    FastrakPacketizer,
    FiveDT5Packetizer,
    FiveDT16Packetizer,
    Packetizer,
    Report,
    TextPacketizer,
)
from prehension.glove_daemon.scripted import reach_grasp_release
from prehension.glove_daemon.spec import GLOVE_SCHEMES, TRACKER_SCHEMES, DeviceSpec

__all__ = ["Reading", "Driver", "SerialDriver", "FiveDT16Driver", "FiveDT5Driver", "CyberGloveDriver",
           "FastrakDriver", "TextDriver", "SimDriver", "ReplayDriver", "open_driver", "hand_frames"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Reading:
    """One reading from a driver.

    Attributes:
        t_capture_ns: ``time.time_ns()`` when the report's first byte was read.
        channels: (n,) raw glove channels in device units, a sequence of floats
            (tuple or array; None for a tracker).
        palm: palm position and orientation in the device's units, or None.
        frame: (16,) float32 already-calibrated values (replay only), else None.
        tracked: with ``frame``: whether the recorded frame was tracked.
    """

    t_capture_ns: int
    channels: Sequence[float] | None = None
    palm: PalmSample | None = None
    frame: np.ndarray | None = None
    tracked: bool = False


class Driver:
    """The interface every driver implements. ``profile`` describes its readings;
    ``finished`` turns True when a finite source (a replay) has nothing more."""

    profile: profiles.DeviceProfile
    finished = False

    def __init__(self, spec: DeviceSpec) -> None:
        self.spec = spec

    @property
    def rejects(self) -> Counter[str]:
        """Rejected input by reason (see packetizers)."""
        return Counter()

    def open(self) -> None:
        """Connect; DeviceUnavailable if the device is not there."""
        raise NotImplementedError

    def read(self) -> list[Reading]:
        """Readings that completed, waiting at most about 0.1 s for the first byte.
        DeviceUnavailable when the device went away."""
        raise NotImplementedError

    def close(self) -> None:
        """Disconnect; safe to call twice or after a failure."""

    def describe(self) -> str:
        return self.spec.text or self.spec.scheme


class SerialDriver(Driver):
    """Common serial machinery: open, init bytes, read → packetizer → readings."""

    default_baud = 19200
    #: Bytes sent at close (stop streaming), if any.
    stop_bytes = b""

    def __init__(self, spec: DeviceSpec) -> None:
        super().__init__(spec)
        self.baud = int(spec.number("baud", self.default_baud, minimum=50, maximum=4_000_000))
        self.read_timeout = spec.number("timeout", 0.1, minimum=0.001, maximum=5.0)
        self.packetizer = self._make_packetizer()
        self._serial: Any = None
        self._flush_when_idle = isinstance(self.packetizer, FiveDT5Packetizer)

    def _make_packetizer(self) -> Packetizer:
        raise NotImplementedError

    @property
    def rejects(self) -> Counter[str]:
        return self.packetizer.rejects

    def open(self) -> None:
        import serial

        try:
            self._serial = serial.serial_for_url(self.spec.path, baudrate=self.baud, timeout=self.read_timeout,
                                                 write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            raise DeviceUnavailable(f"cannot open {self.spec.path}: {exc}") from None
        self.packetizer.reset()
        try:
            self._start(self._serial)
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise DeviceUnavailable(f"{self.spec.path}: device did not accept its init bytes: {exc}") from None

    def _start(self, ser: Any) -> None:
        """Send init bytes (command protocols). Streaming devices send nothing."""

    def _before_read(self, ser: Any) -> None:
        """Polled protocols send their poll byte here when one is due."""

    def read(self) -> list[Reading]:
        ser = self._serial
        if ser is None:
            raise DeviceUnavailable(f"{self.spec.path} is not open")
        try:
            self._before_read(ser)
            fd = getattr(ser, "fd", None)
            if isinstance(fd, int) and fd >= 0:
                data = self._read_fd(fd)
            else:  # a pyserial URL handler (socket://, rfc2217://, loop://): its own read
                data = ser.read(max(1, ser.in_waiting))
                if data and ser.in_waiting:
                    data += ser.read(ser.in_waiting)
            t_ns = time.time_ns()
            if not data:
                return []
            reports = self.packetizer.feed(data, t_ns)
            if self._flush_when_idle and ser.in_waiting == 0:
                reports += self.packetizer.flush()
        except OSError as exc:  # serial.SerialException is an OSError
            raise DeviceUnavailable(f"{self.spec.path}: {exc}") from None
        out = []
        for report in reports:
            if report.kind == "data":
                out.append(self._reading(report))
            else:
                log.info("%s: info packet %s", self.spec.path, list(report.values))
        return out

    def _read_fd(self, fd: int) -> bytes:
        """Everything waiting on a posix port, waiting ≤ read_timeout for the first byte.

        Same semantics as pyserial's posix read (select, then read; readable with no
        data means the device went away) but one system call pair per burst instead
        of a read per requested size, which matters for latency.
        """
        ready, _, _ = select.select([fd], [], [], self.read_timeout)
        if not ready:
            return b""
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise DeviceUnavailable(f"{self.spec.path}: read failed: {exc}") from None
        if not data:
            raise DeviceUnavailable(f"{self.spec.path}: device reports readiness to read but returned no data "
                                    "(disconnected)")
        return data

    def _reading(self, report: Report) -> Reading:
        return Reading(report.t_capture_ns, channels=report.values)

    def close(self) -> None:
        ser, self._serial = self._serial, None
        if ser is None:
            return
        try:
            if self.stop_bytes:
                ser.write(self.stop_bytes)
        except Exception:  # noqa: BLE001 - the device may already be gone; closing anyway
            pass
        try:
            ser.close()
        except Exception:  # noqa: BLE001
            pass


def _read_exact(ser: Any, n: int, timeout: float) -> bytes:
    """Up to ``n`` bytes within ``timeout`` seconds (fewer if the device is silent)."""
    out = bytearray()
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        out += ser.read(n - len(out))
    return bytes(out)


class _CommandDriver(SerialDriver):
    """A command protocol: ``mode=stream`` (default) or ``mode=poll`` at ``rate`` Hz."""

    poll_byte = b""

    def __init__(self, spec: DeviceSpec) -> None:
        self.mode = spec.choice("mode", "stream", ("stream", "poll"))
        self.rate = spec.number("rate", 60.0, minimum=0.1, maximum=2000.0)
        super().__init__(spec)
        if self.mode == "poll" and "timeout" not in spec.options:
            self.read_timeout = min(self.read_timeout, 0.5 / self.rate)
        self._next_poll = 0.0

    def _before_read(self, ser: Any) -> None:
        if self.mode != "poll":
            return
        now = time.monotonic()
        if now >= self._next_poll:
            ser.write(self.poll_byte)
            # Keep the phase, but never try to catch up on polls missed while stalled.
            self._next_poll = max(self._next_poll + 1.0 / self.rate, now)


class FiveDT16Driver(SerialDriver):
    """5DT Data Glove 16 (streams by itself, 19200 baud)."""

    profile = profiles.FIVEDT16

    def _make_packetizer(self) -> Packetizer:
        return FiveDT16Packetizer()


class FiveDT5Driver(_CommandDriver):
    """5DT Data Glove 5: ``A`` (init, answers ``U``), ``G`` (info), then ``D`` (stream)
    or ``C`` per report (poll)."""

    profile = profiles.FIVEDT5
    poll_byte = b"C"

    def _make_packetizer(self) -> Packetizer:
        return FiveDT5Packetizer()

    def _start(self, ser: Any) -> None:
        ser.write(b"A")
        if _read_exact(ser, 1, 0.5) != b"U":
            # A 9600-baud "wireless-type" glove ignores commands and just streams.
            log.warning("%s: no 'U' answer to init; assuming a glove that streams on its own", self.spec.path)
        else:
            ser.write(b"G")
            info = _read_exact(ser, 32, 0.5)
            if len(info) == 32 and info[:2] == b"BR":
                name = info[16:32].split(b"\0")[0].decode("ascii", "replace")
                log.info("%s: 5DT glove %r, %s hand, pitch/roll %s", self.spec.path, name,
                         "right" if info[4] & 1 else "left", "present" if info[5] & 0x10 else "absent")
            ser.reset_input_buffer()
            if self.mode == "stream":
                ser.write(b"D")


class CyberGloveDriver(_CommandDriver):
    """CyberGlove 18/22 (115200 baud): stop any stream (Ctrl-C), then ``S`` or poll ``G``."""

    default_baud = 115200
    poll_byte = b"G"
    stop_bytes = b"\x03"

    def __init__(self, spec: DeviceSpec) -> None:
        sensors = int(spec.number("sensors", 18))
        if sensors not in (18, 22):
            raise SpecError(f"{spec.text}: sensors must be 18 or 22")
        self.sensors = sensors
        self.profile = profiles.CYBERGLOVE18 if sensors == 18 else profiles.CYBERGLOVE22
        super().__init__(spec)

    def _make_packetizer(self) -> Packetizer:
        return CyberGlovePacketizer(self.sensors)

    def _start(self, ser: Any) -> None:
        ser.write(b"\x03")
        time.sleep(0.05)
        ser.reset_input_buffer()
        if self.mode == "stream":
            ser.write(b"S")


class FastrakDriver(_CommandDriver):
    """Polhemus Fastrak: continuous off, inches, binary, output list 2,11, then ``C``
    (continuous) or poll ``P``."""

    profile = profiles.FASTRAK
    poll_byte = b"P"
    stop_bytes = b"c"

    def __init__(self, spec: DeviceSpec) -> None:
        self.station = int(spec.number("station", 1, minimum=1, maximum=4))
        super().__init__(spec)

    def _make_packetizer(self) -> Packetizer:
        return FastrakPacketizer(stations=(self.station,))

    def _start(self, ser: Any) -> None:
        ser.write(b"c")
        ser.write(b"U")
        ser.write(b"f")
        ser.write(f"O{self.station},2,11,0\r".encode("ascii"))
        time.sleep(0.05)
        ser.reset_input_buffer()
        if self.mode == "stream":
            ser.write(b"C")

    def _reading(self, report: Report) -> Reading:
        x, y, z, qw, qx, qy, qz = report.values
        return Reading(report.t_capture_ns,
                       palm=PalmSample(np.array([x, y, z]), rotation_from_quaternion(qw, qx, qy, qz)))


class TextDriver(SerialDriver):
    """Text lines of 10 or 16 numbers (``values=auto|10|16``; ``range=LO:HI`` raw flex
    scale, default 0:1023; ``unit`` of palm positions, default m)."""

    default_baud = 115200

    def __init__(self, spec: DeviceSpec) -> None:
        values = spec.choice("values", "auto", ("auto", "10", "16"))
        self.count = None if values == "auto" else int(values)
        lo, sep, hi = spec.options.get("range", "0:1023").partition(":")
        try:
            self.raw_range = (float(lo), float(hi))
        except ValueError:
            raise SpecError(f"{spec.text}: range must be LO:HI numbers") from None
        if not sep or not self.raw_range[0] < self.raw_range[1]:
            raise SpecError(f"{spec.text}: range must be LO:HI with LO < HI")
        unit = spec.choice("unit", "m", tuple(profiles.LENGTH_UNITS))
        self.profile = profiles.text_profile(self.count or 10, self.raw_range, unit)
        super().__init__(spec)

    def _make_packetizer(self) -> Packetizer:
        return TextPacketizer(self.count, self.raw_range)

    def _reading(self, report: Report) -> Reading:
        v = np.asarray(report.values)
        palm = None
        if len(v) == 16:
            palm = PalmSample(v[10:13].copy(), rotation_from_angles(*v[13:16]))
        return Reading(report.t_capture_ns, channels=v[:10].copy(), palm=palm)


class SimDriver(Driver):
    """A synthetic glove with palm values: the scripted reach–grasp–release
    (``prehension.glove_daemon.scripted``) at ``rate`` Hz (default 60) with cycle ``period`` s
    (default 4). Flex raw scale 0–1000, palm in metres; frame k is the pose at k/rate."""

    profile = profiles.SIM

    def __init__(self, spec: DeviceSpec) -> None:
        super().__init__(spec)
        self.rate = spec.number("rate", 60.0, minimum=0.1, maximum=10000.0)
        self.period = spec.number("period", 4.0, minimum=0.1)
        self._k = 0
        self._t0 = 0.0
        self._open = False

    def open(self) -> None:
        self._t0 = time.monotonic()
        self._k = 0
        self._open = True

    def read(self) -> list[Reading]:
        if not self._open:
            raise DeviceUnavailable("sim glove is not open")
        due = self._t0 + self._k / self.rate
        wait = due - time.monotonic()
        if wait > 0.1:
            time.sleep(0.1)
            return []
        if wait > 0:
            time.sleep(wait)
        pose = reach_grasp_release(self._k / self.rate, self.period)
        self._k += 1
        return [Reading(time.time_ns(), channels=pose.flexion * 1000.0,
                        palm=PalmSample(pose.position, rotation_from_angles(*pose.angles)))]

    def close(self) -> None:
        self._open = False


def hand_frames(path: str | Path) -> list[Any]:
    """The hand frames (``protocol.Hand``) of a recording, in order.

    A recording is the project's one format (:mod:`prehension.protocol.recording`), as
    ``prehension glove --record`` and ``prehension record`` write it; messages other
    than hand frames are skipped, a torn tail ends the list (logged by the reader).
    Raises protocol's RecordingError for a missing or foreign file or one without a
    hand frame.
    """
    from prehension import protocol
    from prehension.protocol.recording import RecordingError, read_recording

    frames = [msg for _, _, msg in read_recording(path) if isinstance(msg, protocol.Hand)]
    if not frames:
        raise RecordingError(f"{path} holds no hand frames")
    return frames


class ReplayDriver(Driver):
    """Plays a recording with its original spacing divided by ``speed`` (default 1),
    after ``delay`` seconds (default 0, time for subscribers to join), once or with
    ``loop=1`` forever. Readings carry the recorded calibrated frame and ``tracked``."""

    profile = profiles.SIM

    def __init__(self, spec: DeviceSpec) -> None:
        super().__init__(spec)
        self.speed = spec.number("speed", 1.0, minimum=1e-3, maximum=1e6)
        self.delay = spec.number("delay", 0.0, minimum=0.0, maximum=3600.0)
        self.loop = spec.choice("loop", "0", ("0", "1")) == "1"
        self._frames: list[Any] = []
        self._i = 0
        self._t0 = 0.0

    def load(self) -> int:
        """Read the recording now (the daemon does, to fail fast on a bad file); the
        number of frames. RecordingError if the file is unusable."""
        if not self._frames:
            self._frames = hand_frames(self.spec.path)
        return len(self._frames)

    def open(self) -> None:
        from prehension.protocol.recording import RecordingError

        try:
            self.load()
        except RecordingError as exc:
            raise DeviceUnavailable(str(exc)) from None
        self._i = 0
        self._t0 = time.monotonic() + self.delay

    def read(self) -> list[Reading]:
        if self._i >= len(self._frames):
            if not self.loop:
                self.finished = True
                time.sleep(0.01)
                return []
            self._i = 0
            self._t0 = time.monotonic() + 1.0 / 60
        first = self._frames[0].t_capture_ns
        frame = self._frames[self._i]
        due = self._t0 + (frame.t_capture_ns - first) / 1e9 / self.speed
        wait = due - time.monotonic()
        if wait > 0.1:
            time.sleep(0.1)
            return []
        if wait > 0:
            time.sleep(wait)
        self._i += 1
        return [Reading(time.time_ns(), frame=np.array(frame.values, dtype=np.float32), tracked=frame.tracked)]


_DRIVERS: dict[str, type[Driver]] = {
    "5dt16": FiveDT16Driver,
    "5dt5": FiveDT5Driver,
    "cyberglove": CyberGloveDriver,
    "fastrak": FastrakDriver,
    "text": TextDriver,
    "sim": SimDriver,
    "replay": ReplayDriver,
}


def open_driver(spec: DeviceSpec, role: str = "glove") -> Driver:
    """The driver for ``spec`` (not yet opened). ``role`` is ``glove`` or ``tracker``;
    a scheme that cannot serve the role is a SpecError."""
    allowed = GLOVE_SCHEMES if role == "glove" else TRACKER_SCHEMES
    if spec.scheme not in allowed:
        hint = " (a tracker: pass it with --tracker)" if spec.scheme == "fastrak" else ""
        raise SpecError(f"{spec.scheme} cannot be used as the {role}{hint}; use one of {', '.join(allowed)}")
    driver = _DRIVERS[spec.scheme](spec)
    if role == "tracker" and not driver.profile.palm:
        raise SpecError(f"{spec.text}: this device gives no palm values (text trackers need values=16)")
    return driver
