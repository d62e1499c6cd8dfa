"""Small compiled blocks the kernels share, written once so every kernel rounds alike.

Each is inlined by numba into its callers; the arithmetic (and so the last bit of every
result) is the same wherever it runs, which is what lets the live kernel's finger
search equal the hand kernel's sensor centres exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def axis_rotation(x, y, z, t):
    """Rotation by ``t`` radians about the unit axis (x, y, z) (Rodrigues:
    c I + s [a]x + (1 − c) a aᵀ), as its nine entries row by row."""
    c, s = np.cos(t), np.sin(t)
    C = 1.0 - c
    return (c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C)


@njit(cache=True)
def rotate_into(PR, L, out):
    """out (3, 3) = PR (3, 3) @ L, L the nine entries of :func:`axis_rotation`; ``out``
    may not alias PR."""
    L00, L01, L02, L10, L11, L12, L20, L21, L22 = L
    for r in range(3):
        a0, a1, a2 = PR[r, 0], PR[r, 1], PR[r, 2]
        out[r, 0] = a0 * L00 + a1 * L10 + a2 * L20
        out[r, 1] = a0 * L01 + a1 * L11 + a2 * L21
        out[r, 2] = a0 * L02 + a1 * L12 + a2 * L22


@njit(cache=True)
def to_local(pose, wx, wy, wz):
    """The world point (wx, wy, wz) in the frame of ``pose`` (4, 4): (p − t) @ R."""
    px, py, pz = wx - pose[0, 3], wy - pose[1, 3], wz - pose[2, 3]
    return (px * pose[0, 0] + py * pose[1, 0] + pz * pose[2, 0],
            px * pose[0, 1] + py * pose[1, 1] + pz * pose[2, 1],
            px * pose[0, 2] + py * pose[1, 2] + pz * pose[2, 2])


@njit(cache=True)
def sphere_gap(wx, wy, wz, r, sphere):
    """Surface gap (metres, negative inside) between the sphere of centre (wx, wy, wz)
    and radius ``r`` and ``sphere`` (4,) centre and radius."""
    dx, dy, dz = wx - sphere[0], wy - sphere[1], wz - sphere[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz) - r - sphere[3]
