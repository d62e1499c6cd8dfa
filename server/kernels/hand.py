"""Compiled forward kinematics of a hand's sensors (see prehension.server.kernels.ik for why numba).

The closing loop evaluates the hand at 8 trial postures per step, dozens of steps per
grasp; in numpy each evaluation cost ~0.4 ms of dispatch for ~40 joints, compiled it
costs microseconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def place_joint(j, PR, PP, offsets, axes, has_dof, t, R, P):
    """World frame of subtree joint ``j`` (into R[j], P[j]) from its parent's rotation
    PR (3, 3) and position PP (3,): offset in the parent frame, then the rotation by
    ``t`` radians about its axis (Rodrigues) when ``has_dof``."""
    for r in range(3):
        P[j, r] = PP[r] + PR[r, 0] * offsets[j, 0] + PR[r, 1] * offsets[j, 1] + PR[r, 2] * offsets[j, 2]
    if has_dof:
        x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
        c, s = np.cos(t), np.sin(t)
        C = 1.0 - c
        L00, L01, L02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
        L10, L11, L12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
        L20, L21, L22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
        for r in range(3):
            a0, a1, a2 = PR[r, 0], PR[r, 1], PR[r, 2]
            R[j, r, 0] = a0 * L00 + a1 * L10 + a2 * L20
            R[j, r, 1] = a0 * L01 + a1 * L11 + a2 * L21
            R[j, r, 2] = a0 * L02 + a1 * L12 + a2 * L22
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
def sensor_centres(parent, offsets, axes, dof, q_rad, wrist_R, wrist_p, sensor_joint, sensor_offset):
    """(B, m, 3) world sensor centres.

    parent (h,) index into the subtree or -1 for the wrist; offsets, axes (h, 3);
    dof (h,) DOF index or -1; q_rad (B, n); wrist pose; sensor_joint (m,) subtree index
    or -1; sensor_offset (m, 3).
    """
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
