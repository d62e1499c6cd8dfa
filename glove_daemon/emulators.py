"""Device emulators on a pty pair: each speaks one device's bytes (docs/glove_daemon.md).

An emulator opens ``os.openpty()``, keeps the master side and offers the slave's
``/dev/pts/N`` name (or a symlink to it, ``link``) for a driver to open exactly like
``/dev/ttyUSB0``. A background thread answers commands (command protocols) and
writes reports of the scripted reach–grasp–release (``prehension.glove_daemon.scripted``) at
``rate`` Hz, never faster than the device's baud rate allows (19200 baud 8N1 ≈ 1920
bytes/s): a pty passes bytes instantly, so the emulator paces itself. Each report is
written with one ``write`` so its last byte's time is known (``sent``).

``unplug()`` closes the pty and removes the link (the driver's read fails as with a
pulled USB cable); ``replug()`` opens a new pty and points the link at it.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from prehension.glove_daemon import device_bytes
from prehension.glove_daemon.scripted import HandPose, reach_grasp_release

__all__ = ["SentReport", "Emulator", "FiveDT16Emulator", "FiveDT5Emulator", "CyberGloveEmulator",
           "FastrakEmulator", "TextEmulator", "EMULATORS", "make_emulator"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class SentReport:
    """A report the emulator wrote: frame index ``k`` (pose time k/rate), the raw
    values it encoded (glove channels, or x, y, z inches + qw, qx, qy, qz for a
    tracker), ``time.time_ns()`` just before and just after the write."""

    k: int
    values: tuple[float, ...]
    t_first_ns: int
    t_last_ns: int


class Emulator:
    """Base: pty, pacing thread, command dispatch, unplug/replug.

    Args:
        rate: reports per second when streaming (capped by the baud rate).
        link: path of a symlink to the pty slave (stable across replug), or None.
        period: cycle of the scripted motion, seconds.
        baud: emulated baud rate (pacing only).
        keep: how many SentReport records to keep.
        byte_pacing: write each report byte by byte at the baud rate (10 bit times per
            byte, like a real UART) instead of in one write; commands wait meanwhile.
    """

    device = ""
    default_rate = 50.0
    default_baud = 19200
    report_len = 36
    streams_on_start = False

    def __init__(self, rate: float | None = None, link: str | Path | None = None, period: float = 4.0,
                 baud: int | None = None, keep: int = 100_000, byte_pacing: bool = False) -> None:
        self.baud = baud or self.default_baud
        self.byte_pacing = byte_pacing
        self.max_rate = self.baud / 10.0 / self.report_len
        wanted = rate or self.default_rate
        self.rate = min(wanted, self.max_rate)
        if wanted > self.max_rate:
            log.warning("%s emulator: %.1f Hz exceeds what %d baud carries; using %.1f Hz",
                        self.device, wanted, self.baud, self.rate)
        self.link = Path(link) if link else None
        self.period = period
        self.sent: deque[SentReport] = deque(maxlen=keep)
        self.dropped = 0  # reports not written because nobody drained the pty
        self.commands = bytearray()  # every byte received, for tests
        self.streaming = self.streams_on_start
        self._k = 0
        self._pose_override: HandPose | None = None
        self._master = -1
        self._slave = -1
        self._slave_name = ""
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- life cycle -------------------------------------------------------------------
    @property
    def port(self) -> str:
        """The path a driver opens: the link if given, else ``/dev/pts/N``."""
        return str(self.link) if self.link else self._slave_name

    @property
    def plugged(self) -> bool:
        return self._master >= 0

    def start(self) -> Emulator:
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name=f"{self.device}-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.unplug()

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def unplug(self) -> None:
        """Close the pty (reads on the slave fail) and remove the link."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd >= 0:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = -1
            if self.link is not None:
                try:
                    self.link.unlink()
                except FileNotFoundError:
                    pass

    def replug(self) -> None:
        """A new pty, the link pointed at it; the device restarts (stops streaming if
        it is a command device)."""
        with self._lock:
            self.unplug()
            self.streaming = self.streams_on_start
            self._open_pty()

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # Raw mode from the start: no echo, no CR/LF translation, no ^C signal.
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            try:
                tmp.unlink()
            except FileNotFoundError:
                pass
            os.symlink(self._slave_name, tmp)
            os.replace(tmp, self.link)
        self._on_plug()

    # -- motion -----------------------------------------------------------------------
    def hold(self, pose: HandPose | None) -> None:
        """Report ``pose`` until called with None (then the script resumes)."""
        self._pose_override = pose

    def pose(self, k: int) -> HandPose:
        override = self._pose_override
        return override if override is not None else reach_grasp_release(k / self.rate, self.period)

    # -- thread -----------------------------------------------------------------------
    def _run(self) -> None:
        next_due = time.monotonic()
        while not self._stop.is_set():
            master = self._master
            if master < 0:
                time.sleep(0.005)
                next_due = time.monotonic()
                continue
            now = time.monotonic()
            if not self.streaming:
                next_due = now  # streaming starts on the command, not with a catch-up burst
            timeout = max(0.0, next_due - now) if self.streaming else 0.02
            try:
                ready, _, _ = select.select([master], [], [], min(timeout, 0.05))
                if ready:
                    data = os.read(master, 4096)
                    if data:
                        self.commands += data
                        with self._lock:
                            if self._master == master:
                                self._on_bytes(data)
            except (OSError, ValueError):
                # The pty was closed under us (unplug) or nobody holds the slave yet.
                time.sleep(0.005)
                continue
            if self.streaming:
                now = time.monotonic()
                if now >= next_due:
                    with self._lock:
                        if self._master == master:
                            self.send_report()
                    next_due += 1.0 / self.rate
                    if next_due < now - 0.1:  # stalled (machine busy): do not burst to catch up
                        next_due = now

    def _write(self, data: bytes) -> bool:
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            self.dropped += 1
            return False
        except OSError:
            return False
        if n < len(data):
            self.dropped += 1  # a truncated report, exactly what a real overflow gives
        return True

    def sent_reports(self) -> list[SentReport]:
        """A consistent copy of ``sent``: a report being written right now is either
        complete in it or absent (reports are written and recorded under the lock)."""
        with self._lock:
            return list(self.sent)

    def inject(self, data: bytes) -> None:
        """Write raw bytes now, between two reports (noise, another baud rate…)."""
        with self._lock:
            if self._master >= 0:
                self._write(data)

    def send_report(self) -> None:
        """Write report k (the next frame) now and record it."""
        k = self._k
        self._k += 1
        data, values = self._report(k)
        t0 = time.time_ns()
        if self.byte_pacing:
            ok = self._write_paced(data)
        else:
            ok = self._write(data)
        if ok:
            self.sent.append(SentReport(k, values, t0, time.time_ns()))

    def _write_paced(self, data: bytes) -> bool:
        byte_time = 10.0 / self.baud
        start = time.monotonic()
        for i in range(len(data)):
            if not self._write(data[i:i + 1]):
                return False
            delay = start + (i + 1) * byte_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return True

    # -- per device -------------------------------------------------------------------
    def _on_plug(self) -> None:
        """Bytes a device sends at power-up."""

    def _on_bytes(self, data: bytes) -> None:
        """Commands received from the host."""

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        raise NotImplementedError


class FiveDT16Emulator(Emulator):
    """5DT Data Glove 16: info packet at power-up, then data packets unasked."""

    device = "5dt16"
    default_rate = 50.0
    report_len = 36
    streams_on_start = True

    def _on_plug(self) -> None:
        self._write(device_bytes.fivedt16_info())

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        raw = device_bytes.pose_channels("5dt16", self.pose(k))
        return device_bytes.fivedt16_data(raw), tuple(float(v) for v in raw)


class FiveDT5Emulator(Emulator):
    """5DT Data Glove 5: ``A`` → ``U``, ``G`` → info, ``C`` → one report, ``D`` → stream.
    ``ten_bytes`` appends 0x55 to each report."""

    device = "5dt5"
    default_rate = 60.0
    report_len = 9

    def __init__(self, *args: object, ten_bytes: bool = False, **kwargs: object) -> None:
        self.ten_bytes = ten_bytes
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def _on_bytes(self, data: bytes) -> None:
        for b in data:
            if b == ord("A"):
                self._write(b"U")
            elif b == ord("G"):
                self._write(device_bytes.fivedt5_info())
            elif b == ord("C"):
                self.send_report()
            elif b == ord("D"):
                self.streaming = True

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        pose = self.pose(k)
        fingers = device_bytes.pose_channels("5dt5", pose)
        pitch = int(round((pose.angles[1] % 180.0) * 255 / 180))
        roll = int(round((pose.angles[2] % 180.0) * 255 / 180))
        data = device_bytes.fivedt5_report(fingers, pitch, roll, self.ten_bytes)
        return data, tuple(float(v) for v in fingers) + (pitch * 180.0 / 255, roll * 180.0 / 255)


class CyberGloveEmulator(Emulator):
    """CyberGlove: ``G`` → one record, ``S`` → stream, Ctrl-C (0x03) → stop."""

    device = "cyberglove"
    default_rate = 100.0
    default_baud = 115200

    def __init__(self, *args: object, sensors: int = 18, **kwargs: object) -> None:
        self.sensors = sensors
        self.report_len = sensors + 2
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def _on_bytes(self, data: bytes) -> None:
        for b in data:
            if b == ord("G"):
                self.send_report()
            elif b == ord("S"):
                self.streaming = True
            elif b == 0x03:
                self.streaming = False

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        raw = device_bytes.pose_channels("cyberglove", self.pose(k), self.sensors)
        return device_bytes.cyberglove_record(raw), tuple(float(v) for v in raw)


class FastrakEmulator(Emulator):
    """Polhemus Fastrak, station 1: ``f`` binary, ``F`` ASCII (then silent: not
    emulated), ``U`` inches, ``O...\\r`` output list, ``C`` continuous, ``c`` stop,
    ``P`` one record. Position of the scripted palm in inches."""

    device = "fastrak"
    default_rate = 120.0
    default_baud = 115200
    report_len = 32

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.binary = False
        self._line = bytearray()

    def _on_plug(self) -> None:
        self.binary = False

    def _on_bytes(self, data: bytes) -> None:
        for b in data:
            if self._line:  # inside an O...\r command
                self._line.append(b)
                if b == 0x0D or len(self._line) > 64:
                    self._line.clear()
                continue
            c = chr(b)
            if c == "O":
                self._line.append(b)
            elif c == "f":
                self.binary = True
            elif c == "F":
                self.binary = False
            elif c == "C":
                self.streaming = True
            elif c == "c":
                self.streaming = False
            elif c == "P":
                self.send_report()

    def send_report(self) -> None:
        if self.binary:
            super().send_report()

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        pose = self.pose(k)
        pos = pose.position / 0.0254
        quat = device_bytes.angles_to_quaternion(*pose.angles)
        data = device_bytes.fastrak_record(1, pos, quat)
        # Report what the receiver decodes: the float32-rounded numbers.
        values = np.frombuffer(data[3:31], dtype="<f4").astype(float)
        return data, tuple(values)


class TextEmulator(Emulator):
    """A home-made glove printing ``values`` (10 or 16) numbers per line, with a
    ``#`` comment line every 50 lines. Flex readings 0–1023; palm in metres/degrees."""

    device = "text"
    default_rate = 100.0
    default_baud = 115200
    report_len = 64
    streams_on_start = True

    def __init__(self, *args: object, values: int = 10, **kwargs: object) -> None:
        self.values = values
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def _report(self, k: int) -> tuple[bytes, tuple[float, ...]]:
        pose = self.pose(k)
        nums = [float(v) for v in device_bytes.pose_channels("text", pose)]
        if self.values == 16:
            nums += [round(float(v), 4) for v in pose.position] + [round(float(v), 4) for v in pose.angles]
        line = device_bytes.text_line(nums)
        if k % 50 == 0:
            line = b"# emulated text glove, line %d\r\n" % k + line
        return line, tuple(nums)


EMULATORS: dict[str, Callable[..., Emulator]] = {
    "5dt16": FiveDT16Emulator,
    "5dt5": FiveDT5Emulator,
    "cyberglove": CyberGloveEmulator,
    "fastrak": FastrakEmulator,
    "text": TextEmulator,
}


def make_emulator(device: str, **kwargs: object) -> Emulator:
    """An emulator by device name (a key of EMULATORS), not yet started."""
    try:
        cls = EMULATORS[device]
    except KeyError:
        raise ValueError(f"no emulator for {device!r}; known: {', '.join(EMULATORS)}") from None
    return cls(**kwargs)
