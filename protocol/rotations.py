"""The rotation convention of the whole system, and the one rigid-pose check (pure Python).

* roll, pitch, yaw (degrees): R = Rz(yaw) · Ry(pitch) · Rx(roll), the Z-Y-X convention
  of URDF's ``rpy``, of a command's ``rpy`` and of the glove frame's azimuth (yaw),
  elevation (pitch), roll (docs/protocol.md, docs/commands.md).
* a pose is a rigid 4×4 transform given as rows, metres: rotation block orthonormal with
  det +1, last row [0, 0, 0, 1].

Plain floats and tuples, no numpy: the wire contract needs these for command poses, and
on 9 or 16 numbers plain arithmetic is faster than numpy's per-call cost (a held object's
pose is checked every glove frame). :mod:`prehension.kinematics.spatial` gives numpy
(3, 3) forms and the quaternions on top of this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["POSE_TOLERANCE", "Rows3", "Pose", "rpy_to_rows", "rows_to_rpy", "rigid_pose"]

#: Largest |RᵀR − I| entry, and largest last-row deviation from [0, 0, 0, 1], accepted for
#: a rigid pose. A pose within it is returned re-orthonormalised to machine precision, so
#: hand-written poses with 4-decimal cosines are fine and every pose that passes is exact.
POSE_TOLERANCE = 1e-3

#: Below this |RᵀR − I| a rotation is exact already and is returned as it is.
_EXACT = 1e-12

Rows3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Pose = tuple[tuple[float, float, float, float], ...]


def rpy_to_rows(roll: float, pitch: float, yaw: float) -> Rows3:
    """Rotation rows (3 × 3) of roll, pitch, yaw in degrees: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = math.radians(roll), math.radians(pitch), math.radians(yaw)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def rows_to_rpy(r: Sequence[Sequence[float]]) -> tuple[float, float, float]:
    """Roll, pitch, yaw in degrees of a rotation (3 × 3 rows): pitch in [-90, 90], roll
    and yaw in (-180, 180]. At gimbal lock (pitch ±90°) roll is 0 and yaw carries the
    whole rotation about Z."""
    r20 = float(r[2][0])
    pitch = math.asin(max(-1.0, min(1.0, -r20)))
    if abs(r20) < 1 - 1e-12:
        roll = math.atan2(float(r[2][1]), float(r[2][2]))
        yaw = math.atan2(float(r[1][0]), float(r[0][0]))
    else:
        roll, yaw = 0.0, math.atan2(-float(r[0][1]), float(r[1][1]))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def _det3(m: Sequence[Sequence[float]]) -> float:
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def _orthonormalise(r: Sequence[Sequence[float]]) -> Rows3:
    # A few Newton steps of the polar decomposition, R ← (R + R⁻ᵀ)/2: converges
    # quadratically to the nearest rotation for the near-orthonormal R accepted here.
    for _ in range(4):
        det = _det3(r)
        # R⁻ᵀ = cofactor(R) / det(R)
        cof = [[(r[(i + 1) % 3][(j + 1) % 3] * r[(i + 2) % 3][(j + 2) % 3]
                 - r[(i + 1) % 3][(j + 2) % 3] * r[(i + 2) % 3][(j + 1) % 3]) for j in range(3)]
               for i in range(3)]
        r = [[0.5 * (r[i][j] + cof[i][j] / det) for j in range(3)] for i in range(3)]
    return tuple(tuple(row) for row in r)  # type: ignore[return-value]


def rigid_pose(m: Sequence[Sequence[float]]) -> Pose:
    """The rigid pose of 4 rows of 4 floats, re-orthonormalised; ValueError if it is not one.

    Accepted within :data:`POSE_TOLERANCE`: |RᵀR − I| entries and the last row's distance
    from [0, 0, 0, 1]; det R must be positive (no mirror). The result's rotation is
    orthonormal to machine precision and its last row exactly [0, 0, 0, 1]. Messages:
    ``has non-finite entries``, ``last row must be [0, 0, 0, 1]``, ``rotation block must
    be a proper rotation (orthonormal, det +1)``.
    """
    (a, b, c, x), (d, e, f, y), (g, h, i, z), last = m
    total = a + b + c + d + e + f + g + h + i + x + y + z + sum(last)
    if not math.isfinite(total):
        raise ValueError("has non-finite entries")
    tol = POSE_TOLERANCE
    if not (abs(last[0]) <= tol and abs(last[1]) <= tol and abs(last[2]) <= tol and abs(last[3] - 1.0) <= tol):
        raise ValueError("last row must be [0, 0, 0, 1]")
    # RᵀR − I, its six distinct entries
    error = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
                abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (error <= tol and det > 0):
        raise ValueError("rotation block must be a proper rotation (orthonormal, det +1)")
    r: Rows3 = ((a, b, c), (d, e, f), (g, h, i))
    if error > _EXACT:
        r = _orthonormalise(r)
    return (r[0] + (x,), r[1] + (y,), r[2] + (z,), (0.0, 0.0, 0.0, 1.0))
