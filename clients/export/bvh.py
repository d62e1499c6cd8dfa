"""BVH export of one actor of a recording (Biovision hierarchy + motion).

Mapping (docs/clients.md "BVH mapping"):

* Axes: BVH is Y-up. A world vector (x, y, z) (Z up) is written as (x, z, -y), i.e.
  ``v_bvh = C v_world`` with ``C = Rx(-90°)``. Blender's BVH import with its default
  axes (forward -Z, up Y) therefore gives back the world coordinates exactly.
  Lengths are metres (times ``scale``).
* Hierarchy: a root ``body`` (the body frame: the point on the floor between the feet,
  posed by the model's ``base``) with 6 channels ``Xposition Yposition Zposition
  Zrotation Xrotation Yrotation``; under it the model's joints in model order, each a
  JOINT with the three channels ``Zrotation Xrotation Yrotation`` (R = Rz·Rx·Ry).
  Blender's importer accepts only 0 or 3 rotation channels per joint (it looks the
  order up in a table of full permutations), so single-channel joints are not an
  option. A joint whose DOF axis is ±X, ±Y or ±Z in the BVH frame carries its DOF, in
  degrees, in that axis' channel, negated when the axis points the negative way (e.g.
  ``r_shoulder_flexion``, axis −Y in the world = +Z in BVH: ``Zrotation = +q``;
  ``r_clav_abduct``, axis −X: ``Xrotation = −q``), and 0 in the two others. A joint
  with another axis (the thumb's twist and abduct) carries the ZXY Euler angles of its
  rotation. Sites without a DOF that carry children (``pelvis``, ``neck``) have the
  three channels at 0. Sites without children (``head``, fingertips, hand centers) are
  ``End Site`` entries.
* Offsets: a joint's OFFSET is its rest offset from its parent, measured from the
  recording itself (``R_parent^T (p_joint − p_parent)`` with the world rotations from
  the DOFs), so it is right whatever the actor's height and hand length.
* Motion: one frame per ``1/fps`` from the first posture to the last, each the latest
  posture at that time (sample and hold); Euler channels are unwrapped over time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from prehension import protocol
from prehension.clients.timeline import Timeline, actor_model, frame_times
from prehension.kinematics.fk import forward_kinematics
from prehension.kinematics.model import ActorModel

log = logging.getLogger(__name__)

__all__ = ["C_WORLD_TO_BVH", "BvhJoint", "bvh_skeleton", "bvh_text", "euler_zxy", "default_fps"]

#: BVH (Y up) from world (Z up): (x, y, z) -> (x, z, -y).
C_WORLD_TO_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_C = C_WORLD_TO_BVH
_AXIS_NAMES = "XYZ"
_EULER = ("Zrotation", "Xrotation", "Yrotation")


@dataclass
class BvhJoint:
    """One BVH node: ``name``, ``parent`` (index into the node list, -1 for the root),
    ``offset`` (3,) BVH frame metres, ``channels`` (names), ``end_site`` (True: an
    End Site, no channels), ``model_joint`` (index in the model's joints, -1 for the
    root). For a joint whose DOF axis is a BVH axis: ``dof_channel``, the index in
    ``channels`` that carries the DOF, and its ``sign`` (+1/-1); else ``dof_channel``
    is -1 (Euler angles, or zeros for a site)."""

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    end_site: bool
    model_joint: int
    dof_channel: int = -1
    sign: float = 1.0


def euler_zxy(r: np.ndarray) -> np.ndarray:
    """(..., 3) angles (z, x, y) in radians with ``r = Rz(z) Rx(x) Ry(y)``, r (..., 3, 3)."""
    x = np.arcsin(np.clip(r[..., 2, 1], -1.0, 1.0))
    y = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    z = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    return np.stack([z, x, y], axis=-1)


def bvh_skeleton(msg: protocol.Model, postures: list[protocol.Posture],
                 bases: np.ndarray | None = None) -> tuple[list[BvhJoint], ActorModel]:
    """The BVH nodes of an actor and its kinematic model (from the model message's tree,
    :func:`prehension.clients.timeline.actor_model`; see the module docstring).
    ``postures`` (at least one) give the offsets; ``bases`` (len(postures), 4, 4) the
    actor's base pose at each (default: ``msg.base`` for all)."""
    ref = actor_model(msg)
    if bases is None:
        bases = np.broadcast_to(np.asarray(msg.base, float), (len(postures), 4, 4))
    pick = np.arange(0, len(postures), max(1, len(postures) // 50))[:50]
    sample = [postures[i] for i in pick]
    base = np.asarray(bases, float)[pick][:, None]  # (S, 1, 4, 4)
    frames = forward_kinematics(ref, np.array([p.dofs for p in sample], float), base[:, 0])
    joints_world = np.array([p.joints for p in sample], float)  # (S, J, 3)
    parents = np.asarray(ref.joint_parent)
    parent_pos = np.where(parents[None, :, None] >= 0, joints_world[:, np.maximum(parents, 0)], base[..., :3, 3])
    parent_rot = np.where(parents[None, :, None, None] >= 0, frames.rotations[:, np.maximum(parents, 0)],
                          base[..., :3, :3])
    local = np.einsum("sjba,sjb->sja", parent_rot, joints_world - parent_pos)  # R^T d
    offsets = np.median(local, axis=0)
    spread = np.abs(local - offsets).max()
    if spread > 2e-3:
        log.warning("actor %s: joint offsets vary by up to %.1f mm over the recording", msg.actor, 1e3 * spread)
    has_children = np.zeros(len(parents), bool)
    has_children[parents[parents >= 0]] = True
    nodes = [BvhJoint("body", -1, np.zeros(3),
                      ("Xposition", "Yposition", "Zposition") + _EULER, False, -1)]
    node_of_joint: dict[int, int] = {}
    for j, name in enumerate(ref.joint_names):
        parent_node = 0 if parents[j] < 0 else node_of_joint[int(parents[j])]
        offset = _C @ offsets[j]
        dof = int(ref.joint_dof[j])
        if dof < 0:
            if has_children[j]:
                nodes.append(BvhJoint(name, parent_node, offset, _EULER, False, j))
            else:
                nodes.append(BvhJoint(name, parent_node, offset, (), True, j))
        else:
            axis = _C @ ref.joint_axis[j]
            k = int(np.argmax(np.abs(axis)))
            aligned = abs(abs(axis[k]) - 1.0) < 1e-9 and np.allclose(ref.joint_rotation[j], np.eye(3))
            if aligned:
                nodes.append(BvhJoint(name, parent_node, offset, _EULER, False, j,
                                      _EULER.index(_AXIS_NAMES[k] + "rotation"), float(np.sign(axis[k]))))
            else:
                nodes.append(BvhJoint(name, parent_node, offset, _EULER, False, j))
        node_of_joint[j] = len(nodes) - 1
    return _depth_first(nodes), ref


def _depth_first(nodes: list[BvhJoint]) -> list[BvhJoint]:
    """Nodes in file order (depth first, children in model order), parents re-indexed:
    the MOTION columns must follow the order in which the hierarchy lists channels."""
    children: dict[int, list[int]] = {}
    for i, n in enumerate(nodes):
        children.setdefault(n.parent, []).append(i)
    order: list[int] = []
    stack = [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children.get(i, [])))
    new_index = {old: new for new, old in enumerate(order)}
    out = []
    for old in order:
        n = nodes[old]
        out.append(BvhJoint(n.name, new_index.get(n.parent, -1), n.offset, n.channels, n.end_site,
                            n.model_joint, n.dof_channel, n.sign))
    return out


def default_fps(postures: list[protocol.Posture]) -> float:
    """The posture rate: 1 / the median interval between postures (60 when unknown),
    within 1..1000 Hz."""
    if len(postures) < 2:
        return 60.0
    dt = np.diff([p.t_ns for p in postures])
    dt = dt[dt > 0]
    if not len(dt):
        return 60.0
    return float(np.clip(1e9 / np.median(dt), 1.0, 1000.0))


def bvh_text(timeline: Timeline, actor: str, *, fps: float | None = None, scale: float = 1.0) -> tuple[str, dict]:
    """The BVH file of ``actor`` and a summary ``{actor, frames, fps, channels, joints}``.
    Raises ExportError for an unknown actor, or for an old recording without a kinematic
    tree whose layout is not this version's model."""
    timeline.check_actors([actor])
    postures = timeline.postures[actor]
    first = timeline.model_at(actor, postures[0].t_ns)
    all_bases = np.array([np.asarray(timeline.model_at(actor, p.t_ns).base, float) for p in postures])
    nodes, ref = bvh_skeleton(first, postures, all_bases)
    fps = default_fps(postures) if fps is None else float(fps)
    times = frame_times(timeline, fps, actor)
    chosen = [timeline.posture_at(actor, int(t)) for t in times]
    q = np.array([p.dofs for p in chosen], float)  # (F, n) degrees
    bases = np.array([np.asarray(timeline.model_at(actor, p.t_ns).base, float) for p in chosen])
    if any(timeline.model_at(actor, p.t_ns).height != first.height for p in chosen):
        log.warning("actor %s changes height during the recording; the BVH keeps the first skeleton", actor)
    frames = forward_kinematics(ref, q, None)  # body-frame rotations of every joint
    columns: list[np.ndarray] = []
    # root: body frame pose in BVH coordinates
    root_pos = np.einsum("ab,fb->fa", _C, bases[:, :3, 3]) * scale
    root_rot = _C @ bases[:, :3, :3] @ _C.T
    columns += [root_pos[:, 0], root_pos[:, 1], root_pos[:, 2]]
    columns += list(_euler_degrees(root_rot))
    parents = np.asarray(ref.joint_parent)
    for node in nodes[1:]:
        if node.end_site:
            continue
        j = node.model_joint
        if node.dof_channel >= 0:
            three = [np.zeros(len(q))] * 3
            three[node.dof_channel] = node.sign * q[:, int(ref.joint_dof[j])]
            columns += three
            continue
        # local rotation = R_parent^T R_joint (body frame), then into BVH axes
        r_joint = frames.rotations[:, j]
        r_parent = frames.rotations[:, parents[j]] if parents[j] >= 0 else np.eye(3)
        local = np.swapaxes(r_parent, -1, -2) @ r_joint
        columns += list(_euler_degrees(_C @ local @ _C.T))
    motion = np.stack(columns, axis=1)
    lines = ["HIERARCHY"]
    _write_node(lines, nodes, 0, 0, scale)
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    summary = {"actor": actor, "frames": int(len(motion)), "fps": fps, "channels": int(motion.shape[1]),
               "joints": sum(1 for n in nodes if not n.end_site)}
    return "\n".join(lines) + "\n", summary


def _euler_degrees(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e = np.unwrap(euler_zxy(r), axis=0)
    e = np.degrees(e)
    e[np.abs(e) < 1e-9] = 0.0
    return e[:, 0], e[:, 1], e[:, 2]


def _write_node(lines: list[str], nodes: list[BvhJoint], i: int, depth: int, scale: float) -> None:
    node, pad = nodes[i], "  " * depth
    off = " ".join(f"{v * scale:.6f}" for v in node.offset)
    if node.end_site:
        lines += [f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {off}", f"{pad}}}"]
        return
    lines.append(f"{pad}{'ROOT' if node.parent < 0 else 'JOINT'} {node.name}")
    lines += [f"{pad}{{", f"{pad}  OFFSET {off}",
              f"{pad}  CHANNELS {len(node.channels)} {' '.join(node.channels)}"]
    for k, child in enumerate(nodes):
        if child.parent == i:
            _write_node(lines, nodes, k, depth + 1, scale)
    lines.append(f"{pad}}}")
