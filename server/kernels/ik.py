"""The compiled inner loop of :mod:`prehension.server.ik`: damped least squares on an 11-DOF chain.

Why compiled: a DLS iteration on an 11-joint chain is ~600 floating-point operations;
in numpy each of the ~40 small array operations per iteration costs a microsecond or
more of interpreter and dispatch overhead, which puts a cold solve at ~10 ms. With
numba the same arithmetic runs in microseconds, and the batch mode is the same
kernel looped over targets, so a batch result equals the one-by-one result exactly.
Reference: none kept in numpy (the solver is defined by this kernel); the tests check
its answers by the whole-actor numpy FK (tests/server/kernels/test_ik.py).
Compiled functions are cached on disk (``cache=True``, in the directory the package's
``__init__`` keys by the kernel sources): the first use on a machine compiles for a
few seconds, later processes load the cache.

All arrays are float64; angles radians; lengths metres.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from prehension.server.kernels._blocks import axis_rotation, rotate_into

N = 11

# reason codes
CONVERGED, STALLED, ITERATION_LIMIT = 0, 1, 2


class ArmTables(NamedTuple):
    """One side's 11-DOF arm (built by ``prehension.server.ik.arm_chain``): ``dofs`` (11,) int64
    indices into the actor's DOF vector; ``offsets``, ``axes`` (11, 3) per joint in the
    previous joint's frame (metres, unit); the hand center's ``tool_offset`` (3,) and
    ``tool_rotation`` (3, 3) in the last joint's frame; ``lower``, ``upper``,
    ``natural`` (11,) radians."""

    dofs: np.ndarray
    offsets: np.ndarray
    axes: np.ndarray
    tool_offset: np.ndarray
    tool_rotation: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    natural: np.ndarray


class IKParams(NamedTuple):
    """How to solve: ``weight`` metres per radian of orientation error (0: position
    only); ``max_iterations`` per try; ``null_gain`` per iteration toward the natural
    posture; ``damping`` the DLS lambda (metres); ``max_step`` radians per iteration;
    ``pos_tol`` (m), ``ori_tol`` (rad) where an iteration stops; ``ok_pos``, ``ok_ori``
    the success thresholds (a restart is tried while a result misses them)."""

    weight: float
    max_iterations: int
    null_gain: float
    damping: float
    max_step: float
    pos_tol: float
    ori_tol: float
    ok_pos: float
    ok_ori: float


@njit(cache=True)
def _fk(offsets, axes, tool_off, tool_rot, theta, Rw, pw, Rend, pend):
    """Chain FK for theta (11,) radians: joint rotations Rw (11, 3, 3) and positions
    pw (11, 3) in the body frame, the hand center's Rend (3, 3), pend (3,); in place."""
    R = np.eye(3)
    p = np.zeros(3)
    tmp = np.empty((3, 3))
    for i in range(N):
        for r in range(3):
            p[r] += R[r, 0] * offsets[i, 0] + R[r, 1] * offsets[i, 1] + R[r, 2] * offsets[i, 2]
        rotate_into(R, axis_rotation(axes[i, 0], axes[i, 1], axes[i, 2], theta[i]), tmp)
        R[:, :] = tmp
        Rw[i, :, :] = R
        pw[i, :] = p
    for r in range(3):
        pend[r] = p[r] + R[r, 0] * tool_off[0] + R[r, 1] * tool_off[1] + R[r, 2] * tool_off[2]
        for k in range(3):
            Rend[r, k] = R[r, 0] * tool_rot[0, k] + R[r, 1] * tool_rot[1, k] + R[r, 2] * tool_rot[2, k]


@njit(cache=True)
def _rotation_error(Rt, Re, out):
    """Rotation vector (world) taking Re to Rt; returns its angle."""
    E = Rt @ Re.T
    vx = 0.5 * (E[2, 1] - E[1, 2])
    vy = 0.5 * (E[0, 2] - E[2, 0])
    vz = 0.5 * (E[1, 0] - E[0, 1])
    sin = np.sqrt(vx * vx + vy * vy + vz * vz)
    cos = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    cos = min(1.0, max(-1.0, cos))
    angle = np.arctan2(sin, cos)
    if sin < 1e-4 and cos < 0.0:  # near pi: axis from the symmetric part, E ~ 2aa^T - I
        k = 0
        best = -1.0
        for j in range(3):
            d = E[j, j] + 1.0
            if d > best:
                best, k = d, j
        ax = np.empty(3)
        for j in range(3):
            ax[j] = 0.5 * (E[j, k] + E[k, j]) + (1.0 if j == k else 0.0)
        nrm = np.sqrt(ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
        for j in range(3):
            out[j] = ax[j] / nrm * angle
    else:
        scale = angle / sin if sin > 1e-12 else 1.0
        out[0], out[1], out[2] = vx * scale, vy * scale, vz * scale
    return angle


@njit(cache=True)
def _dls(J, e, z, mask, damping2, dq):
    """dq = z + J^T (J J^T + l^2 I)^-1 (e - J z) over the unmasked columns, via Cholesky."""
    A = np.zeros((6, 6))
    for r in range(6):
        for c in range(r + 1):
            acc = 0.0
            for k in range(N):
                if mask[k]:
                    acc += J[r, k] * J[c, k]
            A[r, c] = acc
        A[r, r] += damping2
    rhs = e.copy()
    for r in range(6):
        for k in range(N):
            if mask[k]:
                rhs[r] -= J[r, k] * z[k]
    # Cholesky A = L L^T (lower triangle of A holds L)
    for j in range(6):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        A[j, j] = np.sqrt(s)
        for i in range(j + 1, 6):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / A[j, j]
    y = np.empty(6)
    for i in range(6):
        s = rhs[i]
        for k in range(i):
            s -= A[i, k] * y[k]
        y[i] = s / A[i, i]
    for i in range(5, -1, -1):
        s = y[i]
        for k in range(i + 1, 6):
            s -= A[k, i] * y[k]
        y[i] = s / A[i, i]
    for k in range(N):
        if mask[k]:
            acc = z[k]
            for r in range(6):
                acc += J[r, k] * y[r]
            dq[k] = acc
        else:
            dq[k] = 0.0


@njit(cache=True)
def solve_one(arm, prm, T, theta0):
    """Iterate DLS on ``arm`` (:class:`ArmTables`) from theta0 (11,) radians toward the
    body-frame target T (4, 4), as ``prm`` (:class:`IKParams`) says.

    Returns (theta, position error m, orientation error rad, iterations, reason code).
    Stops when within tolerance, when the weighted error has not improved by 0.1 % for
    8 iterations (stalled), or after max_iterations.
    """
    offsets, axes, tool_off, tool_rot = arm.offsets, arm.axes, arm.tool_offset, arm.tool_rotation
    lower, upper, natural = arm.lower, arm.upper, arm.natural
    max_iterations, null_gain, damping, max_step = prm.max_iterations, prm.null_gain, prm.damping, prm.max_step
    pos_tol, ori_tol = prm.pos_tol, prm.ori_tol
    theta = theta0.copy()
    Rw = np.empty((N, 3, 3))
    pw = np.empty((N, 3))
    Re = np.empty((3, 3))
    pe = np.empty(3)
    eo = np.empty(3)
    e = np.empty(6)
    J = np.empty((6, N))
    z = np.empty(N)
    dq = np.empty(N)
    mask = np.ones(N, dtype=np.bool_)
    Rt = np.ascontiguousarray(T[:3, :3])
    w = prm.weight
    best = np.inf
    since_best = 0
    pn = 0.0
    on = 0.0
    reason = ITERATION_LIMIT
    it = 0
    for it in range(max_iterations + 1):
        _fk(offsets, axes, tool_off, tool_rot, theta, Rw, pw, Re, pe)
        for r in range(3):
            e[r] = T[r, 3] - pe[r]
        on = _rotation_error(Rt, Re, eo)
        pn = np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
        if pn <= pos_tol and (on <= ori_tol or w == 0.0):
            reason = CONVERGED
            break
        cost = pn + w * on
        if cost < best * 0.999:
            best = cost
            since_best = 0
        else:
            since_best += 1
            if since_best >= 8:
                reason = STALLED
                break
        if it == max_iterations:
            break
        for r in range(3):
            e[3 + r] = w * eo[r]
        for k in range(N):
            R = Rw[k]
            ax = R[0, 0] * axes[k, 0] + R[0, 1] * axes[k, 1] + R[0, 2] * axes[k, 2]
            ay = R[1, 0] * axes[k, 0] + R[1, 1] * axes[k, 1] + R[1, 2] * axes[k, 2]
            az = R[2, 0] * axes[k, 0] + R[2, 1] * axes[k, 1] + R[2, 2] * axes[k, 2]
            dx, dy, dz = pe[0] - pw[k, 0], pe[1] - pw[k, 1], pe[2] - pw[k, 2]
            J[0, k] = ay * dz - az * dy
            J[1, k] = az * dx - ax * dz
            J[2, k] = ax * dy - ay * dx
            J[3, k], J[4, k], J[5, k] = w * ax, w * ay, w * az
            z[k] = null_gain * (natural[k] - theta[k])
            mask[k] = True
        _dls(J, e, z, mask, damping * damping, dq)
        # Active set: joints on a limit and pushed outward sit this step out.
        again = False
        for k in range(N):
            if (theta[k] <= lower[k] + 1e-9 and dq[k] < 0.0) or (theta[k] >= upper[k] - 1e-9 and dq[k] > 0.0):
                mask[k] = False
                again = True
        if again:
            _dls(J, e, z, mask, damping * damping, dq)
        big = 0.0
        for k in range(N):
            big = max(big, abs(dq[k]))
        scale = 1.0 if big <= max_step else max_step / big
        for k in range(N):
            theta[k] = min(upper[k], max(lower[k], theta[k] + scale * dq[k]))
    return theta, pn, on, it, reason


@njit(cache=True)
def solve_with_restarts(arm, prm, T, theta0, starts):
    """solve_one from theta0, then from each row of ``starts`` (S, 11) until the result
    is within (prm.ok_pos, prm.ok_ori); returns the best try and the iterations of all tries."""
    weight = prm.weight
    best_theta, best_pn, best_on, total, best_reason = solve_one(arm, prm, T, theta0)
    s = 0
    while not (best_pn <= prm.ok_pos and (best_on <= prm.ok_ori or weight == 0.0)) and s < starts.shape[0]:
        th, pn, on, it, r = solve_one(arm, prm, T, starts[s])
        total += it
        if pn + weight * on < best_pn + weight * best_on:
            best_theta, best_pn, best_on, best_reason = th, pn, on, r
        s += 1
    return best_theta, best_pn, best_on, total, best_reason


@njit(cache=True)
def solve_batch(arm, prm, T, theta0, starts):
    """solve_with_restarts over a batch: T (B, 4, 4), theta0 (B, 11) radians, starts
    (S, 11) radians (S may be 0: no restarts).

    Returns theta (B, 11) radians, position errors (B,) m, orientation errors (B,)
    rad, iterations (B,), reason codes (B,) and the reached hand-center poses (B, 4, 4)."""
    B = T.shape[0]
    theta = np.empty((B, N))
    pos_err = np.empty(B)
    ori_err = np.empty(B)
    iterations = np.empty(B, dtype=np.int64)
    reason = np.empty(B, dtype=np.int64)
    reached = np.zeros((B, 4, 4))
    Rw = np.empty((N, 3, 3))
    pw = np.empty((N, 3))
    Re = np.empty((3, 3))
    pe = np.empty(3)
    for b in range(B):
        th, pn, on, it, r = solve_with_restarts(arm, prm, T[b], theta0[b], starts)
        theta[b] = th
        pos_err[b], ori_err[b], iterations[b], reason[b] = pn, on, it, r
        _fk(arm.offsets, arm.axes, arm.tool_offset, arm.tool_rotation, th, Rw, pw, Re, pe)
        reached[b, :3, :3] = Re
        reached[b, :3, 3] = pe
        reached[b, 3, 3] = 1.0
    return theta, pos_err, ori_err, iterations, reason, reached
