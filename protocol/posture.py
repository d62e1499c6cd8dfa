"""The ``posture`` message (topic ``posture/<actor>``, docs/protocol.md) and its
sub-records: each hand's state and the glove frame that drove the posture."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from prehension.protocol.errors import ValidationError
from prehension.protocol.fields import (
    FrozenMap,
    check_name,
    check_optional_str,
    check_str,
    check_uint,
    f4_bytes,
    flag_array,
    float_array,
)
from prehension.protocol.messages import VERSION, Message, Record, missing_key, set_field

__all__ = ["HAND_SIDES", "HandState", "SourceFrame", "Posture"]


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
        set_field(self, "dofs", float_array(self.dofs, (None,), "dofs"))
        set_field(self, "joints", float_array(self.joints, (None, 3), "joints"))
        sensors = float_array(self.sensors, (None, 4), "sensors")
        if (sensors[:, 3] < 0).any():
            raise ValidationError("a sensor radius is negative", reason="out_of_range",
                                  field="sensors")
        set_field(self, "sensors", sensors)
        set_field(self, "active", flag_array(self.active, "active", sensors.shape[0]))
        set_field(self, "hands", _hands(self.hands))
        source = self.source
        if source is not None and not isinstance(source, SourceFrame):
            set_field(self, "source", SourceFrame.from_wire(source))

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
