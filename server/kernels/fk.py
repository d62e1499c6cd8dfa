"""Compiled forward kinematics of one posture of a whole actor (live frames).

``prehension.kinematics.fk.forward_kinematics`` walks the tree level by level in numpy, which
is right for batches but costs ~0.3 ms of dispatch for one posture; a glove frame needs
the new arm's frames once before the fingers are placed. This kernel computes the same
frames (same formulas: Rodrigues ``I + sin θ K + (1 − cos θ) K²``, parent ∘ joint
rotation ∘ axis rotation) joint by joint; results equal numpy's within 1e-12 (numpy's
3×3 products go through BLAS, whose rounding may differ in the last bit). Tested in
tests/server/kernels/test_fk.py.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit

from prehension.kinematics.fk import Frames
from prehension.kinematics.model import ActorModel, ModelError


@lru_cache(maxsize=64)
def _tables(model: ActorModel):
    a = model.joint_axis
    K = np.zeros((len(a), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    parent = np.asarray(model.joint_parent, dtype=np.int64)
    if np.any(parent >= np.arange(len(parent))):
        raise ModelError("joint parents must precede their children")
    return (parent, np.ascontiguousarray(model.joint_rotation, dtype=np.float64), K, K @ K,
            np.ascontiguousarray(model.joint_offset, dtype=np.float64), np.asarray(model.joint_dof, dtype=np.int64))


@njit(cache=True)
def _frames(parent, joint_rotation, skew, skew2, offsets, dof, q_rad, base_R, base_p):
    J = parent.shape[0]
    rot = np.empty((J, 3, 3))
    pos = np.empty((J, 3))
    A = np.empty((3, 3))
    L = np.empty((3, 3))
    for j in range(J):
        p = parent[j]
        PR = base_R if p < 0 else rot[p]
        PP = base_p if p < 0 else pos[p]
        t = q_rad[dof[j]] if dof[j] >= 0 else 0.0
        s, c1 = np.sin(t), 1.0 - np.cos(t)
        for r in range(3):
            for k in range(3):
                A[r, k] = ((1.0 if r == k else 0.0) + s * skew[j, r, k]) + c1 * skew2[j, r, k]
        for r in range(3):
            for k in range(3):
                L[r, k] = joint_rotation[j, r, 0] * A[0, k] + joint_rotation[j, r, 1] * A[1, k] \
                    + joint_rotation[j, r, 2] * A[2, k]
        for r in range(3):
            for k in range(3):
                rot[j, r, k] = PR[r, 0] * L[0, k] + PR[r, 1] * L[1, k] + PR[r, 2] * L[2, k]
            pos[j, r] = PP[r] + (PR[r, 0] * offsets[j, 0] + PR[r, 1] * offsets[j, 1] + PR[r, 2] * offsets[j, 2])
    return rot, pos


@lru_cache(maxsize=64)
def _state_tables(model: ActorModel):
    """Sensor and body-volume carriers of a model, for :func:`actor_state`."""
    from prehension.objects import make_object

    vol_joint = np.array([v.joint for v in model.volumes], dtype=np.int64)
    vol_local = np.ascontiguousarray(np.array([v.local_pose for v in model.volumes], dtype=np.float64).reshape(-1, 4, 4))
    shapes = [make_object(v.shape, v.params) for v in model.volumes]  # at the identity pose
    vol_centre = np.array([o.center for o in shapes], dtype=np.float64).reshape(-1, 3)
    vol_radius = np.array([o.bounding_radius for o in shapes], dtype=np.float64)
    return (np.asarray(model.sensor_joint, dtype=np.int64), np.ascontiguousarray(model.sensor_offset, dtype=np.float64),
            np.ascontiguousarray(model.sensor_radius, dtype=np.float64), vol_joint, vol_local, vol_centre, vol_radius)


@njit(cache=True)
def _state(parent, joint_rotation, skew, skew2, offsets, dof, q_rad, base_R, base_p,
           sensor_joint, sensor_offset, sensor_radius, vol_joint, vol_local, vol_centre, vol_radius):
    rot, pos = _frames(parent, joint_rotation, skew, skew2, offsets, dof, q_rad, base_R, base_p)
    m = sensor_joint.shape[0]
    spheres = np.empty((m, 4))
    for i in range(m):
        j = sensor_joint[i]
        for r in range(3):
            spheres[i, r] = pos[j, r] + (rot[j, r, 0] * sensor_offset[i, 0] + rot[j, r, 1] * sensor_offset[i, 1]
                                         + rot[j, r, 2] * sensor_offset[i, 2])
        spheres[i, 3] = sensor_radius[i]
    V = vol_joint.shape[0]
    vols = np.zeros((V, 4, 4))
    for v in range(V):
        j = vol_joint[v]
        CR = base_R if j < 0 else rot[j]
        CP = base_p if j < 0 else pos[j]
        for r in range(3):
            for k in range(4):
                vols[v, r, k] = CR[r, 0] * vol_local[v, 0, k] + CR[r, 1] * vol_local[v, 1, k] \
                    + CR[r, 2] * vol_local[v, 2, k]
            vols[v, r, 3] += CP[r]
        vols[v, 3, 3] = 1.0
    # the volumes' bounding spheres, and one sphere around everything (the actor's bound)
    vsph = np.empty((V, 4))
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for v in range(V):
        for r in range(3):
            vsph[v, r] = vols[v, r, 0] * vol_centre[v, 0] + vols[v, r, 1] * vol_centre[v, 1] \
                + vols[v, r, 2] * vol_centre[v, 2] + vols[v, r, 3]
            lo[r] = min(lo[r], vsph[v, r])
            hi[r] = max(hi[r], vsph[v, r])
        vsph[v, 3] = vol_radius[v]
    for i in range(m):
        for r in range(3):
            lo[r] = min(lo[r], spheres[i, r])
            hi[r] = max(hi[r], spheres[i, r])
    bound = np.zeros(4)
    for r in range(3):
        bound[r] = 0.5 * (lo[r] + hi[r])
    for v in range(V):
        d = np.sqrt((vsph[v, 0] - bound[0]) ** 2 + (vsph[v, 1] - bound[1]) ** 2 + (vsph[v, 2] - bound[2]) ** 2)
        bound[3] = max(bound[3], d + vsph[v, 3])
    for i in range(m):
        d = np.sqrt((spheres[i, 0] - bound[0]) ** 2 + (spheres[i, 1] - bound[1]) ** 2
                    + (spheres[i, 2] - bound[2]) ** 2)
        bound[3] = max(bound[3], d + spheres[i, 3])
    return rot, pos, spheres, vols, vsph, bound


class ActorState(NamedTuple):
    """One posture of an actor, world frame: ``frames``; ``spheres`` (m, 4) sensor
    centres and radii; ``volume_poses`` (V, 4, 4); ``volume_spheres`` (V, 4) the body
    volumes' bounding spheres; ``bound`` (4,) a sphere (centre, radius) enclosing every
    sensor and volume sphere, about the centre of their bounding box."""

    frames: Frames
    spheres: np.ndarray
    volume_poses: np.ndarray
    volume_spheres: np.ndarray
    bound: np.ndarray


def actor_state(model: ActorModel, q_deg: np.ndarray, base: np.ndarray) -> ActorState:
    """Everything ``Actor.refresh`` needs of one posture in one compiled call: equal to
    ``forward_kinematics`` + ``sensor_spheres`` + ``volume_poses`` within 1e-12."""
    q = np.asarray(q_deg, dtype=np.float64)
    if q.shape != (model.n_dofs,) or not math.isfinite(q.sum()):  # a NaN or Inf makes the sum non-finite
        raise ModelError(f"posture must be {model.n_dofs} finite values, got shape {q.shape}")
    B = np.asarray(base, dtype=np.float64)
    joints, sensors = _all_tables(model)
    rot, pos, spheres, vols, vsph, bound = _state(*joints, np.radians(q), np.ascontiguousarray(B[:3, :3]),
                                                  np.ascontiguousarray(B[:3, 3]), *sensors)
    return ActorState(Frames(rot, pos), spheres, vols, vsph, bound)


@lru_cache(maxsize=64)
def _all_tables(model: ActorModel):
    return _tables(model), _state_tables(model)


def forward_kinematics_one(model: ActorModel, q_deg: np.ndarray, base: np.ndarray | None = None) -> Frames:
    """World frames of every joint for one posture q_deg (n,) degrees, base (4, 4) world
    pose of the body frame (identity by default). Raises ModelError on a wrong shape or
    non-finite values (like :func:`prehension.kinematics.fk.forward_kinematics`)."""
    q = np.asarray(q_deg, dtype=np.float64)
    if q.shape != (model.n_dofs,) or not np.all(np.isfinite(q)):
        raise ModelError(f"posture must be {model.n_dofs} finite values, got shape {q.shape}")
    B = np.eye(4) if base is None else np.asarray(base, dtype=np.float64)
    rot, pos = _frames(*_tables(model), np.radians(q), np.ascontiguousarray(B[:3, :3]), np.ascontiguousarray(B[:3, 3]))
    return Frames(rot, pos)
