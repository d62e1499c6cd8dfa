"""The one bridge between an :class:`~prehension.kinematics.model.ActorModel` and the
wire's ``model/<actor>`` message (:class:`prehension.protocol.Model`), both ways.

:func:`model_message` writes the whole kinematic tree into the message (joint offsets,
axes, fixed rotations and DOFs, sensor offsets and radii, body volumes, hand length);
:func:`actor_model` reads it back, so a client runs :mod:`prehension.kinematics.fk` on
the tree it received, whatever server version sent it. The tree travels as float32:
positions come back within ~1e-7 m of the sender's.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from prehension import protocol
from prehension.kinematics.errors import ModelError
from prehension.kinematics.model import ActorModel, Volume
from prehension.protocol.fields import thaw

__all__ = ["model_message", "actor_model"]


def model_message(actor: str, model: ActorModel, base: np.ndarray) -> protocol.Model:
    """The ``model/<actor>`` message of ``model`` standing at ``base`` (4, 4) world pose,
    with its kinematic tree."""
    m = model
    return protocol.Model(actor, m.dof_names, m.dof_limits, m.joint_names, tuple(int(p) for p in m.joint_parent),
                          m.sensor_names, tuple(int(j) for j in m.sensor_joint), m.height, base, **_tree(m))


@lru_cache(maxsize=64)
def _tree(model: ActorModel) -> dict[str, Any]:
    # Once per model, not once per message (the server sends one a second per actor):
    # read-only float32 arrays and BodyVolume records are taken by Model without a copy.
    def f4(a: np.ndarray) -> np.ndarray:
        out = np.ascontiguousarray(a, np.float32)
        out.flags.writeable = False
        return out

    return {
        "joint_offsets": f4(model.joint_offset), "joint_axes": f4(model.joint_axis),
        "joint_rotations": f4(model.joint_rotation), "joint_dof": tuple(int(d) for d in model.joint_dof),
        "sensor_offsets": f4(model.sensor_offset), "sensor_radii": f4(model.sensor_radius),
        "volumes": tuple(protocol.BodyVolume(v.name, v.shape, v.params, v.joint, f4(v.local_pose))
                         for v in model.volumes),
        "hand_length": float(model.hand_length),
    }


def actor_model(msg: protocol.Model) -> ActorModel:
    """The ActorModel described by a model message's kinematic tree (float64, read-only
    arrays; DOF axes renormalised after float32). Raises ModelError when the message
    carries no tree (``msg.has_tree`` is False: a sender older than the tree keys)."""
    if not msg.has_tree:
        raise ModelError(f"the model message of {msg.actor!r} carries no kinematic tree")
    joint_dof = np.array(msg.joint_dof, dtype=int)
    axes = np.array(msg.joint_axes, dtype=float)
    turning = joint_dof >= 0
    axes[turning] /= np.linalg.norm(axes[turning], axis=1)[:, None]
    dof_joint = np.empty(len(msg.dof_names), dtype=int)
    dof_joint[joint_dof[turning]] = np.flatnonzero(turning)
    volumes = tuple(Volume(v.name, v.shape, thaw(v.params), v.joint, _frozen(v.pose))
                    for v in msg.volumes)
    return ActorModel(
        height=msg.height, hand_length=msg.hand_length,
        joint_names=msg.joint_names, joint_parent=_frozen(msg.joint_parents, int),
        joint_offset=_frozen(msg.joint_offsets), joint_axis=_frozen(axes),
        joint_rotation=_frozen(msg.joint_rotations), joint_dof=_frozen(joint_dof, int),
        dof_names=msg.dof_names, dof_limits=_frozen(msg.dof_limits), dof_joint=_frozen(dof_joint, int),
        sensor_names=msg.sensor_names, sensor_joint=_frozen(msg.sensor_joint, int),
        sensor_offset=_frozen(msg.sensor_offsets), sensor_radius=_frozen(msg.sensor_radii),
        volumes=volumes,
    )


def _frozen(a: Any, dtype: type = float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out
