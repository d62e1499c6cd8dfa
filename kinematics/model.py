"""The articulated actor: joint tree, DOF limits, sphere sensors and body volumes.

Conventions (also in docs/model.md):

* Body frame: origin on the floor between the feet, X forward, Y to the actor's left,
  Z up; metres. At the rest posture (every DOF 0) the arms hang along the body with
  the palms facing the thighs and the thumbs forward, and every joint frame is
  parallel to the body frame. So a joint is fully described by its offset from its
  parent (parent frame, metres) and its rotation axis (its own frame, unit vector).
* One joint per DOF (several DOFs at one anatomical joint are chained with zero
  offset), plus fixed *sites* (fingertips, the hand center, body landmarks) whose
  ``dof`` is -1.
* The right side is built, the left side is its mirror image through the body's XZ
  plane: offsets ``(x, y, z) -> (x, -y, z)``, axes ``a -> -M a`` with
  ``M = diag(1, -1, 1)`` (an axis is a pseudo-vector), fixed rotations
  ``R -> M R M``. Then the same DOF values give mirror-image postures, and a DOF's
  sign means the same movement on both sides.
* Arm DOFs: positive is flexion, abduction/elevation, protraction, internal rotation,
  pronation, radial deviation. Hand DOFs: negative closes the hand (the paper's
  Table 3), finger pivots positive toward the thumb.
* Thumb twist is coupled to the thumb pivot (the paper: "naturally coupled"):
  ``twist = THUMB_TWIST_PER_PIVOT * pivot``; :func:`apply_couplings` enforces it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterable

import numpy as np

from prehension.kinematics import anthropometry as A
from prehension.kinematics.errors import ModelError

SIDES = ("right", "left")
PREFIX = {"right": "r_", "left": "l_"}
ARM_DOFS = (
    "clav_abduct", "clav_rotate", "scap_abduct", "scap_rotate",
    "shoulder_flexion", "shoulder_abduct", "shoulder_twisting",
    "elbow_flexion", "elbow_twisting", "wrist_flexion", "wrist_pivot",
)
FINGER_NAMES = ("index", "middle", "ring", "pinky")
THUMB_DOFS = ("pivot", "twist", "abduct", "fl1", "fl2", "fl3")
HAND_DOFS = ("metacarpus",) + tuple(
    f"{f}_{d}" for f in FINGER_NAMES for d in ("fl1", "pivot", "fl2", "fl3")
) + tuple(f"thumb_{d}" for d in THUMB_DOFS)

#: Thumb twist per degree of thumb pivot: opposing the thumb (negative pivot) also turns
#: its pad toward the finger pads (negative twist), as the trapeziometacarpal joint's
#: conjunct rotation does (Kapandji, vol. 1; Cooney et al. 1981).
THUMB_TWIST_PER_PIVOT = 0.5

#: Joint limits, degrees (low, high). Fingers: the paper's Table 3 as read in the issue.
#: Arm and other hand ranges: AAOS (1965) "Joint Motion: Method of Measuring and
#: Recording", Kapandji "The Physiology of the Joints" vol. 1, and for the shoulder
#: girdle Ludewig et al. (2009) J Bone Joint Surg 91(2).
LIMITS_DEG: dict[str, tuple[float, float]] = {
    "clav_abduct": (-10, 30), "clav_rotate": (-15, 25),
    "scap_abduct": (-10, 20), "scap_rotate": (-15, 20),
    "shoulder_flexion": (-50, 180), "shoulder_abduct": (-30, 180),
    "shoulder_twisting": (-90, 70), "elbow_flexion": (0, 145),
    "elbow_twisting": (-85, 75), "wrist_flexion": (-70, 80), "wrist_pivot": (-30, 20),
    "metacarpus": (-20, 5),
    "index_pivot": (-20, 20), "middle_pivot": (-15, 15),
    "ring_pivot": (-15, 15), "pinky_pivot": (-20, 20),
    "thumb_pivot": (-90, 15), "thumb_twist": (-60, 15), "thumb_abduct": (-30, 30),
    "thumb_fl1": (-35, 10), "thumb_fl2": (-60, 0), "thumb_fl3": (-90, 0),
}
for _f in FINGER_NAMES:
    LIMITS_DEG.update({f"{_f}_fl1": (-110, 30), f"{_f}_fl2": (-110, 0), f"{_f}_fl3": (-90, 0)})

#: A natural posture for the arm (degrees), the IK's null-space pull: elbow bent,
#: upper arm slightly forward and out, forearm half pronated.
NATURAL_ARM_DEG = {
    "shoulder_flexion": 30.0, "shoulder_abduct": 15.0, "shoulder_twisting": 20.0,
    "elbow_flexion": 70.0, "elbow_twisting": 20.0,
}

_MIRROR = np.diag([1.0, -1.0, 1.0])
_X, _Y, _Z = np.eye(3)


@dataclass(frozen=True)
class Volume:
    """A body volume: a primitive carried by a joint.

    ``shape``/``params`` follow the wire contract's object params; ``local_pose`` (4, 4)
    places the primitive in the carrying joint's frame (joint -1: the body frame).
    """

    name: str
    shape: str
    params: dict
    joint: int
    local_pose: np.ndarray


@dataclass
class _Builder:
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)  # rest, body frame
    axes: list[np.ndarray] = field(default_factory=list)
    rotations: list[np.ndarray] = field(default_factory=list)
    dof_limits: list[tuple[float, float]] = field(default_factory=list)
    is_dof: list[bool] = field(default_factory=list)
    sensors: list[tuple[str, int, np.ndarray, float]] = field(default_factory=list)
    volumes: list[tuple[str, str, dict, int, np.ndarray]] = field(default_factory=list)

    def add(self, name: str, parent: str | None, position, axis=None, limits=None, rotation=None) -> int:
        self.names.append(name)
        self.parents.append(-1 if parent is None else self.names.index(parent))
        self.positions.append(np.asarray(position, float))
        self.axes.append(np.zeros(3) if axis is None else np.asarray(axis, float))
        self.rotations.append(np.eye(3) if rotation is None else np.asarray(rotation, float))
        self.is_dof.append(axis is not None)
        if axis is not None:
            self.dof_limits.append(limits)
        return len(self.names) - 1

    def sensor(self, name: str, joint: str, position, radius: float) -> None:
        j = self.names.index(joint)
        self.sensors.append((name, j, np.asarray(position, float), radius))

    def volume(self, name: str, shape: str, params: dict, joint: str | None, center, rotation=None) -> None:
        j = -1 if joint is None else self.names.index(joint)
        pose = np.eye(4)
        pose[:3, :3] = np.eye(3) if rotation is None else rotation
        pose[:3, 3] = center
        self.volumes.append((name, shape, params, j, pose))


def _build_side(b: _Builder, side: str, H: float, L: float) -> None:
    """Append one side's arm, hand, sensors and volumes, in rest body coordinates."""
    p = PREFIX[side]
    m = _MIRROR if side == "left" else np.eye(3)

    def pos(v) -> np.ndarray:
        return m @ np.asarray(v, float)

    def ax(v) -> np.ndarray:
        v = np.asarray(v, float)
        return -(m @ v) if side == "left" else v

    def rot(r) -> np.ndarray:
        return m @ r @ m

    def lim(name: str) -> tuple[float, float]:
        return LIMITS_DEG[name]

    def flip_y(t) -> tuple:
        return (t[0], -t[1], t[2])  # right side: -Y

    sc = np.array(flip_y(A.STERNOCLAVICULAR)) * H
    ac = np.array(flip_y(A.ACROMIOCLAVICULAR)) * H
    gh = np.array(flip_y(A.GLENOHUMERAL)) * H
    elbow = gh - _Z * A.UPPER_ARM * H
    wrist = elbow - _Z * A.FOREARM * H

    arm = [
        ("clav_abduct", sc, -_X), ("clav_rotate", sc, _Z),
        ("scap_abduct", ac, -_X), ("scap_rotate", ac, _Z),
        ("shoulder_flexion", gh, -_Y), ("shoulder_abduct", gh, -_X), ("shoulder_twisting", gh, _Z),
        ("elbow_flexion", elbow, -_Y), ("elbow_twisting", elbow, _Z),
        ("wrist_flexion", wrist, _X), ("wrist_pivot", wrist, -_Y),
    ]
    parent = None
    for name, where, axis in arm:
        b.add(p + name, parent, pos(where), ax(axis), lim(name))
        parent = p + name
    palm_joint = p + "wrist_pivot"

    # Hand directions for the right hand at rest: fingers u, toward the thumb r, palm normal n.
    u, r, n = -_Z, _X, _Y
    B, T = A.HAND_BREADTH * L, A.PALM_THICKNESS * L
    meta_at = wrist + u * A.METACARPUS[0] * L + r * A.METACARPUS[1] * B
    b.add(p + "metacarpus", palm_joint, pos(meta_at), ax(-u), lim("metacarpus"))

    for finger in FINGER_NAMES:
        along, across, lengths, base_radius = A.FINGERS[finger]
        mcp = wrist + u * along * L + r * across * B
        carrier = p + ("metacarpus" if finger in ("ring", "pinky") else "wrist_pivot")
        b.add(p + f"{finger}_fl1", carrier, pos(mcp), ax(-r), lim(f"{finger}_fl1"))
        b.add(p + f"{finger}_pivot", p + f"{finger}_fl1", pos(mcp), ax(-n), lim(f"{finger}_pivot"))
        pip = mcp + u * lengths[0] * L
        dip = pip + u * lengths[1] * L
        tip = dip + u * lengths[2] * L
        b.add(p + f"{finger}_fl2", p + f"{finger}_pivot", pos(pip), ax(-r), lim(f"{finger}_fl2"))
        b.add(p + f"{finger}_fl3", p + f"{finger}_fl2", pos(dip), ax(-r), lim(f"{finger}_fl3"))
        b.add(p + f"{finger}_tip", p + f"{finger}_fl3", pos(tip))
        _phalanx_sensors(b, p + finger, (p + f"{finger}_pivot", p + f"{finger}_fl2", p + f"{finger}_fl3"),
                         (mcp, pip, dip, tip), ("proximal", "middle", "distal"), ("pip", "dip", "tip"),
                         base_radius * L, u, pos)

    (c_along, c_across, c_palmar), rest_angle, t_lengths, t_radius = A.THUMB
    cmc = wrist + u * c_along * L + r * c_across * B + n * c_palmar * T
    a = math.radians(rest_angle)
    d = math.cos(a) * u + math.sin(a) * r  # thumb direction at rest, in the palm plane
    abduct_axis = math.sin(a) * u - math.cos(a) * r  # d x (-n): moves the thumb off the palm plane
    tmcp = cmc + d * t_lengths[0] * L
    tip_ = tmcp + d * t_lengths[1] * L
    ttip = tip_ + d * t_lengths[2] * L
    chain = [("pivot", cmc, u), ("twist", cmc, d), ("abduct", cmc, abduct_axis),
             ("fl1", cmc, -n), ("fl2", tmcp, -n), ("fl3", tip_, -n)]
    parent = palm_joint
    for name, where, axis in chain:
        b.add(p + f"thumb_{name}", parent, pos(where), ax(axis), lim(f"thumb_{name}"))
        parent = p + f"thumb_{name}"
    b.add(p + "thumb_tip", parent, pos(ttip))
    _phalanx_sensors(b, p + "thumb", (p + "thumb_fl1", p + "thumb_fl2", p + "thumb_fl3"),
                     (cmc, tmcp, tip_, ttip), ("metacarpal", "proximal", "distal"), ("mcp", "ip", "tip"),
                     t_radius * L, d, pos)

    # Hand center: on the palm surface, X along the fingers, Z out of the palm.
    hc = wrist + u * A.HAND_CENTER[0] * L + r * A.HAND_CENTER[1] * B + n * T / 2
    hc_rot = np.column_stack([u, np.cross(n, u), n])
    b.add(p + "hand_center", palm_joint, pos(hc), rotation=rot(hc_rot))
    b.sensor(p + "hand_center", palm_joint, pos(hc), 0.05 * L)

    # Palm sensors: two rows of three just under the palm surface; the ulnar column
    # rides on the metacarpus so that palm cupping can be blocked too.
    pr = 0.06 * L
    for i, along in enumerate((0.15, 0.33)):
        for j, across in enumerate((0.2, 0.0, -0.2)):
            c = wrist + u * along * L + r * across * B + n * (T / 2 - pr)
            b.sensor(p + f"palm_{i}{j}", p + ("metacarpus" if across < 0 else "wrist_pivot"), pos(c), pr)

    # Body volumes carried by the arm.
    ua_r = (A.UPPER_ARM_RADII[1] * H, A.UPPER_ARM_RADII[0] * H)
    fa_r = (A.FOREARM_RADII[1] * H, A.FOREARM_RADII[0] * H)
    b.volume(p + "upper_arm", "frustum",
             {"bottom_radius": ua_r[0], "top_radius": ua_r[1], "height": A.UPPER_ARM * H},
             p + "shoulder_twisting", pos((gh + elbow) / 2))
    b.volume(p + "forearm", "frustum",
             {"bottom_radius": fa_r[0], "top_radius": fa_r[1], "height": A.FOREARM * H},
             p + "elbow_twisting", pos((elbow + wrist) / 2))
    palm_len = A.FINGERS["middle"][0] * L
    b.volume(p + "palm", "box", {"extents": [B, T, palm_len]}, palm_joint,
             pos(wrist + u * palm_len / 2 + r * 0.01 * B))


def _phalanx_sensors(b: _Builder, finger: str, carriers, joints, segments, ends, base_radius: float,
                     direction, pos) -> None:
    """Two sensors per phalanx, carried by that phalanx's joint: one at its middle and one
    at its distal end (the next joint's center, or just inside the fingertip)."""
    for k in range(3):
        radius = base_radius * A.PHALANX_TAPER[k]
        start, end = joints[k], joints[k + 1]
        b.sensor(f"{finger}_{segments[k]}_mid", carriers[k], pos((start + end) / 2), radius)
        if k == 2:
            end = end - direction * radius
        b.sensor(f"{finger}_{ends[k]}", carriers[k], pos(end), radius)


@dataclass(frozen=True, eq=False)
class ActorModel:
    """An actor's kinematic model. Arrays are read-only.

    Joints (J): ``joint_names``, ``joint_parent`` (J,) int (-1 = body frame),
    ``joint_offset`` (J, 3) metres in the parent's frame, ``joint_axis`` (J, 3) unit
    (zero for sites), ``joint_rotation`` (J, 3, 3) fixed rotation before the DOF
    rotation (identity except the hand centers), ``joint_dof`` (J,) DOF index or -1.
    DOFs (n): ``dof_names``, ``dof_limits`` (n, 2) degrees, ``dof_joint`` (n,).
    Sensors (m): ``sensor_names``, ``sensor_joint`` (m,), ``sensor_offset`` (m, 3)
    metres in the carrying joint's frame, ``sensor_radius`` (m,) metres.
    """

    height: float
    hand_length: float
    joint_names: tuple[str, ...]
    joint_parent: np.ndarray
    joint_offset: np.ndarray
    joint_axis: np.ndarray
    joint_rotation: np.ndarray
    joint_dof: np.ndarray
    dof_names: tuple[str, ...]
    dof_limits: np.ndarray
    dof_joint: np.ndarray
    sensor_names: tuple[str, ...]
    sensor_joint: np.ndarray
    sensor_offset: np.ndarray
    sensor_radius: np.ndarray
    volumes: tuple[Volume, ...]

    @property
    def n_dofs(self) -> int:
        return len(self.dof_names)

    @cached_property
    def _dof_index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(self.dof_names)}

    @cached_property
    def _joint_index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(self.joint_names)}

    def dof(self, name: str) -> int:
        """Index of a DOF by full name (``r_index_fl1``)."""
        try:
            return self._dof_index[name]
        except KeyError:
            raise ModelError(f"unknown DOF {name!r}") from None

    def joint(self, name: str) -> int:
        try:
            return self._joint_index[name]
        except KeyError:
            raise ModelError(f"unknown joint {name!r}") from None

    def sensor(self, name: str) -> int:
        try:
            return self.sensor_names.index(name)
        except ValueError:
            raise ModelError(f"unknown sensor {name!r}") from None

    def arm_dofs(self, side: str) -> np.ndarray:
        """DOF indices of one side's 11-DOF arm chain, clavicle to wrist (read-only)."""
        return self._side_dofs[_side(side)][0]

    def hand_dofs(self, side: str) -> np.ndarray:
        """DOF indices of one side's 23 hand DOFs (read-only)."""
        return self._side_dofs[_side(side)][1]

    @cached_property
    def _side_dofs(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        out = {}
        for side in SIDES:
            arm = np.array([self.dof(PREFIX[side] + d) for d in ARM_DOFS])
            hand = np.array([self.dof(PREFIX[side] + d) for d in HAND_DOFS])
            arm.flags.writeable = hand.flags.writeable = False
            out[side] = (arm, hand)
        return out

    def hand_center_joint(self, side: str) -> int:
        return self.joint(PREFIX[_side(side)] + "hand_center")

    def side_sensors(self, side: str) -> np.ndarray:
        prefix = PREFIX[_side(side)]
        return np.array([i for i, s in enumerate(self.sensor_names) if s.startswith(prefix)])

    def dof_ancestors(self, joint: int) -> np.ndarray:
        """DOF indices that move ``joint`` (its own DOF and every ancestor's), palm-ward
        order reversed: nearest first."""
        out = []
        j = joint
        while j >= 0:
            if self.joint_dof[j] >= 0:
                out.append(int(self.joint_dof[j]))
            j = int(self.joint_parent[j])
        return np.array(out, dtype=int)

    def rest_posture(self) -> np.ndarray:
        """(n,) degrees, all zeros: arms hanging, hands open."""
        return np.zeros(self.n_dofs)

    def natural_posture(self) -> np.ndarray:
        """(n,) degrees: the IK's null-space target for both arms."""
        q = self.rest_posture()
        for side in SIDES:
            for name, value in NATURAL_ARM_DEG.items():
                q[self.dof(PREFIX[side] + name)] = value
        return q

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """Clamp degrees (..., n) into the limits."""
        return np.minimum(np.maximum(q, self.dof_limits[:, 0]), self.dof_limits[:, 1])  # np.clip, 3x faster

    def within_limits(self, q: np.ndarray, tol_deg: float = 1e-9) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.dof_limits[:, 0] - tol_deg) and np.all(q <= self.dof_limits[:, 1] + tol_deg))

    def posture_from(self, values: dict[str, float], base: np.ndarray | None = None) -> np.ndarray:
        """(n,) degrees from a {dof name: degrees} map over ``base`` (default rest)."""
        q = self.rest_posture() if base is None else np.array(base, float)
        for name, value in values.items():
            q[self.dof(name)] = value
        return q

    @cached_property
    def _couplings(self) -> list[tuple[int, int, float]]:
        return [(self.dof(PREFIX[s] + "thumb_twist"), self.dof(PREFIX[s] + "thumb_pivot"), THUMB_TWIST_PER_PIVOT)
                for s in SIDES]

    def apply_couplings(self, q: np.ndarray) -> np.ndarray:
        """Return a copy of q (..., n) degrees with coupled DOFs set from their drivers."""
        q = np.array(q, float)
        if q.ndim == 1:  # one posture (every live frame): plain floats, no ufunc dispatch
            for dst, src, ratio in self._couplings:
                lo, hi = self._limit_floats[dst]
                q[dst] = min(max(ratio * float(q[src]), lo), hi)
            return q
        for dst, src, ratio in self._couplings:
            q[..., dst] = np.clip(ratio * q[..., src], *self.dof_limits[dst])
        return q

    @cached_property
    def _limit_floats(self) -> tuple[tuple[float, float], ...]:
        return tuple((float(lo), float(hi)) for lo, hi in self.dof_limits)


def _side(side: str) -> str:
    if side not in PREFIX:
        raise ModelError(f"unknown side {side!r} (choose right or left)")
    return side


def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.flags.writeable = False
    return a


def build_model(height: float = A.DEFAULT_HEIGHT, hand_length: float | None = None) -> ActorModel:
    """Build an actor of ``height`` metres; ``hand_length`` defaults to 0.108 x height.

    Raises ModelError for non-finite or implausible sizes (height outside 0.5-2.5 m,
    hand length outside 4-20 % of the height).
    """
    try:
        H = float(height)
        L = float(A.HAND_LENGTH_PER_HEIGHT * H if hand_length is None else hand_length)
    except (TypeError, ValueError):
        raise ModelError("height and hand length must be numbers") from None
    if not (math.isfinite(H) and 0.5 <= H <= 2.5):
        raise ModelError(f"height must be between 0.5 and 2.5 m, got {height}")
    if not (math.isfinite(L) and 0.04 * H <= L <= 0.20 * H):
        raise ModelError(f"hand length must be between 4 % and 20 % of the height, got {hand_length}")

    b = _Builder()
    b.add("pelvis", None, (0.0, 0.0, A.HIP_HEIGHT * H))
    b.add("neck", "pelvis", np.array(A.NECK_BASE) * H)
    b.add("head", "neck", np.array(A.HEAD_CENTER) * H)
    b.volume("torso", "box", {"extents": [e * H for e in A.TORSO_EXTENTS]}, None, (0.0, 0.0, A.TORSO_CENTER_Z * H))
    b.volume("neck", "cylinder", {"radius": A.NECK_RADIUS * H, "height": A.NECK_HEIGHT * H}, None,
             (0.0, 0.0, (A.NECK_BASE[2] + A.NECK_HEIGHT / 2) * H))
    b.volume("head", "sphere", {"radius": A.HEAD_RADIUS * H}, None, np.array(A.HEAD_CENTER) * H)
    for side in SIDES:
        _build_side(b, side, H, L)

    positions = np.array(b.positions)
    parents = np.array(b.parents)
    offsets = positions - np.where(parents[:, None] >= 0, positions[parents], 0.0)
    joint_dof = np.cumsum(b.is_dof) - 1
    joint_dof[~np.array(b.is_dof)] = -1
    dof_joint = np.flatnonzero(b.is_dof)
    # Frames are parallel to the body frame at rest, so a sensor's offset in its
    # carrying joint's frame is its rest position minus the joint's.
    sensor_joint = np.array([s[1] for s in b.sensors])
    sensor_offset = np.array([s[2] for s in b.sensors]) - positions[sensor_joint]
    volumes = []
    for name, shape, params, j, pose in b.volumes:
        local = pose.copy()
        if j >= 0:
            local[:3, 3] -= positions[j]
        volumes.append(Volume(name, shape, params, j, _frozen(local)))
    return ActorModel(
        height=H, hand_length=L,
        joint_names=tuple(b.names), joint_parent=_frozen(parents), joint_offset=_frozen(offsets),
        joint_axis=_frozen(b.axes), joint_rotation=_frozen(b.rotations), joint_dof=_frozen(joint_dof),
        dof_names=tuple(n for n, d in zip(b.names, b.is_dof) if d),
        dof_limits=_frozen(np.array(b.dof_limits, float)), dof_joint=_frozen(dof_joint),
        sensor_names=tuple(s[0] for s in b.sensors), sensor_joint=_frozen(sensor_joint),
        sensor_offset=_frozen(sensor_offset), sensor_radius=_frozen([s[3] for s in b.sensors]),
        volumes=tuple(volumes),
    )


def dof_names_for(sides: Iterable[str] = SIDES) -> list[str]:
    """The DOF names of the given sides, in model order."""
    return [PREFIX[s] + d for s in sides for d in ARM_DOFS + HAND_DOFS]
