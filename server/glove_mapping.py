"""From a glove frame's 16 values to a hand-center target and finger DOFs (paper §5).

Pure: the service calls it for every frame of an attached glove.

* Palm (values 10–15): position x, y, z in metres and azimuth, elevation, roll in
  degrees (Z-Y-X), already in the actor's body frame when the glove daemon's
  calibration holds the tracker→actor transform (DEVICES.md); the actor's base pose
  takes it to the world. A configurable ``palm_offset`` (4, 4) maps the tracked palm
  frame to the hand-center frame (identity by default: the tracker sits on the palm).
* Flexion (values 0–9): per finger, sensor 1 drives fl1 and sensor 2 drives fl2; a
  glove value of 0–90° maps linearly onto the DOF's flexion range from Table 3 (0° →
  straight, 90° → the range's flexed end). fl3 follows fl2 linearly (the paper ties two
  of the three flexion DOFs so that 10 values drive 15): ``fl3 = FL3_PER_FL2 × fl2``,
  clamped, with the ratio configurable. The default 2/3 is the DIP/PIP coupling measured
  by Rijpkema & Girard (1991) and used throughout hand animation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from server.errors import ServerError
from server.model import FINGER_NAMES, LIMITS_DEG
from server.spatial import rpy_to_matrix

FL3_PER_FL2 = 2.0 / 3.0
FINGER_ORDER = ("thumb",) + FINGER_NAMES  # the glove frame's order (DESIGN.md)


class GloveMappingError(ServerError):
    """A glove frame that cannot drive a hand (wrong length, non-finite values)."""


@dataclass(frozen=True)
class GloveMapping:
    """How one glove drives one hand; ``fl3_per_fl2`` and ``palm_offset`` configurable."""

    fl3_per_fl2: float = FL3_PER_FL2
    palm_offset: np.ndarray = field(default_factory=lambda: np.eye(4))

    def hand_target(self, values, base: np.ndarray) -> np.ndarray:
        """(4, 4) world pose of the hand-center target from the palm values."""
        v = _check(values)
        palm = np.eye(4)
        palm[:3, :3] = rpy_to_matrix(v[15], v[14], v[13])  # roll, elevation (pitch), azimuth (yaw)
        palm[:3, 3] = v[10:13]
        return np.asarray(base, float) @ palm @ self.palm_offset

    def flexion(self, values) -> dict[str, float]:
        """Finger DOF degrees (no side prefix) from the 10 flexion values (0–90 each)."""
        v = _check(values)
        out: dict[str, float] = {}
        for k, finger in enumerate(FINGER_ORDER):
            s1, s2 = (min(90.0, max(0.0, float(x))) / 90.0 for x in v[2 * k:2 * k + 2])
            fl1 = s1 * _flexed_end(f"{finger}_fl1")
            fl2 = s2 * _flexed_end(f"{finger}_fl2")
            lo3 = _flexed_end(f"{finger}_fl3")
            out[f"{finger}_fl1"] = fl1
            out[f"{finger}_fl2"] = fl2
            out[f"{finger}_fl3"] = max(lo3, min(0.0, self.fl3_per_fl2 * fl2))
        return out

    def openness(self, values) -> float:
        """0 (fist) … 1 (flat hand): the mean of the 10 flexion values, reversed."""
        v = _check(values)
        return 1.0 - float(np.clip(v[:10], 0.0, 90.0).mean()) / 90.0


def _flexed_end(dof: str) -> float:
    return float(LIMITS_DEG[dof][0])  # negative = flexion


def _check(values) -> np.ndarray:
    v = np.asarray(values, float)
    if v.shape != (16,):
        raise GloveMappingError(f"a glove frame has 16 values, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise GloveMappingError("glove frame has non-finite values")
    return v

