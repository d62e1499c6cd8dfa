"""One hand's kinematics relative to its wrist: the subtree the fingers move and the
sensors it carries (the arm is still while the fingers close or follow a glove).

:func:`hand_kinematics` builds the tables once per model and side;
:func:`hand_sensor_centres` places the sensors for a batch of postures (compiled:
``prehension.server.kernels.hand.sensor_centres``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from prehension.kinematics.model import PREFIX, ActorModel
from prehension.server.errors import ServerError
from prehension.server.kernels.hand import HandTables
from prehension.server.kernels.hand import sensor_centres as kernel_sensor_centres


class SensorError(ServerError):
    """Malformed hand or closing input (unknown side, wrong posture shape)."""


@dataclass(frozen=True, eq=False)
class HandKinematics:
    """FK of one hand's subtree relative to its wrist frame; parents come before
    children. ``tables`` holds the kernels' view of the same arrays."""

    joints: np.ndarray  # (h,) model joint indices, parents before children
    parent: np.ndarray  # (h,) index into ``joints`` or -1 for the wrist
    offsets: np.ndarray  # (h, 3)
    axes: np.ndarray  # (h, 3)
    dof: np.ndarray  # (h,) model DOF index or -1
    sensors: np.ndarray  # (m,) model sensor indices carried by the hand subtree or the wrist
    sensor_joint: np.ndarray  # (m,) index into ``joints``, or -1 for the wrist
    sensor_offset: np.ndarray  # (m, 3)
    sensor_radius: np.ndarray  # (m,)
    wrist: int  # model joint index of the wrist (wrist_pivot)
    tables: HandTables


@lru_cache(maxsize=64)
def hand_kinematics(model: ActorModel, side: str) -> HandKinematics:
    """The hand ``side`` of ``model`` (cached per model and side; read-only)."""
    if side not in PREFIX:
        raise SensorError(f"unknown side {side!r}")
    wrist = model.joint(PREFIX[side] + "wrist_pivot")
    inside = {wrist: -1}
    joints = []
    for j in range(len(model.joint_names)):
        p = int(model.joint_parent[j])
        if p in inside and j != wrist:
            inside[j] = len(joints)
            joints.append(j)
    joints = np.array(joints, dtype=np.int64)
    parent = np.array([inside[int(model.joint_parent[j])] for j in joints], dtype=np.int64)
    prefix = PREFIX[side]
    sensors = np.array([i for i, n in enumerate(model.sensor_names) if n.startswith(prefix)
                        and int(model.sensor_joint[i]) in inside and n != prefix + "hand_center"], dtype=np.int64)
    offsets = np.ascontiguousarray(model.joint_offset[joints], dtype=np.float64)
    axes = np.ascontiguousarray(model.joint_axis[joints], dtype=np.float64)
    dof = np.asarray(model.joint_dof[joints], dtype=np.int64)
    sensor_joint = np.array([inside[int(model.sensor_joint[s])] for s in sensors], dtype=np.int64)
    sensor_offset = np.ascontiguousarray(model.sensor_offset[sensors], dtype=np.float64)
    sensor_radius = np.ascontiguousarray(model.sensor_radius[sensors], dtype=np.float64)
    return HandKinematics(joints, parent, offsets, axes, dof, sensors, sensor_joint, sensor_offset, sensor_radius,
                          int(wrist), HandTables(int(wrist), parent, offsets, axes, dof, sensor_joint, sensor_offset,
                                                 sensor_radius))


def hand_sensor_centres(hk: HandKinematics, q_deg: np.ndarray, wrist_R: np.ndarray, wrist_p: np.ndarray) -> np.ndarray:
    """(B, m, 3) world centres of the hand's sensors for postures q_deg (B, n) degrees,
    the wrist at rotation wrist_R (3, 3) and position wrist_p (3,) world."""
    return kernel_sensor_centres(hk.tables, np.radians(q_deg), wrist_R, wrist_p)


