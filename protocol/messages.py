"""The published message types of protocol version 1 (DESIGN.md "Wire contract").

Each type is a frozen, slotted dataclass whose constructor validates and normalises its
fields (numpy arrays become read-only float32 of the documented shape), so a message
that exists is a valid one. ``to_wire()`` gives the msgpack map, ``from_wire(map)``
builds one from a decoded map (unknown keys ignored); :func:`protocol.encode` and
:func:`protocol.decode` add the topic frame and the byte-level limits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from prehension.protocol.errors import UnsupportedVersion, ValidationError
from prehension.protocol.fields import (
    FrozenMap,
    check_bool,
    check_float,
    check_int_list,
    check_name,
    check_optional_str,
    check_str,
    check_str_list,
    check_uint,
    f4_bytes,
    flag_array,
    float_array,
    freeze,
)

__all__ = [
    "VERSION",
    "Record",
    "Message",
    "Hand",
    "HAND_VALUES",
    "Model",
    "Posture",
    "HandState",
    "SourceFrame",
    "Scene",
    "SceneObject",
    "Event",
    "HAND_SIDES",
    "require",
    "missing_key",
    "check_version",
]

#: The protocol version this package reads and writes.
VERSION = 1
#: Number of values in a hand frame (DESIGN.md table: 10 flexions, 3 position, 3 angles).
HAND_VALUES = 16

_MISSING = object()


def require(data: Mapping[str, Any], key: str, prefix: str = "") -> Any:
    """``data[key]``, or ValidationError(reason="missing_key")."""
    value = data.get(key, _MISSING)
    if value is _MISSING:
        raise ValidationError("required key missing", reason="missing_key", field=prefix + key)
    return value


def missing_key(exc: KeyError, prefix: str = "") -> ValidationError:
    """The ValidationError for a ``KeyError`` raised by ``data[key]``."""
    return ValidationError("required key missing", reason="missing_key",
                           field=prefix + str(exc.args[0]))


def check_version(data: Mapping[str, Any]) -> None:
    """``v`` must be the integer 1: another int is UnsupportedVersion, anything else
    (missing, str, bool, float) is a ValidationError."""
    v = require(data, "v")
    if type(v) is not int:
        raise ValidationError(f"expected an integer version, got {type(v).__name__}",
                              reason="wrong_type", field="v")
    if v != VERSION:
        raise UnsupportedVersion(f"protocol version {v} is not supported (this reader speaks "
                                 f"{VERSION})", field="v")


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


class Record:
    """Base of every message and sub-record: field-wise equality that understands numpy
    fields (same shape and values), and no hashing (fields may be arrays)."""

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for f in fields(self):  # type: ignore[arg-type]
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
                        and a.shape == b.shape and np.array_equal(a, b)):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


class Message(Record):
    """Base of the published messages (one per ``type``, each with its topic)."""

    __slots__ = ()
    TYPE: ClassVar[str] = ""

    @property
    def topic(self) -> str:
        """The ZeroMQ topic (frame 0) this message is published under."""
        raise NotImplementedError

    def to_wire(self) -> dict[str, Any]:
        """The msgpack map (frame 1) as a plain dict, arrays as f4 ``bytes``."""
        raise NotImplementedError

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Message:
        """Build from a decoded map whose ``v`` and ``type`` were already checked."""
        raise NotImplementedError


@dataclass(frozen=True, slots=True, eq=False)
class Hand(Message):
    """One calibrated glove frame, topic ``hand/<glove>``.

    Fields:
        glove: glove name (topic-safe name, e.g. ``right``).
        session: opaque id, new at every daemon start (any str).
        seq: frame counter, +1 per frame within a session (uint64).
        t_capture_ns: ``time.time_ns()`` when the report's first byte arrived.
        t_send_ns: ``time.time_ns()`` when the frame was handed to the socket.
        tracked: True when the palm values (10..15) come from a tracker.
        values: (16,) float32, read-only: 0..9 finger flexions in degrees (thumb, index,
            middle, ring, pinky; proximal then distal), 10..12 palm position in metres in
            the tracker frame, 13..15 palm azimuth, elevation, roll in degrees (Z-Y-X).
    """

    glove: str
    session: str
    seq: int
    t_capture_ns: int
    t_send_ns: int
    tracked: bool
    values: np.ndarray

    TYPE: ClassVar[str] = "hand"

    def __post_init__(self) -> None:
        check_name(self.glove, "glove")
        check_str(self.session, "session")
        check_uint(self.seq, "seq")
        check_uint(self.t_capture_ns, "t_capture_ns")
        check_uint(self.t_send_ns, "t_send_ns")
        check_bool(self.tracked, "tracked")
        _set(self, "values", float_array(self.values, (HAND_VALUES,), "values"))

    @property
    def topic(self) -> str:
        return "hand/" + self.glove

    def to_wire(self) -> dict[str, Any]:
        return {
            "v": VERSION,
            "type": "hand",
            "glove": self.glove,
            "session": self.session,
            "seq": self.seq,
            "t_capture_ns": self.t_capture_ns,
            "t_send_ns": self.t_send_ns,
            "tracked": self.tracked,
            "values": f4_bytes(self.values),
        }

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Hand:
        try:  # one try block, not seven lookups-and-compares: this is the hot path
            return cls(data["glove"], data["session"], data["seq"], data["t_capture_ns"],
                       data["t_send_ns"], data["tracked"], data["values"])
        except KeyError as exc:
            raise missing_key(exc) from None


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
        base: (4, 4) float32 world pose of the actor, row-major, metres.
    Wire: ``dof_limits`` and ``base`` as f4 bins; index lists as msgpack int arrays.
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

    TYPE: ClassVar[str] = "model"

    def __post_init__(self) -> None:
        check_name(self.actor, "actor")
        dof_names = check_str_list(self.dof_names, "dof_names")
        _set(self, "dof_names", dof_names)
        limits = float_array(self.dof_limits, (len(dof_names), 2), "dof_limits")
        if (limits[:, 0] > limits[:, 1]).any():
            raise ValidationError("a lower limit exceeds its upper limit",
                                  reason="out_of_range", field="dof_limits")
        _set(self, "dof_limits", limits)
        joint_names = check_str_list(self.joint_names, "joint_names")
        _set(self, "joint_names", joint_names)
        k = len(joint_names)
        parents = check_int_list(self.joint_parents, "joint_parents", -1, k - 1)
        if len(parents) != k:
            raise ValidationError(f"expected {k} parents (one per joint), got {len(parents)}",
                                  reason="bad_shape", field="joint_parents")
        if any(p == i for i, p in enumerate(parents)):
            raise ValidationError("a joint is its own parent", reason="out_of_range",
                                  field="joint_parents")
        _set(self, "joint_parents", parents)
        sensor_names = check_str_list(self.sensor_names, "sensor_names")
        _set(self, "sensor_names", sensor_names)
        sensor_joint = check_int_list(self.sensor_joint, "sensor_joint", 0, k - 1)
        if len(sensor_joint) != len(sensor_names):
            raise ValidationError(f"expected {len(sensor_names)} joint indices (one per "
                                  f"sensor), got {len(sensor_joint)}", reason="bad_shape",
                                  field="sensor_joint")
        _set(self, "sensor_joint", sensor_joint)
        height = check_float(self.height, "height")
        if height <= 0:
            raise ValidationError("height must be > 0", reason="out_of_range", field="height")
        _set(self, "height", height)
        _set(self, "base", float_array(self.base, (4, 4), "base"))

    @property
    def topic(self) -> str:
        return "model/" + self.actor

    def to_wire(self) -> dict[str, Any]:
        return {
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

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Model:
        try:
            return cls(data["actor"], data["dof_names"], data["dof_limits"],
                       data["joint_names"], data["joint_parents"], data["sensor_names"],
                       data["sensor_joint"], data["height"], data["base"])
        except KeyError as exc:
            raise missing_key(exc) from None


@dataclass(frozen=True, slots=True, eq=False)
class HandState(Record):
    """One hand of a posture: ``phase`` (e.g. ``idle``, ``reaching``, ``closing``,
    ``holding``, ``approach``, ``contact``; any str, the server defines the set),
    ``object`` held or approached (name or None), grasp ``strategy`` (str or None)."""

    phase: str
    object: str | None = None
    strategy: str | None = None

    def __post_init__(self) -> None:
        check_str(self.phase, "phase")
        check_optional_str(self.object, "object")
        check_optional_str(self.strategy, "strategy")

    def to_wire(self) -> dict[str, Any]:
        return {"phase": self.phase, "object": self.object, "strategy": self.strategy}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any], prefix: str = "") -> HandState:
        if type(data) is not dict:
            raise ValidationError("expected a map", reason="wrong_type", field=prefix.rstrip("."))
        try:
            return cls(data["phase"], data.get("object"), data.get("strategy"))
        except KeyError as exc:
            raise missing_key(exc, prefix) from None
        except ValidationError as exc:
            exc.field = prefix + (exc.field or "")
            raise


@dataclass(frozen=True, slots=True, eq=False)
class SourceFrame(Record):
    """The glove frame that drove a posture: ``glove`` name, its ``seq`` and
    ``t_capture_ns`` (so latency can be traced from capture to posture)."""

    glove: str
    seq: int
    t_capture_ns: int

    def __post_init__(self) -> None:
        check_name(self.glove, "glove")
        check_uint(self.seq, "seq")
        check_uint(self.t_capture_ns, "t_capture_ns")

    def to_wire(self) -> dict[str, Any]:
        return {"glove": self.glove, "seq": self.seq, "t_capture_ns": self.t_capture_ns}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any], prefix: str = "source.") -> SourceFrame:
        if type(data) is not dict:
            raise ValidationError("expected a map or nil", reason="wrong_type", field="source")
        try:
            return cls(data["glove"], data["seq"], data["t_capture_ns"])
        except KeyError as exc:
            raise missing_key(exc, prefix) from None
        except ValidationError as exc:
            exc.field = prefix + (exc.field or "")
            raise


#: The keys of ``Posture.hands``; other keys on the wire are ignored.
HAND_SIDES = ("left", "right")


def _hands(value: Any) -> FrozenMap:
    if isinstance(value, Mapping):
        out = {}
        for side in HAND_SIDES:
            state = value.get(side)
            if state is None:
                continue
            if not isinstance(state, HandState):
                state = HandState.from_wire(state, f"hands.{side}.")
            out[side] = state
        return FrozenMap(out)
    raise ValidationError(f"expected a map, got {type(value).__name__}", reason="wrong_type",
                          field="hands")


@dataclass(frozen=True, slots=True, eq=False)
class Posture(Message):
    """An actor's posture at one instant, topic ``posture/<actor>``.

    Fields (n DOFs, k joints, m sensors, orders as in the actor's Model):
        actor: actor name.
        seq: posture counter (uint64).
        t_ns: ``time.time_ns()`` of the posture.
        dofs: (n,) float32 degrees.
        joints: (k, 3) float32 world positions, metres.
        sensors: (m, 4) float32 x, y, z (metres, world) and radius (metres, >= 0).
        active: (m,) bool, True = touching (wire: m bytes of 0/1).
        hands: read-only map ``left``/``right`` -> HandState (either may be absent).
        source: the glove frame that drove this posture, or None.
    """

    actor: str
    seq: int
    t_ns: int
    dofs: np.ndarray
    joints: np.ndarray
    sensors: np.ndarray
    active: np.ndarray
    hands: Mapping[str, HandState] = field(default_factory=FrozenMap)
    source: SourceFrame | None = None

    TYPE: ClassVar[str] = "posture"

    def __post_init__(self) -> None:
        check_name(self.actor, "actor")
        check_uint(self.seq, "seq")
        check_uint(self.t_ns, "t_ns")
        _set(self, "dofs", float_array(self.dofs, (None,), "dofs"))
        _set(self, "joints", float_array(self.joints, (None, 3), "joints"))
        sensors = float_array(self.sensors, (None, 4), "sensors")
        if (sensors[:, 3] < 0).any():
            raise ValidationError("a sensor radius is negative", reason="out_of_range",
                                  field="sensors")
        _set(self, "sensors", sensors)
        _set(self, "active", flag_array(self.active, "active", sensors.shape[0]))
        _set(self, "hands", _hands(self.hands))
        source = self.source
        if source is not None and not isinstance(source, SourceFrame):
            _set(self, "source", SourceFrame.from_wire(source))

    @property
    def topic(self) -> str:
        return "posture/" + self.actor

    def to_wire(self) -> dict[str, Any]:
        return {
            "v": VERSION,
            "type": "posture",
            "actor": self.actor,
            "seq": self.seq,
            "t_ns": self.t_ns,
            "dofs": f4_bytes(self.dofs),
            "joints": f4_bytes(self.joints),
            "sensors": f4_bytes(self.sensors),
            "active": self.active.view(np.uint8).tobytes(),
            "hands": {side: state.to_wire() for side, state in self.hands.items()},
            "source": None if self.source is None else self.source.to_wire(),
        }

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Posture:
        try:
            return cls(data["actor"], data["seq"], data["t_ns"], data["dofs"], data["joints"],
                       data["sensors"], data["active"], data["hands"], data.get("source"))
        except KeyError as exc:
            raise missing_key(exc) from None


@dataclass(frozen=True, slots=True, eq=False)
class SceneObject(Record):
    """One object of a scene: ``name``, ``shape`` (``cube``, ``box``, ``sphere``,
    ``cylinder``, ``frustum``, ``mesh``, ``composite``; any str), ``params`` (read-only
    free-form map, DESIGN.md "Object params by shape"), ``pose`` (4, 4) float32 world
    pose, row-major, metres, and ``held_by`` (actor name or None)."""

    name: str
    shape: str
    params: Mapping[str, Any]
    pose: np.ndarray
    held_by: str | None = None

    def __post_init__(self) -> None:
        check_name(self.name, "name")
        check_str(self.shape, "shape")
        if not isinstance(self.params, Mapping):
            raise ValidationError(f"expected a map, got {type(self.params).__name__}",
                                  reason="wrong_type", field="params")
        _set(self, "params", freeze(self.params, "params"))
        _set(self, "pose", float_array(self.pose, (4, 4), "pose"))
        if self.held_by is not None:
            check_name(self.held_by, "held_by")

    def to_wire(self) -> dict[str, Any]:
        return {"name": self.name, "shape": self.shape, "params": self.params,
                "pose": f4_bytes(self.pose), "held_by": self.held_by}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any], prefix: str = "") -> SceneObject:
        if type(data) is not dict:
            raise ValidationError("expected a map", reason="wrong_type", field=prefix.rstrip("."))
        try:
            return cls(data["name"], data["shape"], data["params"], data["pose"],
                       data.get("held_by"))
        except KeyError as exc:
            raise missing_key(exc, prefix) from None
        except ValidationError as exc:
            exc.field = prefix + (exc.field or "")
            raise


@dataclass(frozen=True, slots=True, eq=False)
class Scene(Message):
    """The scene, topic ``scene`` (on change and at least once a second): ``t_ns``,
    ``actors`` (names) and ``objects`` (SceneObject, in the server's order)."""

    t_ns: int
    actors: tuple[str, ...]
    objects: tuple[SceneObject, ...]

    TYPE: ClassVar[str] = "scene"

    def __post_init__(self) -> None:
        check_uint(self.t_ns, "t_ns")
        _set(self, "actors", check_str_list(self.actors, "actors", names=True))
        if not isinstance(self.objects, list | tuple):
            raise ValidationError(f"expected an array, got {type(self.objects).__name__}",
                                  reason="wrong_type", field="objects")
        _set(self, "objects", tuple(
            obj if isinstance(obj, SceneObject) else SceneObject.from_wire(obj, f"objects[{i}].")
            for i, obj in enumerate(self.objects)))

    @property
    def topic(self) -> str:
        return "scene"

    def to_wire(self) -> dict[str, Any]:
        return {
            "v": VERSION,
            "type": "scene",
            "t_ns": self.t_ns,
            "actors": list(self.actors),
            "objects": [obj.to_wire() for obj in self.objects],
        }

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Scene:
        try:
            return cls(data["t_ns"], data["actors"], data["objects"])
        except KeyError as exc:
            raise missing_key(exc) from None


@dataclass(frozen=True, slots=True, eq=False)
class Event(Message):
    """Something that happened, topic ``event``: ``kind`` (``grasp_started``,
    ``grasped``, ``released``, ``given``, ``glove_connected``, ``glove_stale``,
    ``error``, ...; any str), ``t_ns``, and ``details``, a read-only free-form map
    (e.g. ``{"actor": "ann", "object": "cup"}``; optional on the wire, default empty)."""

    kind: str
    t_ns: int
    details: Mapping[str, Any] = field(default_factory=FrozenMap)

    TYPE: ClassVar[str] = "event"

    def __post_init__(self) -> None:
        check_str(self.kind, "kind")
        check_uint(self.t_ns, "t_ns")
        if not isinstance(self.details, Mapping):
            raise ValidationError(f"expected a map, got {type(self.details).__name__}",
                                  reason="wrong_type", field="details")
        _set(self, "details", freeze(self.details, "details"))

    @property
    def topic(self) -> str:
        return "event"

    def to_wire(self) -> dict[str, Any]:
        return {"v": VERSION, "type": "event", "kind": self.kind, "t_ns": self.t_ns,
                "details": self.details}

    @classmethod
    def from_wire(cls, data: Mapping[str, Any]) -> Event:
        try:
            return cls(data["kind"], data["t_ns"], data.get("details", FrozenMap()))
        except KeyError as exc:
            raise missing_key(exc) from None
