"""The scripted reach–grasp–release that ``sim:`` and every emulator play (pure).

One cycle of ``period`` seconds, repeated: reach from a rest pose to an object in
front of the actor (fingers slightly open), close the fingers, lift while holding,
open the fingers, return. Time is passed in, so the same ``t`` always gives the same
pose (tests and emulators replay it exactly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["HandPose", "reach_grasp_release", "REST_POSITION", "OBJECT_POSITION"]

#: Palm position at rest and at the object, metres, tracker frame.
REST_POSITION = np.array([0.20, -0.25, 0.90])
OBJECT_POSITION = np.array([0.45, -0.10, 1.00])
_LIFT = np.array([0.0, 0.0, 0.10])
#: Fraction of full flexion each of the 10 sensors reaches in the grasp (thumb less).
_GRASP = np.array([0.45, 0.35, 0.70, 0.60, 0.75, 0.65, 0.72, 0.62, 0.68, 0.58])
_OPEN = np.full(10, 0.05)


@dataclass(frozen=True, slots=True)
class HandPose:
    """flexion: (10,) fractions 0 (straight) … 1 (fully bent), the hand frame's order;
    position: (3,) metres; angles: (3,) azimuth, elevation, roll in degrees (Z-Y-X)."""

    flexion: np.ndarray
    position: np.ndarray
    angles: np.ndarray


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def reach_grasp_release(t: float, period: float = 4.0) -> HandPose:
    """The pose at time ``t`` seconds (any real ``t``; the cycle repeats every ``period``)."""
    p = (t / period) % 1.0
    reach = _smooth(p / 0.30) - _smooth((p - 0.75) / 0.25)     # 0 → 1 → 0
    close = _smooth((p - 0.30) / 0.15) - _smooth((p - 0.65) / 0.10)
    lift = _smooth((p - 0.45) / 0.10) - _smooth((p - 0.55) / 0.10)
    position = REST_POSITION + reach * (OBJECT_POSITION - REST_POSITION) + lift * _LIFT
    flexion = _OPEN + close * (_GRASP - _OPEN)
    angles = np.array([30.0 * reach, -10.0 * reach, -20.0 * close])
    return HandPose(flexion, position, angles)
