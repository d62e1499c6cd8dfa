"""Forward kinematics of an :class:`~prehension.kinematics.model.ActorModel`, batched.

The joint tree is walked level by level (all joints at the same depth at once), so the
Python loop runs once per tree depth (~17), not once per joint, and every level is
one numpy operation over the whole batch of postures.

This is the readable definition, numpy only: clients, the glove daemon and tests use it
without loading numba. The server's one-posture hot paths call the compiled walk,
:func:`prehension.server.kernels.fk.forward_kinematics_one`, by name (equal within
1e-12, tests/server/kernels/test_fk.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from prehension.kinematics.model import ActorModel, ModelError


@dataclass(frozen=True)
class Frames:
    """World frames of every joint for a batch of postures.

    ``rotations`` (..., J, 3, 3) and ``positions`` (..., J, 3) metres; the leading
    shape is the batch shape of the posture array given to :func:`forward_kinematics`.
    """

    rotations: np.ndarray
    positions: np.ndarray

    def pose(self, joint: int) -> np.ndarray:
        """(..., 4, 4) homogeneous pose of one joint."""
        out = np.zeros(self.positions.shape[:-2] + (4, 4))
        out[..., :3, :3] = self.rotations[..., joint, :, :]
        out[..., :3, 3] = self.positions[..., joint, :]
        out[..., 3, 3] = 1.0
        return out


@dataclass(frozen=True, eq=False)
class _Plan:
    """Precomputed per model: levels of joints, and the axes' cross-product matrices."""

    levels: tuple[tuple[np.ndarray, np.ndarray], ...]  # (joints, parents) per depth
    skew: np.ndarray  # (J, 3, 3) K = [axis]x
    skew2: np.ndarray  # (J, 3, 3) K @ K
    dof_of_joint: np.ndarray  # (J,) dof index, sites point at a zero column (n)


@lru_cache(maxsize=64)
def _plan(model: ActorModel) -> _Plan:
    parents = model.joint_parent
    depth = np.zeros(len(parents), int)
    for j, p in enumerate(parents):  # parents always precede children
        depth[j] = 0 if p < 0 else depth[p] + 1
    levels = tuple((np.flatnonzero(depth == d), parents[depth == d]) for d in range(depth.max() + 1))
    a = model.joint_axis
    K = np.zeros((len(a), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    dof = np.where(model.joint_dof >= 0, model.joint_dof, model.n_dofs)
    return _Plan(levels, K, K @ K, dof)


def axis_rotations(skew: np.ndarray, skew2: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., J, 3, 3) rotations by ``angles_rad`` (..., J) about unit axes
    given by their cross-product matrices; a zero axis gives the identity."""
    s = np.sin(angles_rad)[..., None, None]
    c = np.cos(angles_rad)[..., None, None]
    return np.eye(3) + s * skew + (1.0 - c) * skew2


def forward_kinematics(model: ActorModel, q_deg: np.ndarray, base: np.ndarray | None = None) -> Frames:
    """World frames of all joints.

    q_deg: (..., n) degrees in ``model.dof_names`` order. base: (4, 4) or (..., 4, 4)
    pose of the body frame in the world (default identity: results in the body frame).
    Raises ModelError on a wrong shape or non-finite values.
    """
    q = np.asarray(q_deg, float)
    if q.shape[-1:] != (model.n_dofs,):
        raise ModelError(f"posture must have {model.n_dofs} values in its last axis, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ModelError("posture contains non-finite values")
    plan = _plan(model)
    batch = q.shape[:-1]
    angles = np.concatenate([np.radians(q), np.zeros(batch + (1,))], axis=-1)[..., plan.dof_of_joint]
    local = model.joint_rotation @ axis_rotations(plan.skew, plan.skew2, angles)
    J = len(model.joint_names)
    rot = np.empty(batch + (J, 3, 3))
    pos = np.empty(batch + (J, 3))
    if base is None:
        base_r = np.broadcast_to(np.eye(3), batch + (3, 3))
        base_p = np.zeros(batch + (3,))
    else:
        base = np.asarray(base, float)
        base_r = np.broadcast_to(base[..., :3, :3], batch + (3, 3))
        base_p = np.broadcast_to(base[..., :3, 3], batch + (3,))
    offsets = model.joint_offset
    for joints, parents in plan.levels:
        if parents[0] < 0:  # roots: children of the body frame
            pr, pp = base_r[..., None, :, :], base_p[..., None, :]
        else:
            pr, pp = rot[..., parents, :, :], pos[..., parents, :]
        rot[..., joints, :, :] = pr @ local[..., joints, :, :]
        pos[..., joints, :] = pp + (pr @ offsets[joints][:, :, None])[..., 0]
    return Frames(rot, pos)


def sensor_spheres(model: ActorModel, frames: Frames) -> np.ndarray:
    """(..., m, 4): world x, y, z and radius of every sensor."""
    j = model.sensor_joint
    centres = frames.positions[..., j, :] + (frames.rotations[..., j, :, :] @ model.sensor_offset[:, :, None])[..., 0]
    radius = np.broadcast_to(model.sensor_radius, centres.shape[:-1])
    return np.concatenate([centres, radius[..., None]], axis=-1)


def volume_poses(model: ActorModel, frames: Frames, base: np.ndarray | None = None) -> np.ndarray:
    """(..., V, 4, 4) world poses of the body volumes (joint -1 volumes ride on ``base``)."""
    batch = frames.positions.shape[:-2]
    out = np.empty(batch + (len(model.volumes), 4, 4))
    base = np.eye(4) if base is None else np.asarray(base, float)
    for i, v in enumerate(model.volumes):
        carrier = base if v.joint < 0 else frames.pose(v.joint)
        out[..., i, :, :] = carrier @ v.local_pose
    return out


def hand_center_pose(model: ActorModel, q_deg: np.ndarray, side: str, base: np.ndarray | None = None) -> np.ndarray:
    """(..., 4, 4) pose of one hand's hand-center frame (X fingers, Z out of the palm)."""
    return forward_kinematics(model, q_deg, base).pose(model.hand_center_joint(side))
