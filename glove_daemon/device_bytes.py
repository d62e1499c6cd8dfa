"""The bytes each device sends (pure): used by the emulators and by the tests.

Where the byte formats (docs/glove_daemon.md, "Byte formats") leave a field unspecified
(the 5DT checksums) these encoders fill
it with a simple sum; parsers never check it.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from prehension.glove_daemon.scripted import HandPose
from prehension.kinematics.spatial import matrix_to_quat, rpy_to_matrix

__all__ = [
    "fivedt16_data", "fivedt16_info", "fivedt5_report", "fivedt5_info", "cyberglove_record",
    "fastrak_record", "text_line", "angles_to_quaternion", "pose_channels",
]


def fivedt16_data(values: Sequence[int]) -> bytes:
    """36-byte data packet of 16 raw values (0–4095)."""
    body = struct.pack(">16H", *(int(v) for v in values))
    return b"<D" + body + bytes([sum(body) & 0xFF, 0x3E])


def fivedt16_info(right_hand: bool = True) -> bytes:
    """7-byte info packet: ``<I``, hardware version, right hand, wired, two spare bytes."""
    return b"<I" + bytes([1, 1 if right_hand else 0, 1, 0, 0])


def fivedt5_report(fingers: Sequence[int], pitch: int = 0, roll: int = 0, ten_bytes: bool = False) -> bytes:
    """9-byte report (10 with the 0x55 trailer): fingers thumb→pinky 0–255."""
    body = bytes([0x80, *(int(f) for f in fingers), int(pitch), int(roll)])
    out = body + bytes([sum(body) & 0x7F])
    return out + b"\x55" if ten_bytes else out


def fivedt5_info(right_hand: bool = True, name: str = "DG5 emulated") -> bytes:
    """32-byte answer to ``G``: ``BR``, version, flags, name from byte 16."""
    head = b"BR" + bytes([1, 0, 1 if right_hand else 0, 0x10])
    return (head + bytes(16 - len(head)) + name.encode("ascii")[:16].ljust(16, b"\0"))[:32]


def cyberglove_record(values: Sequence[int]) -> bytes:
    """``G`` + one byte per sensor (1–254) + ``0x00``."""
    return b"G" + bytes(int(v) for v in values) + b"\x00"


def fastrak_record(station: int, position_inches: Sequence[float], quaternion_wxyz: Sequence[float],
                   status: bytes = b" ") -> bytes:
    """32-byte binary record (output list 2,11)."""
    return (b"0" + bytes([0x30 + station]) + status
            + struct.pack("<7f", *position_inches, *quaternion_wxyz) + b" ")


def text_line(values: Sequence[float], sep: str = ", ") -> bytes:
    """One text line; integers print without a decimal point."""
    parts = [str(int(v)) if float(v).is_integer() else f"{v:.4f}" for v in values]
    return (sep.join(parts) + "\n").encode("ascii")


def angles_to_quaternion(azimuth: float, elevation: float, roll: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w >= 0, of R = Rz(azimuth) Ry(elevation) Rx(roll), degrees."""
    return matrix_to_quat(rpy_to_matrix(roll, elevation, azimuth))


def pose_channels(device: str, pose: HandPose, sensors: int = 18) -> np.ndarray:
    """Raw channels a device would report for ``pose`` (int array, device order).

    device: ``5dt16`` (16 channels 0–4095), ``5dt5`` (5 fingers 0–255; thumb from the
    proximal flexion), ``cyberglove`` (``sensors`` channels 1–254), ``text`` (10 raw
    readings 0–1023).
    """
    from prehension.glove_daemon import profiles

    f = pose.flexion
    if device == "5dt16":
        raw = np.full(16, 2048, dtype=np.int64)
        raw[list(profiles.FIVEDT16.flex_channels)] = np.rint(f * 4095)
        return raw
    if device == "5dt5":
        return np.rint(f[0::2] * 255).astype(np.int64)
    if device == "cyberglove":
        prof = profiles.CYBERGLOVE18 if sensors == 18 else profiles.CYBERGLOVE22
        raw = np.full(sensors, 128, dtype=np.int64)
        raw[list(prof.flex_channels)] = 1 + np.rint(f * 253)
        return raw
    if device == "text":
        return np.rint(f * 1023).astype(np.int64)
    raise ValueError(f"no raw channels for device {device!r}")
