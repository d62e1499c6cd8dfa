"""Compiled forward kinematics of a hand's sensors and sensor-pair gaps (closing loop).

The closing loop evaluates the hand at 8 trial postures per step, dozens of steps per
grasp; in numpy each evaluation cost ~0.4 ms of dispatch for ~40 joints, compiled it
costs microseconds. Reference: :func:`sensor_centres` equals the whole-actor numpy FK
(``prehension.kinematics.fk.forward_kinematics`` + ``sensor_spheres``) within 1e-12 m;
:func:`pair_gaps` equals the numpy all-pairs distance within 1e-12 m
(tests/server/kernels/test_hand.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from prehension.server.kernels._blocks import axis_rotation, rotate_into


class HandTables(NamedTuple):
    """One hand's subtree relative to its wrist, as the kernels take it (built by
    ``prehension.server.sensors.hand.hand_kinematics``): ``wrist`` the model joint of
    the wrist; per subtree joint (h,) ``parent`` (index into the subtree, -1 for the
    wrist), ``offsets`` and ``axes`` (h, 3), ``dof`` (model DOF index or -1); per hand
    sensor (m,) ``sensor_joint`` (subtree index or -1), ``sensor_offset`` (m, 3) metres,
    ``sensor_radius`` (m,) metres. Integer arrays int64, the rest float64."""

    wrist: int
    parent: np.ndarray
    offsets: np.ndarray
    axes: np.ndarray
    dof: np.ndarray
    sensor_joint: np.ndarray
    sensor_offset: np.ndarray
    sensor_radius: np.ndarray


@njit(cache=True)
def place_joint(j, PR, PP, offsets, axes, has_dof, t, R, P):
    """World frame of subtree joint ``j`` (into R[j], P[j]) from its parent's rotation
    PR (3, 3) and position PP (3,): offset in the parent frame, then the rotation by
    ``t`` radians about its axis when ``has_dof``."""
    for r in range(3):
        P[j, r] = PP[r] + PR[r, 0] * offsets[j, 0] + PR[r, 1] * offsets[j, 1] + PR[r, 2] * offsets[j, 2]
    if has_dof:
        rotate_into(PR, axis_rotation(axes[j, 0], axes[j, 1], axes[j, 2], t), R[j])
    else:
        for r in range(3):
            for k in range(3):
                R[j, r, k] = PR[r, k]


@njit(cache=True)
def place_sensor(i, SR, SP, sensor_offset, out, row):
    """World centre of sensor ``i`` (into out[row]) from its joint's frame SR, SP."""
    for r in range(3):
        out[row, r] = SP[r] + SR[r, 0] * sensor_offset[i, 0] + SR[r, 1] * sensor_offset[i, 1] \
            + SR[r, 2] * sensor_offset[i, 2]


@njit(cache=True)
def sensor_centres(hand, q_rad, wrist_R, wrist_p):
    """(B, m, 3) world sensor centres of ``hand`` (:class:`HandTables`) for postures
    q_rad (B, n) radians, the wrist at rotation wrist_R (3, 3), position wrist_p (3,)."""
    parent, offsets, axes, dof = hand.parent, hand.offsets, hand.axes, hand.dof
    sensor_joint, sensor_offset = hand.sensor_joint, hand.sensor_offset
    B = q_rad.shape[0]
    h = parent.shape[0]
    m = sensor_joint.shape[0]
    out = np.empty((B, m, 3))
    R = np.empty((h, 3, 3))
    P = np.empty((h, 3))
    for b in range(B):
        for j in range(h):
            pj = parent[j]
            t = q_rad[b, dof[j]] if dof[j] >= 0 else 0.0
            if pj < 0:
                place_joint(j, wrist_R, wrist_p, offsets, axes, dof[j] >= 0, t, R, P)
            else:
                place_joint(j, R[pj], P[pj], offsets, axes, dof[j] >= 0, t, R, P)
        for i in range(m):
            sj = sensor_joint[i]
            if sj < 0:
                place_sensor(i, wrist_R, wrist_p, sensor_offset, out[b], i)
            else:
                place_sensor(i, R[sj], P[sj], sensor_offset, out[b], i)
    return out


@njit(cache=True)
def pair_gaps(ca, ra, cb, rb, mask):
    """Closest masked partner of each sensor between two sensor sets.

    ca (k, ma, 3), ra (ma,), cb (k, mb, 3), rb (mb,), mask (ma, mb) bool.
    Returns gap_a (k, ma) = min over partners of (distance - ra - rb), partner_a (k, ma),
    gap_b (k, mb), partner_b (k, mb); inf / -1 where a sensor has no partner.
    """
    k, ma, mb = ca.shape[0], ca.shape[1], cb.shape[1]
    gap_a = np.full((k, ma), np.inf)
    gap_b = np.full((k, mb), np.inf)
    part_a = np.full((k, ma), -1, dtype=np.int64)
    part_b = np.full((k, mb), -1, dtype=np.int64)
    for t in range(k):
        for i in range(ma):
            for j in range(mb):
                if not mask[i, j]:
                    continue
                dx = ca[t, i, 0] - cb[t, j, 0]
                dy = ca[t, i, 1] - cb[t, j, 1]
                dz = ca[t, i, 2] - cb[t, j, 2]
                g = np.sqrt(dx * dx + dy * dy + dz * dz) - ra[i] - rb[j]
                if g < gap_a[t, i]:
                    gap_a[t, i] = g
                    part_a[t, i] = j
                if g < gap_b[t, j]:
                    gap_b[t, j] = g
                    part_b[t, j] = i
    return gap_a, part_a, gap_b, part_b
