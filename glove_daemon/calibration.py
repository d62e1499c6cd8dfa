"""Calibration: raw glove and tracker readings to the 16-value hand frame (pure).

Flexion (docs/glove_daemon.md, "Calibration"): per flex value, the raw reading of the open hand maps to 0°
and that of the closed fist to 90°, linearly, clamped to [0, 90] (``closed`` may be
below ``open`` for sensors that read lower when bent). Tracker: positions are
converted from the tracker's unit to metres, then the tracker→actor transform (4×4,
row-major, metres) moves position and orientation into the actor's frame. A frame
without tracker values uses the fixed pose and says ``tracked = False``.

Without a file: ``open``/``closed`` are the device's full raw scale, the unit is the
tracker's own, the transform the identity (positions in metres, tracker frame) and
the fixed pose the origin with zero angles.

File format (TOML; every section and key optional, docs/glove_daemon.md)::

    [glove]
    channels = [0, 1, 3, 4, 6, 7, 9, 10, 12, 13]   # raw channel of each flex value
    open = [...]      # 10 raw readings, open hand (0°)
    closed = [...]    # 10 raw readings, closed fist (90°)

    [tracker]
    unit = "inch"     # m | cm | mm | inch
    transform = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]

    [fixed_pose]
    position = [0.0, 0.0, 0.0]   # metres
    angles = [0.0, 0.0, 0.0]     # azimuth, elevation, roll, degrees
"""

from __future__ import annotations

import struct
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from prehension.glove_daemon.errors import CalibrationError
from prehension.glove_daemon.profiles import LENGTH_UNITS, DeviceProfile
from prehension.kinematics.spatial import quat_to_matrix
from prehension.protocol.rotations import rows_to_rpy, rpy_to_rows

__all__ = ["Calibration", "PalmSample", "default_calibration", "load_calibration", "format_calibration",
           "calibration_from_captures", "rotation_from_angles", "angles_from_rotation",
           "rotation_from_quaternion"]


_F4X16 = struct.Struct("<16f")


@dataclass(frozen=True, slots=True)
class PalmSample:
    """A tracker reading: position (3,) in the tracker's length unit; rotation (3, 3)
    sensor→tracker frame."""

    position: np.ndarray
    rotation: np.ndarray


def rotation_from_angles(azimuth: float, elevation: float, roll: float) -> np.ndarray:
    """(3, 3) rotation of the glove's angles in their channel order (degrees):
    R = Rz(azimuth) Ry(elevation) Rx(roll), the system's Z-Y-X convention
    (:mod:`prehension.protocol.rotations`) with yaw = azimuth and pitch = elevation."""
    return np.array(rpy_to_rows(roll, elevation, azimuth))


def angles_from_rotation(rot: np.ndarray) -> np.ndarray:
    """(azimuth, elevation, roll) in degrees of a (3, 3) rotation (Z-Y-X); elevation in
    [-90, 90], the others in (-180, 180]; at gimbal lock roll is 0."""
    roll, elevation, azimuth = rows_to_rpy(rot.tolist())
    return np.array((azimuth, elevation, roll))


def rotation_from_quaternion(w: float, x: float, y: float, z: float) -> np.ndarray:
    """(3, 3) rotation of a tracker's quaternion (w, x, y, z), normalised first.

    A zero quaternion, which no working tracker sends (the Fastrak packetizer drops
    records whose quaternion is not unit to ±5 %), gives the identity, as it always has:
    a reading is never refused here."""
    if w == 0.0 and x == 0.0 and y == 0.0 and z == 0.0:
        return np.eye(3)
    return quat_to_matrix(w, x, y, z)


def _frozen(a: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(a, dtype=np.float64).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True)
class Calibration:
    """Mapping from raw readings to the 16-value frame.

    Attributes:
        channels: (10,) raw channel index of each flex value (the hand frame's order).
        open: (10,) raw readings mapped to 0°.
        closed: (10,) raw readings mapped to 90° (each differs from ``open``).
        tracker_unit: length unit of tracker positions (key of LENGTH_UNITS).
        tracker_to_actor: (4, 4) transform, metres.
        fixed_position: (3,) metres, used when no tracker value is available.
        fixed_angles: (3,) degrees, azimuth, elevation, roll.
    """

    channels: tuple[int, ...]
    open: np.ndarray
    closed: np.ndarray
    tracker_unit: str = "m"
    tracker_to_actor: np.ndarray = field(default_factory=lambda: _frozen(np.eye(4), (4, 4)))
    fixed_position: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(3), (3,)))
    fixed_angles: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(3), (3,)))

    def __post_init__(self) -> None:
        if len(self.channels) != 10:
            raise CalibrationError(f"glove.channels needs 10 indices, got {len(self.channels)}")
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        for name, shape in (("open", (10,)), ("closed", (10,)), ("tracker_to_actor", (4, 4)),
                            ("fixed_position", (3,)), ("fixed_angles", (3,))):
            try:
                arr = _frozen(getattr(self, name), shape)
            except (ValueError, TypeError):
                raise CalibrationError(f"{name} must be numbers of shape {shape}") from None
            if not np.all(np.isfinite(arr)):
                raise CalibrationError(f"{name} must be finite")
            object.__setattr__(self, name, arr)
        if np.any(self.open == self.closed):
            bad = [i for i in range(10) if self.open[i] == self.closed[i]]
            raise CalibrationError(f"open and closed readings are equal for flex values {bad}")
        if self.tracker_unit not in LENGTH_UNITS:
            raise CalibrationError(f"tracker.unit must be one of {sorted(LENGTH_UNITS)}, got {self.tracker_unit!r}")
        rot = self.tracker_to_actor[:3, :3]
        if (not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5)
                or not np.allclose(self.tracker_to_actor[3], [0, 0, 0, 1])):
            raise CalibrationError("tracker.transform must be a rigid 4x4 transform (rotation + translation)")
        # Precomputed for the per-frame path, which runs cold (once per report, the CPU
        # idle in between): plain Python floats beat numpy's per-call overhead on 10 values.
        object.__setattr__(self, "_terms", tuple(
            (c, float(o), 90.0 / (float(k) - float(o)))
            for c, o, k in zip(self.channels, self.open.tolist(), self.closed.tolist())))
        object.__setattr__(self, "_fixed", tuple(self.fixed_position.tolist() + self.fixed_angles.tolist()))

    _terms: tuple = field(default=(), init=False, repr=False, compare=False)
    _fixed: tuple = field(default=(), init=False, repr=False, compare=False)

    def flexion_list(self, raw: Sequence[float]) -> list[float]:
        """The 10 flexions in degrees, [0, 90], as Python floats (raw: (n,) channels)."""
        out = []
        for c, o, s in self._terms:
            v = (raw[c] - o) * s
            out.append(0.0 if v < 0.0 else 90.0 if v > 90.0 else float(v))
        return out

    def flexion(self, raw: Sequence[float]) -> np.ndarray:
        """(10,) degrees in [0, 90] from a reading's raw channels (n,)."""
        return np.array(self.flexion_list(raw))

    def palm(self, sample: PalmSample) -> np.ndarray:
        """(6,) x, y, z (metres, actor frame) and azimuth, elevation, roll (degrees)."""
        t = self.tracker_to_actor
        p = np.asarray(sample.position, dtype=np.float64) * LENGTH_UNITS[self.tracker_unit]
        position = t[:3, :3] @ p + t[:3, 3]
        angles = angles_from_rotation(t[:3, :3] @ sample.rotation)
        return np.concatenate([position, angles])

    def frame_bytes(self, raw: Sequence[float], palm: PalmSample | None) -> tuple[bytes, bool]:
        """The frame as 64 bytes of little-endian float32 (the wire form of ``values``)
        and ``tracked`` (True when ``palm`` was given)."""
        flex = self.flexion_list(raw)
        if palm is None:
            return _F4X16.pack(*flex, *self._fixed), False
        return _F4X16.pack(*flex, *self.palm(palm).tolist()), True

    def frame(self, raw: Sequence[float], palm: PalmSample | None) -> tuple[np.ndarray, bool]:
        """The (16,) float32 frame and ``tracked`` (True when ``palm`` was given)."""
        data, tracked = self.frame_bytes(raw, palm)
        return np.frombuffer(data, dtype="<f4"), tracked


def default_calibration(glove: DeviceProfile, tracker: DeviceProfile | None = None) -> Calibration:
    """Full raw scale → 0–90°, tracker unit from the device that gives the palm values."""
    lo, hi = glove.raw_range
    palm_source = tracker if tracker is not None else glove
    return Calibration(channels=glove.flex_channels or tuple(range(10)), open=np.full(10, lo),
                       closed=np.full(10, hi), tracker_unit=palm_source.length_unit)


def _number_list(table: dict[str, Any], key: str, section: str) -> Any:
    value = table.get(key)
    if value is None:
        return None
    ok = isinstance(value, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool)
        or (isinstance(v, list) and all(isinstance(u, (int, float)) and not isinstance(u, bool) for u in v))
        for v in value)
    if not ok:
        raise CalibrationError(f"[{section}] {key} must be a list of numbers")
    return value


def load_calibration(path: str | Path, glove: DeviceProfile, tracker: DeviceProfile | None = None) -> Calibration:
    """Read a calibration TOML file; missing keys keep :func:`default_calibration` values.

    Raises CalibrationError for an unreadable file, bad TOML, or values of the wrong
    type, shape or range.
    """
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration file {path}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"calibration file {path} is not valid TOML: {exc}") from None
    base = default_calibration(glove, tracker)
    changes: dict[str, Any] = {}
    sections = {k: data.get(k, {}) for k in ("glove", "tracker", "fixed_pose")}
    for name, table in sections.items():
        if not isinstance(table, dict):
            raise CalibrationError(f"[{name}] must be a table")
    g, t, f = sections["glove"], sections["tracker"], sections["fixed_pose"]
    for key in ("channels", "open", "closed"):
        value = _number_list(g, key, "glove")
        if value is not None:
            changes[key] = value
    if "channels" in changes:
        channels = changes["channels"]
        if not all(isinstance(c, int) and 0 <= c < max(glove.channels, 1) for c in channels):
            raise CalibrationError(f"[glove] channels must be integers in 0..{glove.channels - 1}")
    if "unit" in t:
        if not isinstance(t["unit"], str):
            raise CalibrationError("[tracker] unit must be a string")
        changes["tracker_unit"] = t["unit"]
    transform = _number_list(t, "transform", "tracker")
    if transform is not None:
        changes["tracker_to_actor"] = transform
    for key, attr in (("position", "fixed_position"), ("angles", "fixed_angles")):
        value = _number_list(f, key, "fixed_pose")
        if value is not None:
            changes[attr] = value
    try:
        return replace(base, **changes)
    except CalibrationError as exc:
        raise CalibrationError(f"calibration file {path}: {exc}") from None


def _fmt(values: Any) -> str:
    return "[" + ", ".join(repr(float(v)) if not float(v).is_integer() else str(int(v)) for v in values) + "]"


def format_calibration(cal: Calibration, device: str = "") -> str:
    """The TOML text of a calibration (read back identically by load_calibration)."""
    lines = ["# prehension glove calibration (docs/glove_daemon.md)"]
    if device:
        lines.append(f"# device: {device}")
    lines += [
        "", "[glove]",
        "# raw channel of each flex value: thumb 1, 2, index 1, 2, middle, ring, pinky",
        f"channels = {_fmt(cal.channels)}",
        "# raw readings of the open hand (0 degrees) and the closed fist (90 degrees)",
        f"open = {_fmt(cal.open)}",
        f"closed = {_fmt(cal.closed)}",
        "", "[tracker]",
        f'unit = "{cal.tracker_unit}"',
        "# tracker frame -> actor frame, 4x4 row-major, metres",
        "transform = [" + ", ".join(_fmt(row) for row in cal.tracker_to_actor) + "]",
        "", "[fixed_pose]",
        "# palm pose sent with tracked = false when no tracker gives one",
        f"position = {_fmt(cal.fixed_position)}",
        f"angles = {_fmt(cal.fixed_angles)}",
        "",
    ]
    return "\n".join(lines)


def calibration_from_captures(base: Calibration, open_raw: np.ndarray, closed_raw: np.ndarray) -> Calibration:
    """A calibration whose open/closed readings are the per-channel medians of two
    captures ((k, n) raw readings each, k ≥ 1), other settings from ``base``.

    Raises CalibrationError when a capture is empty or a flex value reads the same
    in both poses (that sensor did not move).
    """
    open_raw = np.asarray(open_raw, dtype=np.float64)
    closed_raw = np.asarray(closed_raw, dtype=np.float64)
    if open_raw.ndim != 2 or closed_raw.ndim != 2 or len(open_raw) == 0 or len(closed_raw) == 0:
        raise CalibrationError("no readings were captured for one of the poses")
    idx = list(base.channels)
    o = np.median(open_raw[:, idx], axis=0)
    c = np.median(closed_raw[:, idx], axis=0)
    return replace(base, open=o, closed=c)
