"""The ``model`` message (topic ``model/<actor>``, docs/protocol.md): an actor's
articulated structure and, optionally, its kinematic tree.

The tree keys (:data:`TREE_KEYS`: joint offsets, axes, fixed rotations and DOFs, the
sensors' offsets and radii, the body volumes and the hand length) were added within
version 1: they travel all together or not at all, and a message without them decodes
as before. With them a client computes forward kinematics and draws the body from the
message alone (:func:`prehension.kinematics.wire.actor_model`), so a recording does not
need the server version that made it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from prehension.protocol.errors import ValidationError
from prehension.protocol.fields import (
    check_float,
    check_int,
    check_int_list,
    check_name,
    check_str,
    check_str_list,
    f4_bytes,
    float_array,
    freeze,
)
from prehension.protocol.messages import VERSION, Message, Record, missing_key, set_field

__all__ = ["TREE_KEYS", "BodyVolume", "Model"]

#: The optional keys that carry the kinematic tree, in wire order: all or none.
TREE_KEYS = ("joint_offsets", "joint_axes", "joint_rotations", "joint_dof", "sensor_offsets",
             "sensor_radii", "volumes", "hand_length")

# Unit axes and rotation matrices survive float32 to ~1e-7; a writer that is off by more
# than this sends a different tree, not a rounded one.
_UNIT_TOL = 1e-3


@dataclass(frozen=True, slots=True, eq=False)
class BodyVolume(Record):
    """One body volume of a model: ``name`` (any str), ``shape`` and ``params`` as a
    scene object's (docs/objects.md "Frames, units, params"; read-only map), ``joint``
    the index of the joint that carries it (-1: the body frame, i.e. the model's
    ``base``), ``pose`` (4, 4) float32 pose of the primitive in that joint's frame,
    row-major, metres."""

    name: str
    shape: str
    params: Mapping[str, Any]
    joint: int
    pose: np.ndarray

    def __post_init__(self) -> None:
        check_str(self.name, "name")
        check_str(self.shape, "shape")
        if not isinstance(self.params, Mapping):
            raise ValidationError(f"expected a map, got {type(self.params).__name__}",
                                  reason="wrong_type", field="params")
        set_field(self, "params", freeze(self.params, "params"))
        check_int(self.joint, "joint", -1)
        set_field(self, "pose", float_array(self.pose, (4, 4), "pose"))

    def to_wire(self) -> dict[str, Any]:
        return {"name": self.name, "shape": self.shape, "params": self.params,
                "joint": self.joint, "pose": f4_bytes(self.pose)}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any], prefix: str = "") -> BodyVolume:
        if type(data) is not dict:
            raise ValidationError("expected a map", reason="wrong_type", field=prefix.rstrip("."))
        try:
            return cls(data["name"], data["shape"], data["params"], data["joint"], data["pose"])
        except KeyError as exc:
            raise missing_key(exc, prefix) from None
        except ValidationError as exc:
            exc.field = prefix + (exc.field or "")
            raise


@dataclass(frozen=True, slots=True, eq=False)
class Model(Message):
    """An actor's articulated structure, topic ``model/<actor>`` (sent when the actor
    appears or changes and at least once a second).

    Fields (n DOFs, k joints, m sensors):
        actor: actor name.
        dof_names: n str, the order of ``Posture.dofs``.
        dof_limits: (n, 2) float32 degrees, [lower, upper] per DOF, lower <= upper.
        joint_names: k str, the order of ``Posture.joints``.
        joint_parents: k ints, index of the parent joint or -1 for a root.
        sensor_names: m str, the order of ``Posture.sensors`` and ``active``.
        sensor_joint: m ints, index of the joint each sensor rides on.
        height: actor height, metres, > 0.
        base: (4, 4) float32 world pose of the actor (its body frame), row-major, metres.
    The kinematic tree (optional, all or none; :attr:`has_tree`), frames as in
    docs/model.md (every joint frame parallel to the body frame at rest):
        joint_offsets: (k, 3) float32 metres, each joint's origin in its parent's frame
            (a root's in the body frame). With the tree, parents precede children.
        joint_axes: (k, 3) float32, each joint's DOF axis in its own frame, unit for a
            joint with a DOF (any value, usually zero, for a fixed site).
        joint_rotations: (k, 3, 3) float32 proper rotations applied before the DOF's.
        joint_dof: k ints, the DOF index (into ``dof_names``) turning each joint, or -1;
            every DOF turns exactly one joint.
        sensor_offsets: (m, 3) float32 metres, each sensor's centre in its joint's frame.
        sensor_radii: (m,) float32 metres, >= 0.
        volumes: the body volumes (:class:`BodyVolume`), joints -1..k-1.
        hand_length: metres, > 0 (wrist to middle fingertip).
    Wire: float arrays as f4 bins; index lists as msgpack int arrays; volumes as an
    array of maps.
    """

    actor: str
    dof_names: tuple[str, ...]
    dof_limits: np.ndarray
    joint_names: tuple[str, ...]
    joint_parents: tuple[int, ...]
    sensor_names: tuple[str, ...]
    sensor_joint: tuple[int, ...]
    height: float
    base: np.ndarray
    joint_offsets: np.ndarray | None = None
    joint_axes: np.ndarray | None = None
    joint_rotations: np.ndarray | None = None
    joint_dof: tuple[int, ...] | None = None
    sensor_offsets: np.ndarray | None = None
    sensor_radii: np.ndarray | None = None
    volumes: tuple[BodyVolume, ...] | None = None
    hand_length: float | None = None

    TYPE: ClassVar[str] = "model"

    def __post_init__(self) -> None:
        check_name(self.actor, "actor")
        dof_names = check_str_list(self.dof_names, "dof_names")
        set_field(self, "dof_names", dof_names)
        limits = float_array(self.dof_limits, (len(dof_names), 2), "dof_limits")
        if (limits[:, 0] > limits[:, 1]).any():
            raise ValidationError("a lower limit exceeds its upper limit",
                                  reason="out_of_range", field="dof_limits")
        set_field(self, "dof_limits", limits)
        joint_names = check_str_list(self.joint_names, "joint_names")
        set_field(self, "joint_names", joint_names)
        k = len(joint_names)
        parents = check_int_list(self.joint_parents, "joint_parents", -1, k - 1)
        if len(parents) != k:
            raise ValidationError(f"expected {k} parents (one per joint), got {len(parents)}",
                                  reason="bad_shape", field="joint_parents")
        if any(p == i for i, p in enumerate(parents)):
            raise ValidationError("a joint is its own parent", reason="out_of_range",
                                  field="joint_parents")
        set_field(self, "joint_parents", parents)
        sensor_names = check_str_list(self.sensor_names, "sensor_names")
        set_field(self, "sensor_names", sensor_names)
        sensor_joint = check_int_list(self.sensor_joint, "sensor_joint", 0, k - 1)
        if len(sensor_joint) != len(sensor_names):
            raise ValidationError(f"expected {len(sensor_names)} joint indices (one per "
                                  f"sensor), got {len(sensor_joint)}", reason="bad_shape",
                                  field="sensor_joint")
        set_field(self, "sensor_joint", sensor_joint)
        height = check_float(self.height, "height")
        if height <= 0:
            raise ValidationError("height must be > 0", reason="out_of_range", field="height")
        set_field(self, "height", height)
        set_field(self, "base", float_array(self.base, (4, 4), "base"))
        present = [key for key in TREE_KEYS if getattr(self, key) is not None]
        if present:
            if len(present) < len(TREE_KEYS):
                missing = next(key for key in TREE_KEYS if getattr(self, key) is None)
                raise ValidationError(f"the kinematic tree keys come together ({present[0]} "
                                      "without this one)", reason="missing_key", field=missing)
            self._check_tree()

    def _check_tree(self) -> None:
        k, n, m = len(self.joint_names), len(self.dof_names), len(self.sensor_names)
        if any(p >= j for j, p in enumerate(self.joint_parents)):
            raise ValidationError("with a kinematic tree, every parent must precede its child",
                                  reason="out_of_range", field="joint_parents")
        set_field(self, "joint_offsets", float_array(self.joint_offsets, (k, 3), "joint_offsets"))
        dof = check_int_list(self.joint_dof, "joint_dof", -1, n - 1)
        if len(dof) != k:
            raise ValidationError(f"expected {k} DOF indices (one per joint), got {len(dof)}",
                                  reason="bad_shape", field="joint_dof")
        if sorted(d for d in dof if d >= 0) != list(range(n)):
            raise ValidationError("every DOF must turn exactly one joint", reason="out_of_range",
                                  field="joint_dof")
        set_field(self, "joint_dof", dof)
        axes = float_array(self.joint_axes, (k, 3), "joint_axes")
        turning = np.asarray(dof) >= 0
        if k and (np.abs(np.linalg.norm(axes[turning].astype(float), axis=1) - 1.0) > _UNIT_TOL).any():
            raise ValidationError("the axis of a joint with a DOF must be a unit vector",
                                  reason="out_of_range", field="joint_axes")
        set_field(self, "joint_axes", axes)
        rot = float_array(self.joint_rotations, (k, 3, 3), "joint_rotations")
        r = rot.astype(float)
        if k and ((np.abs(np.swapaxes(r, 1, 2) @ r - np.eye(3)) > _UNIT_TOL).any()
                  or (np.linalg.det(r) <= 0).any()):
            raise ValidationError("joint rotations must be proper rotation matrices",
                                  reason="out_of_range", field="joint_rotations")
        set_field(self, "joint_rotations", rot)
        set_field(self, "sensor_offsets", float_array(self.sensor_offsets, (m, 3), "sensor_offsets"))
        radii = float_array(self.sensor_radii, (m,), "sensor_radii")
        if (radii < 0).any():
            raise ValidationError("a sensor radius is negative", reason="out_of_range",
                                  field="sensor_radii")
        set_field(self, "sensor_radii", radii)
        set_field(self, "volumes", _volumes(self.volumes, k))
        hand = check_float(self.hand_length, "hand_length")
        if hand <= 0:
            raise ValidationError("hand_length must be > 0", reason="out_of_range",
                                  field="hand_length")
        set_field(self, "hand_length", hand)

    @property
    def has_tree(self) -> bool:
        """True when the message carries the kinematic tree (:data:`TREE_KEYS`)."""
        return self.joint_offsets is not None

    @property
    def topic(self) -> str:
        return "model/" + self.actor

    def to_wire(self) -> dict[str, Any]:
        out = {
            "v": VERSION,
            "type": "model",
            "actor": self.actor,
            "dof_names": list(self.dof_names),
            "dof_limits": f4_bytes(self.dof_limits),
            "joint_names": list(self.joint_names),
            "joint_parents": list(self.joint_parents),
            "sensor_names": list(self.sensor_names),
            "sensor_joint": list(self.sensor_joint),
            "height": self.height,
            "base": f4_bytes(self.base),
        }
        if self.has_tree:
            out.update({
                "joint_offsets": f4_bytes(self.joint_offsets),
                "joint_axes": f4_bytes(self.joint_axes),
                "joint_rotations": f4_bytes(self.joint_rotations),
                "joint_dof": list(self.joint_dof),
                "sensor_offsets": f4_bytes(self.sensor_offsets),
                "sensor_radii": f4_bytes(self.sensor_radii),
                "volumes": [v.to_wire() for v in self.volumes],
                "hand_length": self.hand_length,
            })
        return out

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Model:
        try:
            return cls(data["actor"], data["dof_names"], data["dof_limits"],
                       data["joint_names"], data["joint_parents"], data["sensor_names"],
                       data["sensor_joint"], data["height"], data["base"],
                       *(data.get(key) for key in TREE_KEYS))
        except KeyError as exc:
            raise missing_key(exc) from None


def _volumes(value: Any, k: int) -> tuple[BodyVolume, ...]:
    if not isinstance(value, list | tuple):
        raise ValidationError(f"expected an array, got {type(value).__name__}",
                              reason="wrong_type", field="volumes")
    out = []
    for i, v in enumerate(value):
        prefix = f"volumes[{i}]."
        if not isinstance(v, BodyVolume):
            v = BodyVolume.from_wire(v, prefix)
        if v.joint >= k:
            raise ValidationError(f"joint {v.joint} out of range (k = {k})",
                                  reason="out_of_range", field=prefix + "joint")
        out.append(v)
    return tuple(out)
