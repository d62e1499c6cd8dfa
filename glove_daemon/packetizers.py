"""Pure packetizers: a serial byte stream in, raw device reports out (sans-I/O).

One class per device family (docs/glove_daemon.md, "Byte formats"). A packetizer is fed bytes
in any chunking — one byte at a time works — together with the time the chunk was
read, and returns the complete reports found so far. It never raises on bad bytes:
anything that is not a valid report is dropped and counted in ``rejects`` by reason,
and the parser hunts for the next report start, so it resynchronises within one
report after garbage, a truncated report or bytes sent at another baud rate.

Rejection rules shared by every packetizer:

- A candidate report is rejected by skipping only its first byte, never the whole
  candidate, so a good report that starts inside a bad candidate is still found.
- ``rejects["garbage_bytes"]`` counts bytes skipped while hunting a report start;
  every other reason counts rejected candidates (``bad_trailer``, ``out_of_range``…).
- The buffer never holds more than one report's worth of bytes (plus one look-ahead
  byte), whatever is fed, so memory stays bounded.
- Decisions depend on the bytes only, never on how they were chunked, with one
  exception documented on :class:`FiveDT5Packetizer` (``flush`` on an idle line).

``Report.t_capture_ns`` is the time given with the chunk that carried the report's
first byte (the daemon passes ``time.time_ns()`` taken when the read returned).
"""

from __future__ import annotations

import math
import re
import struct
from collections import Counter, deque
from dataclasses import dataclass

__all__ = [
    "Report",
    "Packetizer",
    "FiveDT16Packetizer",
    "FiveDT5Packetizer",
    "CyberGlovePacketizer",
    "FastrakPacketizer",
    "TextPacketizer",
]


@dataclass(frozen=True, slots=True)
class Report:
    """One valid device report.

    Attributes:
        kind: ``"data"`` for a reading, ``"info"`` for a device information packet.
        values: raw readings in the device's own units (see each packetizer).
        t_capture_ns: time of the chunk holding the report's first byte.
        size: bytes the report occupied in the stream.
        station: tracker station number (Fastrak), else 0.
    """

    kind: str
    values: tuple[float, ...]
    t_capture_ns: int
    size: int
    station: int = 0


# One step of the scanner: (bytes consumed, reject reason or None, (kind, values, station) or None).
# (0, None, None) means "need more bytes"; (n, None, None) consumes n legitimate
# non-report bytes (a text comment) without counting a reject.
_Step = tuple[int, "str | None", "tuple[str, tuple[float, ...], int] | None"]
_NEED: _Step = (0, None, None)


class Packetizer:
    """Base class: buffering, timestamps, counting. Subclasses implement ``_step``.

    Attributes:
        rejects: Counter of reason -> count (``garbage_bytes`` in bytes, others in
            rejected candidates).
        reports: number of reports returned so far.
        bytes_in: bytes fed so far.
    """

    #: Longest report this packetizer can hold, in bytes (bounds the buffer).
    max_report_len = 64

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._stamps: deque[tuple[int, int]] = deque()  # (stream offset after chunk, t_ns)
        self.rejects: Counter[str] = Counter()
        self.reports = 0
        self.bytes_in = 0
        self._rejected_bytes = 0
        self.ignored_bytes = 0  # legitimate non-report traffic (text comments, blank lines)

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a report."""
        return len(self._buf)

    @property
    def rejected_bytes(self) -> int:
        """Bytes dropped so far (garbage plus the first byte of each rejected candidate)."""
        return self._rejected_bytes

    def feed(self, data: bytes | bytearray | memoryview, t_ns: int = 0) -> list[Report]:
        """Add bytes read at ``t_ns`` (``time.time_ns()``); return the reports now complete."""
        if data:
            self._buf += data
            self.bytes_in += len(data)
            self._stamps.append((self.bytes_in, t_ns))
        return self._drain(idle=False)

    def flush(self) -> list[Report]:
        """Tell the packetizer the line is idle (nothing more waiting on the port).

        Only protocols whose report end is not self-evident use it (5DT Data Glove 5);
        an incomplete report is never dropped by a flush, since bytes at the real
        baud rate arrive a few at a time.
        """
        return self._drain(idle=True)

    def reset(self) -> None:
        """Forget buffered bytes (after reopening the port); counters are kept."""
        self._base += len(self._buf)
        self._buf.clear()
        self._stamps.clear()

    def _drain(self, idle: bool) -> list[Report]:
        out: list[Report] = []
        buf = self._buf
        while buf:
            consumed, reason, found = self._step(buf, idle)
            if consumed == 0:
                break
            if found is not None:
                kind, values, station = found
                out.append(Report(kind, values, self._start_time(), consumed, station))
                self.reports += 1
            elif reason is not None:
                self.rejects[reason] += consumed if reason == "garbage_bytes" else 1
                self._rejected_bytes += consumed
            else:
                self.ignored_bytes += consumed
            del buf[:consumed]
            self._base += consumed
            while self._stamps and self._stamps[0][0] <= self._base:
                self._stamps.popleft()
        return out

    def _start_time(self) -> int:
        # The chunk holding the byte at self._base is the first stamp ending after it.
        for end, t_ns in self._stamps:
            if end > self._base:
                return t_ns
        return self._stamps[-1][1] if self._stamps else 0

    def _step(self, buf: bytearray, idle: bool) -> _Step:  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def _hunt(buf: bytearray, start_byte: int) -> _Step | None:
        """Skip to the next possible report start; None when ``buf[0]`` is one."""
        i = buf.find(start_byte)
        if i < 0:
            return (len(buf), "garbage_bytes", None)
        if i > 0:
            return (i, "garbage_bytes", None)
        return None


class FiveDT16Packetizer(Packetizer):
    """5DT Data Glove 16: streamed ``<D`` data packets and ``<I`` info packets.

    Data packet (36 bytes): ``<``, ``D``, 16 big-endian uint16 (12-bit, 0–4095), a
    checksum byte (algorithm unpublished: not checked) and ``>``. Validated by the
    header, the ``>`` trailer and the value range. Because ``<`` (0x3C) and ``D``
    (0x44) are never a valid high byte, a candidate overlapping the start of the next
    packet always fails the range check, so a good packet is never swallowed.

    Report values: the 16 raw channels in device order (thumb near, thumb far, …).
    Info packet (``<I`` + 5 bytes): kind ``"info"``, values the 5 bytes.
    """

    max_report_len = 36
    DATA_LEN = 36
    INFO_LEN = 7

    def _step(self, buf: bytearray, idle: bool) -> _Step:
        hunt = self._hunt(buf, 0x3C)
        if hunt is not None:
            return hunt
        if len(buf) < 2:
            return _NEED
        kind = buf[1]
        if kind == 0x44:  # 'D'
            if len(buf) < self.DATA_LEN:
                # Reject early when a complete word is already out of range: the
                # answer cannot change, and resync is faster.
                for k in range(2, len(buf) - 1, 2):
                    if buf[k] > 0x0F:
                        return (1, "out_of_range", None)
                return _NEED
            if buf[35] != 0x3E:
                return (1, "bad_trailer", None)
            values = struct.unpack_from(">16H", buf, 2)
            if max(values) > 4095:
                return (1, "out_of_range", None)
            return (self.DATA_LEN, None, ("data", tuple(map(float, values)), 0))
        if kind == 0x49:  # 'I'
            if len(buf) < self.INFO_LEN:
                return _NEED
            body = buf[2:self.INFO_LEN]
            if 0x3C in body:  # the next packet starts inside: this was not an info packet
                return (1, "bad_info", None)
            return (self.INFO_LEN, None, ("info", tuple(float(b) for b in body), 0))
        return (1, "bad_header", None)


class FiveDT5Packetizer(Packetizer):
    """5DT Data Glove 5: 9-byte reports ``0x80 f1..f5 pitch roll checksum``, some
    gloves appending ``0x55`` (10 bytes; recognised automatically).

    The checksum algorithm is not published and finger bytes take every value 0–255,
    so a report is framed by what follows it: accepted when the next byte is the next
    report's ``0x80`` (or ``0x55`` then ``0x80``), or when the line goes idle right
    after it (:meth:`flush`; in polled mode and between streamed reports the line is
    idle). A candidate followed by anything else is rejected (``unframed``).
    Limitation (inherent to a protocol without a known checksum): a body byte equal
    to 0x80 at the very offset where a truncated report's framing expects the next
    header is indistinguishable from a real header.

    Report values: 5 finger bytes thumb→pinky (0–255), pitch and roll in degrees
    (byte × 180/255).
    """

    max_report_len = 11
    LEN = 9

    def _step(self, buf: bytearray, idle: bool) -> _Step:
        hunt = self._hunt(buf, 0x80)
        if hunt is not None:
            return hunt
        n = self.LEN
        if len(buf) < n:
            return _NEED
        if len(buf) == n:
            return self._report(buf, n) if idle else _NEED
        nxt = buf[n]
        if nxt == 0x80:
            return self._report(buf, n)
        if nxt == 0x55:
            if len(buf) == n + 1:
                return self._report(buf, n + 1) if idle else _NEED
            if buf[n + 1] == 0x80:
                return self._report(buf, n + 1)
        return (1, "unframed", None)

    @staticmethod
    def _report(buf: bytearray, size: int) -> _Step:
        fingers = tuple(float(b) for b in buf[1:6])
        pitch = buf[6] * 180.0 / 255.0
        roll = buf[7] * 180.0 / 255.0
        return (size, None, ("data", fingers + (pitch, roll), 0))


class CyberGlovePacketizer(Packetizer):
    """CyberGlove records: ``G``, one byte per sensor (1–254), terminating ``0x00``.

    ``sensors`` is 18 (20-byte records) or 22 (24-byte records). A 0 inside the body
    means a truncated record and is rejected as soon as it is seen; since a record's
    trailer position always falls on a nonzero body byte of any record that follows,
    a good record is never swallowed by a truncated one.

    Report values: the raw sensor bytes in device order.
    """

    def __init__(self, sensors: int = 18) -> None:
        super().__init__()
        if sensors not in (18, 22):
            raise ValueError(f"CyberGlove has 18 or 22 sensors, not {sensors}")
        self.sensors = sensors
        self.max_report_len = sensors + 2

    def _step(self, buf: bytearray, idle: bool) -> _Step:
        hunt = self._hunt(buf, 0x47)
        if hunt is not None:
            return hunt
        n = self.sensors
        end = min(len(buf), n + 1)
        if buf.find(0x00, 1, end) >= 0:
            return (1, "truncated", None)
        if len(buf) < n + 2:
            return _NEED
        if buf[n + 1] != 0x00:
            return (1, "bad_trailer", None)
        if buf.find(0xFF, 1, n + 1) >= 0:
            return (1, "out_of_range", None)
        return (n + 2, None, ("data", tuple(float(b) for b in buf[1:n + 1]), 0))


class FastrakPacketizer(Packetizer):
    """Polhemus Fastrak binary records (output list 2,11: position, quaternion).

    32 bytes: ``0``, station ``1``–``4``, status (space = ok, ``A``–``F`` error),
    x, y, z (inches), quaternion w, x, y, z, all float32 little-endian, and a
    trailing space. Validated by framing, finite values, |position| ≤
    ``max_position`` and a unit quaternion (norm within 5 %). A well-framed record
    with an error status is dropped (``device_status``), as is one from a station not
    in ``stations`` (``other_station``).

    Report values: x, y, z (inches), qw, qx, qy, qz; ``station`` set.
    """

    max_report_len = 32
    LEN = 32

    def __init__(self, stations: tuple[int, ...] = (1,), max_position: float = 400.0) -> None:
        super().__init__()
        self.stations = tuple(stations)
        self.max_position = float(max_position)

    def _step(self, buf: bytearray, idle: bool) -> _Step:
        hunt = self._hunt(buf, 0x30)
        if hunt is not None:
            return hunt
        if len(buf) >= 2 and buf[1] not in b"1234":
            return (1, "bad_header", None)
        if len(buf) >= 3 and buf[2] not in b" ABCDEF":
            return (1, "bad_status", None)
        if len(buf) < self.LEN:
            return _NEED
        if buf[31] != 0x20:
            return (1, "bad_trailer", None)
        values = struct.unpack_from("<7f", buf, 3)
        if not all(math.isfinite(v) for v in values):
            return (1, "non_finite", None)
        if max(abs(v) for v in values[:3]) > self.max_position:
            return (1, "out_of_range", None)
        norm = math.sqrt(sum(v * v for v in values[3:]))
        if not 0.95 <= norm <= 1.05:
            return (1, "out_of_range", None)
        if buf[2] != 0x20:
            return (self.LEN, "device_status", None)
        station = buf[1] - 0x30
        if station not in self.stations:
            return (self.LEN, "other_station", None)
        return (self.LEN, None, ("data", tuple(float(v) for v in values), station))


_SEPARATORS = re.compile(rb"[,\s]+")


class TextPacketizer(Packetizer):
    """Plain text lines of 10 numbers (flex) or 16 (flex + palm), separated by commas
    and/or spaces; ``#`` lines are comments; ``\\r\\n`` or ``\\n`` line ends.

    The bytes before the first newline are dropped (``partial_line``): the port was
    opened mid-line. ``count`` is 10, 16 or None (auto: locked to the count of the
    first good line, so two lines run together after a lost newline are rejected).
    Flex values must lie in ``flex_range`` (raw units, inclusive); palm values: position
    within ±``max_position``, angles within ±360. Lines longer than ``max_line`` bytes are
    dropped (``too_long``). A truncated line is rejected when it lost at least one
    field (``wrong_count``); a line cut inside its last number cannot be told apart.

    Report values: the numbers of the line (raw flex readings, then x, y, z in the
    configured unit and azimuth, elevation, roll in degrees).
    """

    def __init__(self, count: int | None = None, flex_range: tuple[float, float] = (0.0, 1023.0),
                 max_position: float = 100.0, max_line: int = 512) -> None:
        super().__init__()
        if count not in (None, 10, 16):
            raise ValueError(f"text lines carry 10 or 16 numbers, not {count}")
        self.count = count
        self.flex_range = (float(flex_range[0]), float(flex_range[1]))
        self.max_position = float(max_position)
        self.max_line = int(max_line)
        self.max_report_len = self.max_line + 1
        self.comments = 0
        self._synced = False

    def reset(self) -> None:
        super().reset()
        self._synced = False

    def _step(self, buf: bytearray, idle: bool) -> _Step:
        j = buf.find(b"\n", 0, self.max_line + 1)
        if j < 0:
            if len(buf) > self.max_line:
                self._synced = False  # still inside that line: drop the rest up to its end
                return (self.max_line, "too_long", None)
            return _NEED
        if not self._synced:
            self._synced = True
            return (j + 1, "partial_line" if j else None, None)
        line = bytes(buf[:j]).strip()
        if not line:
            return (j + 1, None, None)  # blank lines are legitimate traffic, not rejects
        if line.startswith(b"#"):
            self.comments += 1
            return (j + 1, None, None)
        values = self._parse(line)
        if isinstance(values, str):
            return (j + 1, values, None)
        return (j + 1, None, ("data", values, 0))

    def _parse(self, line: bytes) -> tuple[float, ...] | str:
        tokens = [t for t in _SEPARATORS.split(line) if t]
        if len(tokens) not in (10, 16) or (self.count is not None and len(tokens) != self.count):
            return "wrong_count"
        try:
            values = tuple(float(t) for t in tokens)
        except ValueError:
            return "bad_line"
        if not all(math.isfinite(v) for v in values):
            return "non_finite"
        lo, hi = self.flex_range
        if not all(lo <= v <= hi for v in values[:10]):
            return "out_of_range"
        if len(values) == 16:
            if max(abs(v) for v in values[10:13]) > self.max_position:
                return "out_of_range"
            if max(abs(v) for v in values[13:16]) > 360.0:
                return "out_of_range"
        if self.count is None:
            self.count = len(values)
        return values
