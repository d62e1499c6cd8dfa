"""Export one side's arm and hand chain as URDF.

The URDF root link ``body`` is the actor's body frame (floor between the feet, X
forward, Z up), so a target expressed in the body frame means the same thing to
prehension's IK and to any URDF tool (pinocchio, ikpy, RViz). Every DOF is a revolute
joint named like the DOF (limits in radians); fingertips and the hand center are fixed
joints; the hand center's fixed joint carries its rotation as rpy.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from prehension.kinematics.model import PREFIX, ActorModel, _side
from prehension.kinematics.spatial import matrix_to_rpy


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy in radians (fixed X, then Y, then Z: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return tuple(math.radians(v) for v in matrix_to_rpy(r))


def _f(values) -> str:
    return " ".join(f"{v + 0.0:.9g}" for v in values)  # + 0.0: no "-0"


def chain_joints(model: ActorModel, side: str) -> list[int]:
    """Joint indices of one side (arm, hand, sites), in model order (parents first)."""
    prefix = PREFIX[_side(side)]
    return [j for j, name in enumerate(model.joint_names) if name.startswith(prefix)]


def to_urdf(model: ActorModel, side: str = "right") -> str:
    """URDF text of one side's chain rooted at the body frame."""
    joints = chain_joints(model, side)
    name = f"prehension_{side}_arm"
    out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(name)}>",
           f"  <!-- height {model.height:.4f} m, hand length {model.hand_length:.4f} m; root = body frame -->",
           '  <link name="body"/>']
    for j in joints:
        jname = model.joint_names[j]
        parent = model.joint_parent[j]
        parent_link = "body" if parent < 0 else f"{model.joint_names[parent]}_link"
        out.append(f'  <link name="{jname}_link"/>')
        dof = model.joint_dof[j]
        kind = "revolute" if dof >= 0 else "fixed"
        out.append(f'  <joint name="{jname}" type="{kind}">')
        out.append(f'    <parent link="{parent_link}"/>')
        out.append(f'    <child link="{jname}_link"/>')
        out.append(f'    <origin xyz="{_f(model.joint_offset[j])}" rpy="{_f(_rpy(model.joint_rotation[j]))}"/>')
        if dof >= 0:
            lo, hi = np.radians(model.dof_limits[dof])
            out.append(f'    <axis xyz="{_f(model.joint_axis[j])}"/>')
            out.append(f'    <limit lower="{lo:.9g}" upper="{hi:.9g}" effort="10" velocity="10"/>')
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"
