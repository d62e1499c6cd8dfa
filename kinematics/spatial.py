"""Rotations as numpy (3, 3) arrays: the command line's, the URDF's and the glove's.

* roll-pitch-yaw (degrees): R = Rz(yaw) @ Ry(pitch) @ Rx(roll), the Z-Y-X convention
  written once in :mod:`prehension.protocol.rotations` (commands need it on the wire
  floor); here as arrays;
* quaternions (w, x, y, z), scalar first, unit length;
* rigid poses: :func:`rigid_matrix`, the one check of a 4×4 pose (tolerance
  :data:`prehension.protocol.rotations.POSE_TOLERANCE`), for objects and IK targets.
"""

from __future__ import annotations

import math

import numpy as np

from prehension.protocol.rotations import rigid_pose, rows_to_rpy, rpy_to_rows


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation from roll, pitch, yaw in degrees (R = Rz Ry Rx)."""
    return np.array(rpy_to_rows(roll, pitch, yaw))


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw in degrees of a (3, 3) rotation (pitch in [-90, 90]; at gimbal
    lock roll is 0 and yaw carries the whole rotation about Z)."""
    return rows_to_rpy(np.asarray(R, dtype=np.float64).tolist())


def rigid_matrix(pose: object) -> np.ndarray:
    """A rigid (4, 4) pose (nested lists or array, metres) as a new float64 array,
    re-orthonormalised; ValueError unless it is 4×4, finite and rigid within
    POSE_TOLERANCE (:func:`prehension.protocol.rotations.rigid_pose`). Plain floats
    inside: a held object's pose is checked every glove frame (~4 µs)."""
    try:
        m = np.array(pose, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"must be a 4x4 array of numbers ({exc})") from None
    if m.shape != (4, 4):
        raise ValueError(f"must be 4x4, got shape {m.shape}")
    return np.array(rigid_pose(m.tolist()))


def quat_to_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """(3, 3) rotation from a quaternion (normalised here; zero length raises ValueError)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("quaternion must be finite and non-zero")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) with w >= 0 of a (3, 3) rotation (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64).tolist()
    t = R[0][0] + R[1][1] + R[2][2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = (0.25 * s, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s)
    elif R[0][0] > R[1][1] and R[0][0] > R[2][2]:
        s = math.sqrt(1.0 + R[0][0] - R[1][1] - R[2][2]) * 2
        q = ((R[2][1] - R[1][2]) / s, 0.25 * s, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s)
    elif R[1][1] > R[2][2]:
        s = math.sqrt(1.0 + R[1][1] - R[0][0] - R[2][2]) * 2
        q = ((R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, 0.25 * s, (R[1][2] + R[2][1]) / s)
    else:
        s = math.sqrt(1.0 + R[2][2] - R[0][0] - R[1][1]) * 2
        q = ((R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, 0.25 * s)
    return tuple(-v for v in q) if q[0] < 0 else q


def rotation_angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    """Angle in degrees of the rotation between two (3, 3) rotation matrices."""
    c = (np.trace(A.T @ B) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
