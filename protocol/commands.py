"""The one place that validates and normalises the server's commands (DESIGN.md, ROUTER).

``parse_command(cmd, args)`` turns a command name and its argument map (as decoded
from msgpack, JSON or TOML) into a frozen, typed value — :class:`Grasp`,
:class:`AddActor`, … — with defaults filled in, enums checked and units as in
DESIGN.md: lengths in metres, angles in degrees, durations in seconds, ``position``
``[x, y, z]``, ``pose`` a rigid 4×4 list of rows. ``command.to_args()`` is the
reverse: a plain map (lists, floats, str, bool) that parses back to an equal value.

Failures raise :class:`CommandError` with ``code`` ``unknown_command`` or
``bad_request`` and a message naming the field, e.g.
``grasp: field 'duration' must be a number > 0, got -1``. Whether a referenced actor
or object exists is not checked here (that is the scene's ``unknown_actor`` /
``unknown_object``); object geometry is built elsewhere, only its params are checked.

Values are plain tuples, floats and read-only mappings (no numpy), so they can be
logged, compared and sent as they are. docs/commands.md lists every command.
"""

from __future__ import annotations

import logging
import math
import numbers
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, ClassVar, Mapping

from prehension.protocol.errors import CommandError

log = logging.getLogger(__name__)

PROTOCOL_VERSION = 1

BAD_REQUEST = "bad_request"
UNKNOWN_COMMAND = "unknown_command"

HANDS: tuple[str, ...] = ("auto", "left", "right", "both")
STRATEGIES: tuple[str, ...] = ("auto", "pinch", "tripod", "lateral", "wrap", "disk")
PROFILES: tuple[str, ...] = ("poly", "linear", "minjerk")
SIDES: tuple[str, ...] = ("left", "right")
SHAPES: tuple[str, ...] = ("cube", "box", "sphere", "cylinder", "frustum", "mesh", "composite")

#: Keys of the request envelope, ignored when they appear among a command's arguments.
ENVELOPE_KEYS = frozenset({"v", "id", "cmd"})

DEFAULT_HEIGHT = 1.75  # metres: a typical adult, the model scales segments from it
MAX_N = 20  # beyond this the paper's polynomial is a step at the very end of the motion
MAX_DURATION = 3600.0  # seconds
MAX_COMPOSITE_DEPTH = 8
MAX_SCENARIO_BYTES = 1 << 20
#: Largest |RᵀR − I| entry accepted for a pose's rotation; it is then re-orthonormalised,
#: so hand-written poses with 4-decimal cosines are fine.
POSE_TOLERANCE = 1e-3

_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}")
_ENDPOINT_RE = re.compile(r"(tcp|ipc|inproc|pgm|epgm)://\S+")
_TCP_RE = re.compile(r"tcp://(\*|\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d+)")

IDENTITY_POSE: tuple[tuple[float, ...], ...] = (
    (1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))

Pose = tuple[tuple[float, float, float, float], ...]
Vec3 = tuple[float, float, float]


class _Bad(Exception):
    """Internal: a field problem, turned into a CommandError naming the command."""

    def __init__(self, path: str, problem: str):
        super().__init__(path, problem)
        self.path = path
        self.problem = problem


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


# --- scalar converters: (value, path) -> normalised value, raising _Bad ---------------------


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _Bad(path, f"must be a number, got {_show(value)}")
    out = float(value)
    if not math.isfinite(out):
        raise _Bad(path, f"must be finite, got {_show(value)}")
    return out


def _positive(value: Any, path: str) -> float:
    out = _number(value, path)
    if out <= 0:
        raise _Bad(path, f"must be a number > 0, got {_show(value)}")
    return out


def _non_negative(value: Any, path: str) -> float:
    out = _number(value, path)
    if out < 0:
        raise _Bad(path, f"must be a number >= 0, got {_show(value)}")
    return out


def _fl3_ratio(value: Any, path: str) -> float:
    out = _non_negative(value, path)
    if out > 1.5:
        raise _Bad(path, f"must be at most 1.5, got {_show(value)}")
    return out


def _duration(value: Any, path: str) -> float:
    out = _positive(value, path)
    if out > MAX_DURATION:
        raise _Bad(path, f"must be at most {MAX_DURATION:g} s, got {_show(value)}")
    return out


def _integer(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _Bad(path, f"must be an integer, got {_show(value)}")
    if isinstance(value, numbers.Integral):
        return int(value)
    if not (math.isfinite(float(value)) and float(value).is_integer()):
        raise _Bad(path, f"must be an integer, got {_show(value)}")
    return int(value)


def _exponent(value: Any, path: str) -> int:
    out = _integer(value, path)
    if not 1 <= out <= MAX_N:
        raise _Bad(path, f"must be an integer in 1..{MAX_N}, got {_show(value)}")
    return out


def _boolean(value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        raise _Bad(path, f"must be true or false, got {_show(value)}")
    return value


def _text(value: Any, path: str, limit: int = 4096) -> str:
    if not isinstance(value, str):
        raise _Bad(path, f"must be a string, got {_show(value)}")
    if not value:
        raise _Bad(path, "must not be empty")
    if len(value) > limit:
        raise _Bad(path, f"must be at most {limit} characters")
    return value


def _name(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise _Bad(path, f"must be a name (string), got {_show(value)}")
    if not _NAME_RE.fullmatch(value):
        # Names become topic suffixes (posture/<actor>): no '/', spaces or prefixes of others.
        raise _Bad(path, f"must be 1-64 characters of letters, digits, '_', '.', '-', got {_show(value)}")
    return value


def _enum(choices: tuple[str, ...]) -> Callable[[Any, str], str]:
    def convert(value: Any, path: str) -> str:
        if not isinstance(value, str) or value not in choices:
            raise _Bad(path, f"must be one of {'|'.join(choices)}, got {_show(value)}")
        return value

    convert.__doc__ = "|".join(choices)
    return convert


def _optional(convert: Callable[[Any, str], Any]) -> Callable[[Any, str], Any]:
    def wrapped(value: Any, path: str) -> Any:
        return None if value is None else convert(value, path)

    return wrapped


def _sequence(value: Any, path: str, length: int | None = None) -> list[Any]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or not hasattr(value, "__iter__"):
        raise _Bad(path, f"must be a list, got {_show(value)}")
    items = list(value)
    if length is not None and len(items) != length:
        raise _Bad(path, f"must be a list of {length}, got {len(items)} items")
    return items


def _vec3(value: Any, path: str) -> Vec3:
    items = _sequence(value, path, 3)
    return tuple(_number(v, f"{path}[{i}]") for i, v in enumerate(items))  # type: ignore[return-value]


def _positive_vec3(value: Any, path: str) -> Vec3:
    items = _sequence(value, path, 3)
    return tuple(_positive(v, f"{path}[{i}]") for i, v in enumerate(items))  # type: ignore[return-value]


def _endpoint(value: Any, path: str) -> str:
    text = _text(value, path, 512)
    if not _ENDPOINT_RE.fullmatch(text):
        raise _Bad(path, f"must be a ZeroMQ endpoint like tcp://127.0.0.1:7301, got {_show(value)}")
    if text.startswith("tcp://"):
        match = _TCP_RE.fullmatch(text)
        if not match or not 1 <= int(match.group(2)) <= 65535:
            raise _Bad(path, f"must be tcp://HOST:PORT with a port in 1..65535, got {_show(value)}")
    return text


# --- poses -------------------------------------------------------------------------------------


def _matmul3(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _det3(m: list[list[float]]) -> float:
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def _orthonormalise(r: list[list[float]]) -> list[list[float]]:
    # A few Newton steps of the polar decomposition, R ← (R + R⁻ᵀ)/2: converges
    # quadratically to the nearest rotation for the near-orthonormal R accepted here.
    for _ in range(4):
        det = _det3(r)
        cof = [[(r[(i + 1) % 3][(j + 1) % 3] * r[(i + 2) % 3][(j + 2) % 3]
                 - r[(i + 1) % 3][(j + 2) % 3] * r[(i + 2) % 3][(j + 1) % 3]) for j in range(3)]
               for i in range(3)]
        # R⁻ᵀ = cofactor(R) / det(R)
        r = [[0.5 * (r[i][j] + cof[i][j] / det) for j in range(3)] for i in range(3)]
    return r


def _pose(value: Any, path: str) -> Pose:
    rows = _sequence(value, path, 4)
    m = [[_number(v, f"{path}[{i}][{j}]") for j, v in enumerate(_sequence(row, f"{path}[{i}]", 4))]
         for i, row in enumerate(rows)]
    if any(abs(m[3][j] - (0.0, 0.0, 0.0, 1.0)[j]) > 1e-9 for j in range(4)):
        raise _Bad(path, "must be rigid: last row must be [0, 0, 0, 1]")
    r = [row[:3] for row in m[:3]]
    rtr = _matmul3([list(col) for col in zip(*r)], r)
    error = max(abs(rtr[i][j] - (1.0 if i == j else 0.0)) for i in range(3) for j in range(3))
    if error > POSE_TOLERANCE or _det3(r) <= 0:
        raise _Bad(path, "must be rigid: its 3x3 part must be a rotation (orthonormal, det +1)")
    if error > 1e-12:
        r = _orthonormalise(r)
    return tuple(tuple(r[i]) + (m[i][3],) for i in range(3)) + ((0.0, 0.0, 0.0, 1.0),)  # type: ignore[return-value]


def pose_from_position_rpy(position: Vec3, rpy_deg: Vec3 = (0.0, 0.0, 0.0)) -> Pose:
    """4×4 pose from a position (metres) and roll, pitch, yaw (degrees): R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cr, sr = math.cos(math.radians(rpy_deg[0])), math.sin(math.radians(rpy_deg[0]))
    cp, sp = math.cos(math.radians(rpy_deg[1])), math.sin(math.radians(rpy_deg[1]))
    cy, sy = math.cos(math.radians(rpy_deg[2])), math.sin(math.radians(rpy_deg[2]))
    r = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
         [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
         [-sp, cp * sr, cp * cr]]
    return tuple(tuple(r[i]) + (float(position[i]),) for i in range(3)) + ((0.0, 0.0, 0.0, 1.0),)  # type: ignore[return-value]


def _placement(args: Mapping[str, Any], prefix: str, required: bool) -> Pose:
    """``pose``, or ``position`` with optional ``rpy``; identity when neither and not required."""
    where = f"{prefix}." if prefix else ""
    has_pose = args.get("pose") is not None
    has_position = args.get("position") is not None
    if has_pose and (has_position or args.get("rpy") is not None):
        raise _Bad(f"{where}pose", "give either pose or position/rpy, not both")
    if has_pose:
        return _pose(args["pose"], f"{where}pose")
    if has_position or args.get("rpy") is not None:
        position = _vec3(args["position"], f"{where}position") if has_position else (0.0, 0.0, 0.0)
        rpy = _vec3(args["rpy"], f"{where}rpy") if args.get("rpy") is not None else (0.0, 0.0, 0.0)
        return pose_from_position_rpy(position, rpy)
    if required:
        raise _Bad(f"{where}pose", "is missing (give pose, or position and optionally rpy)")
    return IDENTITY_POSE


# --- object params -----------------------------------------------------------------------------


def _mapping(value: Any, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _Bad(path, f"must be a map, got {_show(value)}")
    return value


def _reject_unknown(given: Mapping[str, Any], known: set[str], path: str, strict: bool) -> None:
    for key in given:
        if key not in known:
            where = f"{path}.{key}" if path else str(key)
            if strict:
                raise _Bad(where, f"unknown field (expected {', '.join(sorted(known)) or 'none'})")
            log.debug("ignoring unknown field %r", where)


def _require(params: Mapping[str, Any], key: str, path: str) -> Any:
    if key not in params or params[key] is None:
        raise _Bad(f"{path}.{key}", "is missing")
    return params[key]


_SIMPLE_SHAPES: dict[str, dict[str, Callable[[Any, str], Any]]] = {
    "cube": {"size": _positive},
    "box": {"extents": _positive_vec3},
    "sphere": {"radius": _positive},
    "cylinder": {"radius": _positive, "height": _positive},
    "frustum": {"bottom_radius": _non_negative, "top_radius": _non_negative, "height": _positive},
}


def _mesh_params(params: Mapping[str, Any], path: str, strict: bool) -> dict[str, Any]:
    if "path" in params and ("vertices" in params or "faces" in params):
        raise _Bad(f"{path}.path", "give either path or vertices and faces, not both")
    if "path" in params:
        _reject_unknown(params, {"path"}, path, strict)
        return {"path": _text(params["path"], f"{path}.path")}
    _reject_unknown(params, {"vertices", "faces"}, path, strict)
    if "vertices" not in params and "faces" not in params:
        raise _Bad(f"{path}.path", "is missing (give path, or vertices and faces)")
    raw_vertices = _sequence(_require(params, "vertices", path), f"{path}.vertices")
    raw_faces = _sequence(_require(params, "faces", path), f"{path}.faces")
    if len(raw_vertices) < 3:
        raise _Bad(f"{path}.vertices", f"must hold at least 3 vertices, got {len(raw_vertices)}")
    if not raw_faces:
        raise _Bad(f"{path}.faces", "must hold at least 1 face")
    vertices = tuple(_vec3(v, f"{path}.vertices[{i}]") for i, v in enumerate(raw_vertices))
    faces = []
    for i, face in enumerate(raw_faces):
        items = _sequence(face, f"{path}.faces[{i}]", 3)
        idx = tuple(_integer(v, f"{path}.faces[{i}][{j}]") for j, v in enumerate(items))
        for j, k in enumerate(idx):
            if not 0 <= k < len(vertices):
                raise _Bad(f"{path}.faces[{i}][{j}]", f"must index a vertex (0..{len(vertices) - 1}), got {k}")
        faces.append(idx)
    return {"vertices": vertices, "faces": tuple(faces)}


def _part(value: Any, path: str, strict: bool, depth: int) -> Mapping[str, Any]:
    part = _mapping(value, path)
    _reject_unknown(part, {"shape", "params", "pose", "position", "rpy"}, path, strict)
    shape = _enum(SHAPES)(_require(part, "shape", path), f"{path}.shape")
    params = _object_params(shape, _require(part, "params", path), f"{path}.params", strict, depth)
    pose = _placement(part, path, required=False)
    return MappingProxyType({"shape": shape, "params": params, "pose": pose})


def object_params(shape: str, params: Any, path: str = "params", *, strict: bool = False) -> Mapping[str, Any]:
    """Check and normalise an object's params for its shape; returns a read-only map.

    cube {size}, box {extents [x, y, z]}, sphere {radius}, cylinder {radius, height},
    frustum {bottom_radius, top_radius, height} (radii ≥ 0, not both 0), mesh {path} or
    {vertices (v, 3), faces (f, 3) vertex indices}, composite {parts: [{shape, params,
    pose | position/rpy}, ...]} nested up to MAX_COMPOSITE_DEPTH. Lengths in metres,
    all finite; sizes > 0. Lists become tuples. Unknown keys are dropped, or refused
    when ``strict``. Raises :class:`CommandError` (``bad_request``) naming the field.
    """
    try:
        return _object_params(shape, params, path, strict, 0)
    except _Bad as bad:
        raise CommandError(BAD_REQUEST, f"field '{bad.path}' {bad.problem}") from None


def _object_params(shape: str, params: Any, path: str, strict: bool, depth: int) -> Mapping[str, Any]:
    given = _mapping(params, path)
    if shape in _SIMPLE_SHAPES:
        spec = _SIMPLE_SHAPES[shape]
        _reject_unknown(given, set(spec), path, strict)
        out = {key: convert(_require(given, key, path), f"{path}.{key}") for key, convert in spec.items()}
        if shape == "frustum" and out["bottom_radius"] == 0 and out["top_radius"] == 0:
            raise _Bad(f"{path}.bottom_radius", "and top_radius must not both be 0")
        return MappingProxyType(out)
    if shape == "mesh":
        return MappingProxyType(_mesh_params(given, path, strict))
    if shape == "composite":
        if depth >= MAX_COMPOSITE_DEPTH:
            raise _Bad(path, f"composites nest at most {MAX_COMPOSITE_DEPTH} deep")
        _reject_unknown(given, {"parts"}, path, strict)
        parts = _sequence(_require(given, "parts", path), f"{path}.parts")
        if not parts:
            raise _Bad(f"{path}.parts", "must hold at least one part")
        normalised = tuple(_part(p, f"{path}.parts[{i}]", strict, depth + 1) for i, p in enumerate(parts))
        return MappingProxyType({"parts": normalised})
    raise _Bad("shape", f"must be one of {'|'.join(SHAPES)}, got {_show(shape)}")


def _thaw(value: Any) -> Any:
    """Frozen value -> plain msgpack/JSON/TOML-friendly data (dicts, lists)."""
    if isinstance(value, Mapping):
        return {key: _thaw(v) for key, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


# --- the commands ------------------------------------------------------------------------------

_REQUIRED = object()


@dataclass(frozen=True)
class Field:
    """One argument of a command: wire ``key``, dataclass ``attr``, converter, default, doc."""

    key: str
    attr: str
    convert: Callable[[Any, str], Any]
    default: Any = _REQUIRED
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED


def _motion_fields(duration: float) -> tuple[Field, ...]:
    return (
        Field("duration", "duration", _duration, duration, "seconds > 0, reach/retreat time"),
        Field("profile", "profile", _enum(PROFILES), "poly", "poly|linear|minjerk (docs/motion.md)"),
        Field("n", "n", _exponent, 1, f"integer 1..{MAX_N}, exponent of the poly profile"),
        Field("wait", "wait", _boolean, False, "bool: reply when the action is finished"),
    )


@dataclass(frozen=True)
class Command:
    """Base of every command value. ``cmd`` is the wire command name; FIELDS drive parsing."""

    cmd: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    FIELDS: ClassVar[tuple[Field, ...]] = ()
    #: Extra keys accepted on input that are folded into FIELDS (e.g. position/rpy -> pose).
    ALIASES: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def _values(cls, args: Mapping[str, Any]) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for f in cls.FIELDS:
            raw = args.get(f.key)
            if raw is None:
                if f.required:
                    raise _Bad(f.key, "is missing")
                values[f.attr] = f.default
            else:
                values[f.attr] = f.convert(raw, f.key)
        return values

    @classmethod
    def from_args(cls, args: Mapping[str, Any], strict: bool = False) -> "Command":
        known = {f.key for f in cls.FIELDS} | set(cls.ALIASES)
        _reject_unknown({k: v for k, v in args.items() if k not in ENVELOPE_KEYS}, known, "", strict)
        command = cls(**cls._values(args))
        command._check()
        return command

    def _check(self) -> None:
        """Cross-field rules; raise _Bad."""

    def to_args(self) -> dict[str, Any]:
        """Plain argument map (no ``cmd``); optional fields left at None are omitted."""
        out = {}
        for f in self.FIELDS:
            value = getattr(self, f.attr)
            if value is not None:
                out[f.key] = _thaw(value)
        return out

    def to_request(self, request_id: Any = None) -> dict[str, Any]:
        """The full request map: ``{"v": 1, "id": ..., "cmd": cmd, **args}``."""
        return {"v": PROTOCOL_VERSION, "id": request_id, "cmd": self.cmd, **self.to_args()}


@dataclass(frozen=True)
class Ping(Command):
    cmd: ClassVar[str] = "ping"
    summary: ClassVar[str] = "liveness check; replies with the server's clock"


@dataclass(frozen=True)
class Describe(Command):
    cmd: ClassVar[str] = "describe"
    summary: ClassVar[str] = "server version, commands, actors, objects and gloves"


@dataclass(frozen=True)
class AddActor(Command):
    cmd: ClassVar[str] = "add_actor"
    summary: ClassVar[str] = "add an actor standing at position, facing yaw"
    name: str
    position: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    height: float = DEFAULT_HEIGHT
    hand_length: float | None = None
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("name", "name", _name, doc="actor name (also the topic suffix posture/<name>)"),
        Field("position", "position", _vec3, (0.0, 0.0, 0.0), "[x, y, z] metres, world frame, floor between the feet"),
        Field("yaw", "yaw_deg", _number, 0.0, "degrees about +Z; 0 faces +X"),
        Field("height", "height", _positive, DEFAULT_HEIGHT, "metres > 0; segment lengths scale with it"),
        Field("hand_length", "hand_length", _optional(_positive), None,
              "metres > 0, wrist to middle fingertip; default derived from height"),
    )

    def _check(self) -> None:
        if self.hand_length is not None and self.hand_length >= self.height / 2:
            raise _Bad("hand_length", f"must be less than half the height ({self.height / 2:g} m), got {self.hand_length:g}")


@dataclass(frozen=True)
class RemoveActor(Command):
    cmd: ClassVar[str] = "remove_actor"
    summary: ClassVar[str] = "remove an actor; objects it held stay where they are"
    name: str
    FIELDS: ClassVar[tuple[Field, ...]] = (Field("name", "name", _name, doc="actor name"),)


@dataclass(frozen=True)
class AddObject(Command):
    cmd: ClassVar[str] = "add_object"
    summary: ClassVar[str] = "add an object of a shape at a pose"
    name: str
    shape: str
    params: Mapping[str, Any]
    pose: Pose = IDENTITY_POSE
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("name", "name", _name, doc="object name"),
        Field("shape", "shape", _enum(SHAPES), doc="|".join(SHAPES)),
        Field("params", "params", _mapping, doc="map, by shape (see Object params)"),
        Field("pose", "pose", _pose, IDENTITY_POSE, "4x4 rigid, rows, metres; or position [+ rpy]"),
    )
    ALIASES: ClassVar[frozenset[str]] = frozenset({"position", "rpy"})

    @classmethod
    def _values(cls, args: Mapping[str, Any]) -> dict[str, Any]:
        name = _name(_required(args, "name"), "name")
        shape = _enum(SHAPES)(_required(args, "shape"), "shape")
        return {"name": name, "shape": shape, "params": args.get("params"),
                "pose": _placement(args, "", required=False)}

    @classmethod
    def from_args(cls, args: Mapping[str, Any], strict: bool = False) -> "Command":
        known = {f.key for f in cls.FIELDS} | set(cls.ALIASES)
        _reject_unknown({k: v for k, v in args.items() if k not in ENVELOPE_KEYS}, known, "", strict)
        values = cls._values(args)
        values["params"] = _object_params(values["shape"], _required(args, "params"), "params", strict, 0)
        return cls(**values)


@dataclass(frozen=True)
class RemoveObject(Command):
    cmd: ClassVar[str] = "remove_object"
    summary: ClassVar[str] = "remove an object; hands holding it open"
    name: str
    FIELDS: ClassVar[tuple[Field, ...]] = (Field("name", "name", _name, doc="object name"),)


@dataclass(frozen=True)
class MoveObject(Command):
    cmd: ClassVar[str] = "move_object"
    summary: ClassVar[str] = "place an object at a new pose at once"
    name: str
    pose: Pose
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("name", "name", _name, doc="object name"),
        Field("pose", "pose", _pose, doc="4x4 rigid, rows, metres; or position [+ rpy]"),
    )
    ALIASES: ClassVar[frozenset[str]] = frozenset({"position", "rpy"})

    @classmethod
    def _values(cls, args: Mapping[str, Any]) -> dict[str, Any]:
        return {"name": _name(_required(args, "name"), "name"), "pose": _placement(args, "", required=True)}


@dataclass(frozen=True)
class Grasp(Command):
    cmd: ClassVar[str] = "grasp"
    summary: ClassVar[str] = "plan, reach and close the hand(s) of an actor on an object"
    actor: str
    object: str
    hands: str = "auto"
    strategy: str = "auto"
    duration: float = 1.0
    profile: str = "poly"
    n: int = 1
    wait: bool = False
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("actor", "actor", _name, doc="actor name"),
        Field("object", "object", _name, doc="object name (or another actor's body part)"),
        Field("hands", "hands", _enum(HANDS), "auto", "|".join(HANDS) + "; auto lets the planner choose"),
        Field("strategy", "strategy", _enum(STRATEGIES), "auto", "|".join(STRATEGIES) + "; auto from Table 1"),
    ) + _motion_fields(1.0)


@dataclass(frozen=True)
class Release(Command):
    cmd: ClassVar[str] = "release"
    summary: ClassVar[str] = "open the hand(s) and retreat; the object stays where it is"
    actor: str
    object: str | None = None
    hands: str = "auto"
    duration: float = 0.5
    profile: str = "poly"
    n: int = 1
    wait: bool = False
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("actor", "actor", _name, doc="actor name"),
        Field("object", "object", _optional(_name), None, "object name; default whatever the hands hold"),
        Field("hands", "hands", _enum(HANDS), "auto", "|".join(HANDS) + "; auto = every hand holding it"),
    ) + _motion_fields(0.5)


@dataclass(frozen=True)
class Give(Command):
    cmd: ClassVar[str] = "give"
    summary: ClassVar[str] = "from_actor holds the object, to_actor grasps it, then from_actor releases"
    from_actor: str
    to_actor: str
    object: str
    hands: str = "auto"
    strategy: str = "auto"
    duration: float = 1.0
    profile: str = "poly"
    n: int = 1
    wait: bool = False
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("from", "from_actor", _name, doc="actor holding the object"),
        Field("to", "to_actor", _name, doc="actor receiving it"),
        Field("object", "object", _name, doc="object name"),
        Field("hands", "hands", _enum(HANDS), "auto", "receiver's hands: " + "|".join(HANDS)),
        Field("strategy", "strategy", _enum(STRATEGIES), "auto", "receiver's strategy: " + "|".join(STRATEGIES)),
    ) + _motion_fields(1.0)

    def _check(self) -> None:
        if self.from_actor == self.to_actor:
            raise _Bad("to", f"must differ from 'from' ({self.from_actor!r})")


def _actor_pair(value: Any, path: str) -> tuple[str, str]:
    items = _sequence(value, path, 2)
    pair = (_name(items[0], f"{path}[0]"), _name(items[1], f"{path}[1]"))
    if pair[0] == pair[1]:
        raise _Bad(path, f"must name two different actors, got {pair[0]!r} twice")
    return pair


@dataclass(frozen=True)
class Handshake(Command):
    cmd: ClassVar[str] = "handshake"
    summary: ClassVar[str] = "actors[0] holds its hand out, actors[1] grasps it, then actors[0] closes"
    actors: tuple[str, str]
    side: str = "right"
    duration: float = 1.0
    profile: str = "poly"
    n: int = 1
    wait: bool = False
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("actors", "actors", _actor_pair, doc="[offering actor, grasping actor]"),
        Field("side", "side", _enum(SIDES), "right", "left|right, the hand both use"),
    ) + _motion_fields(1.0)


@dataclass(frozen=True)
class AttachGlove(Command):
    cmd: ClassVar[str] = "attach_glove"
    summary: ClassVar[str] = "drive an actor's hand live from a glove daemon's hand/<glove> frames"
    actor: str
    side: str
    glove: str
    endpoint: str | None = None
    fl3_per_fl2: float = 2.0 / 3.0
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("actor", "actor", _name, doc="actor name"),
        Field("side", "side", _enum(SIDES), doc="left|right, the hand the glove drives"),
        Field("glove", "glove", _name, doc="glove name (topic hand/<glove>)"),
        Field("endpoint", "endpoint", _optional(_endpoint), None,
              "daemon PUB endpoint, e.g. tcp://127.0.0.1:7301; needed unless already subscribed"),
        Field("fl3_per_fl2", "fl3_per_fl2", _fl3_ratio, 2.0 / 3.0,
              "0..1.5: each finger's fl3 (distal joint) follows fl2 times this (the glove has no "
              "distal sensor; default 2/3, Rijpkema & Girard 1991)"),
    )



@dataclass(frozen=True)
class DetachGlove(Command):
    cmd: ClassVar[str] = "detach_glove"
    summary: ClassVar[str] = "stop live driving; the hand keeps its last posture"
    actor: str
    side: str | None = None
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("actor", "actor", _name, doc="actor name"),
        Field("side", "side", _optional(_enum(SIDES)), None, "left|right; default both hands"),
    )


@dataclass(frozen=True)
class RunScenario(Command):
    cmd: ClassVar[str] = "run_scenario"
    summary: ClassVar[str] = "load a scenario file's content into the scene and play its timeline"
    scenario: str
    filename: str = "<scenario>"
    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("scenario", "scenario", lambda v, p: _text(v, p, MAX_SCENARIO_BYTES),
              doc="the TOML text of a scenario file (docs/scenarios.md), at most 1 MiB"),
        Field("filename", "filename", lambda v, p: _text(v, p, 512), "<scenario>", "name used in error messages"),
    )


@dataclass(frozen=True)
class Reset(Command):
    cmd: ClassVar[str] = "reset"
    summary: ClassVar[str] = "remove every actor, object and glove attachment"


@dataclass(frozen=True)
class Stats(Command):
    cmd: ClassVar[str] = "stats"
    summary: ClassVar[str] = "tick rate, frames in and out, drops, latency percentiles"


def _required(args: Mapping[str, Any], key: str) -> Any:
    if args.get(key) is None:
        raise _Bad(key, "is missing")
    return args[key]


#: cmd -> command class, in DESIGN.md's order.
COMMANDS: dict[str, type[Command]] = {cls.cmd: cls for cls in (
    Ping, Describe, AddActor, RemoveActor, AddObject, RemoveObject, MoveObject, Grasp, Release,
    Give, Handshake, AttachGlove, DetachGlove, RunScenario, Reset, Stats)}


def parse_command(cmd: Any, args: Mapping[str, Any] | None = None, *, strict: bool = False) -> Command:
    """Validate and normalise one command.

    cmd : the command name (``"grasp"``); args : its arguments (a map; the envelope keys
    ``v``, ``id``, ``cmd`` are ignored if present; None means no arguments). A key whose
    value is nil/None counts as absent. Unknown keys are ignored, as DESIGN.md asks of
    readers, unless ``strict`` (scenario files), where they are refused.

    Raises :class:`CommandError`: ``unknown_command`` for a name not in :data:`COMMANDS`,
    ``bad_request`` (message ``"<cmd>: field '<path>' <problem>"``) for anything else.
    """
    if not isinstance(cmd, str):
        raise CommandError(BAD_REQUEST, f"field 'cmd' must be a string, got {_show(cmd)}")
    cls = COMMANDS.get(cmd)
    if cls is None:
        raise CommandError(UNKNOWN_COMMAND, f"unknown command {_show(cmd)}; expected one of {', '.join(COMMANDS)}")
    if args is None:
        args = {}
    if not isinstance(args, Mapping):
        raise CommandError(BAD_REQUEST, f"{cmd}: arguments must be a map, got {_show(args)}")
    if any(not isinstance(key, str) for key in args):
        raise CommandError(BAD_REQUEST, f"{cmd}: argument names must be strings")
    try:
        return cls.from_args(args, strict=strict)
    except _Bad as bad:
        raise CommandError(BAD_REQUEST, f"{cmd}: field '{bad.path}' {bad.problem}") from None


def parse_request(request: Mapping[str, Any], *, strict: bool = False) -> Command:
    """Parse a whole request map ``{"v": 1, "id": ..., "cmd": ..., ...}`` (version not checked here)."""
    if not isinstance(request, Mapping):
        raise CommandError(BAD_REQUEST, f"request must be a map, got {_show(request)}")
    if request.get("cmd") is None:
        raise CommandError(BAD_REQUEST, "field 'cmd' missing")
    return parse_command(request["cmd"], request, strict=strict)


def command_catalog() -> list[dict[str, Any]]:
    """Every command with its fields (key, required, default, doc): for ``describe`` and docs."""
    catalog = []
    for name, cls in COMMANDS.items():
        entries = []
        for f in cls.FIELDS:
            entry: dict[str, Any] = {"key": f.key, "required": f.required, "doc": f.doc}
            if not f.required:
                entry["default"] = _thaw(f.default)
            entries.append(entry)
        catalog.append({"cmd": name, "summary": cls.summary, "fields": entries})
    return catalog


__all__ = [
    "AddActor", "AddObject", "AttachGlove", "BAD_REQUEST", "COMMANDS", "Command", "CommandError",
    "DEFAULT_HEIGHT", "Describe", "DetachGlove", "Field", "Give", "Grasp", "HANDS", "Handshake",
    "IDENTITY_POSE", "MoveObject", "PROFILES", "Ping", "Release", "RemoveActor", "RemoveObject",
    "Reset", "RunScenario", "SHAPES", "SIDES", "STRATEGIES", "Stats", "UNKNOWN_COMMAND",
    "command_catalog", "object_params", "parse_command", "parse_request", "pose_from_position_rpy",
]
