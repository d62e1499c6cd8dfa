"""The heuristic grasp decision: the paper's Table 1 and its two rules.

Our reading of Table 1 (small and large are measured against the actor's hand):

| object   | size                           | grasp   |
|----------|--------------------------------|---------|
| cube     | fits between thumb and fingers | lateral |
| cube     | small                          | pinch   |
| sphere   | small diameter                 | tripod  |
| sphere   | large diameter                 | wrap    |
| cylinder | small height (a disc)          | disk    |
| cylinder | small diameter                 | pinch   |
| cylinder | large diameter                 | wrap    |
| frustum  | thin part                      | pinch   |
| frustum  | thick part                     | wrap    |

and in all cases: pinch when the primitive is too small for more than two fingers, two
hands when it is too large for one. A box decides like a cube on its grasp span (its
smallest extent); a mesh decides by its tightest bounding volume (box, sphere or
cylinder); a composite by the part being grasped. Thresholds are named, derived from
the hand (:class:`HandMeasures`), and documented in docs/planner.md.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from prehension.kinematics import anthropometry as A
from prehension.kinematics.model import ActorModel
from prehension.objects.bounds import bounding_primitive
from prehension.server.errors import ServerError

#: Fraction of hand length: the largest object one hand holds (~8.5 cm for a 19 cm
#: hand). Measured on our own hand model: one-hand wraps reach force closure up to a
#: sphere of ~8 cm; beyond, the fingers cannot get around it (benchmarks/grasp_quality.py).
ONE_HAND_SPAN_PER_L = 0.45
#: Fraction of hand length separating small from large (~5.7 cm for a 19 cm hand):
#: below it the fingertips reach around the object without the palm.
SMALL_PER_L = 0.30
#: Two side-by-side finger breadths: an object narrower than this in the direction the
#: fingers line up cannot take more than two fingers.
TWO_FINGERS = 2.0
#: A cylinder is a disc when its height is at most this fraction of its diameter.
DISC_HEIGHT_RATIO = 0.3
#: The widest block that fits between the thumb pad and the side of the index (6.2 cm
#: for a 19 cm hand). Measured on our hand model: a search over every thumb and index
#: posture within the limits finds no opening wider than ~7 cm with the pad facing the
#: index's side, and the lateral grip holds cubes up to 6.4 cm (docs/sensors.md).
#: A block wider than this does not "fit between thumb and fingers": two hands.
LATERAL_MAX_PER_L = 0.33


class DecisionError(ServerError):
    """The object cannot be decided on (an unknown shape, a bad part selector)."""


@dataclass(frozen=True)
class HandMeasures:
    """The hand dimensions the decision compares objects with, metres."""

    hand_length: float
    finger_breadth: float
    two_finger_span: float
    small: float
    one_hand_span: float
    lateral_max: float

    @classmethod
    def from_model(cls, model: ActorModel) -> "HandMeasures":
        L = model.hand_length
        breadth = 2.0 * A.FINGERS["index"][3] * L
        return cls(L, breadth, TWO_FINGERS * breadth, SMALL_PER_L * L, ONE_HAND_SPAN_PER_L * L,
                   LATERAL_MAX_PER_L * L)


@dataclass(frozen=True)
class GraspDecision:
    """What to do with an object, and why.

    shape       : the shape decided on (for a mesh: its bounding volume's shape)
    size_class  : 'too_small_for_three' | 'small' | 'large' | 'disc' | 'too_large'
    measure     : the dimension that decided ('size', 'diameter', 'height', ...)
    value       : that dimension, metres
    threshold   : the named threshold it was compared with, and its value in metres
    strategy    : 'pinch' | 'tripod' | 'lateral' | 'wrap' | 'disk'
    hands       : 1 or 2
    part        : which part is grasped (frustum 'thin'/'thick', composite part index)
    bounding    : for meshes and composites, the bounding volume used
    reason      : one sentence for people
    """

    shape: str
    size_class: str
    measure: str
    value: float
    threshold: str
    threshold_value: float
    strategy: str
    hands: int
    part: str | int | None
    bounding: str | None
    reason: str

    def to_dict(self) -> dict:
        return asdict(self)


def _rule_or(shape: str, span: float, line: float, m: HandMeasures, measure: str, part=None, bounding=None):
    """The two rules that hold in all cases; None when neither applies."""
    if span > m.one_hand_span:
        return GraspDecision(shape, "too_large", measure, span, "one_hand_span", m.one_hand_span, "wrap", 2, part,
                             bounding, f"{measure} {span * 100:.1f} cm is larger than one hand opens "
                             f"({m.one_hand_span * 100:.1f} cm): two hands")
    if max(span, line) < m.two_finger_span:
        return GraspDecision(shape, "too_small_for_three", measure, max(span, line), "two_finger_span",
                             m.two_finger_span, "pinch", 1, part, bounding,
                             f"{shape} under {m.two_finger_span * 100:.1f} cm (two finger breadths): "
                             "too small for more than two fingers: pinch")
    return None


def _decision(shape, size_class, measure, value, threshold, m, strategy, part=None, bounding=None, why=""):
    return GraspDecision(shape, size_class, measure, value, threshold, getattr(m, threshold), strategy, 1, part,
                         bounding, why)


def decide_primitive(shape: str, params: dict, m: HandMeasures, part: str | None = None,
                     bounding: str | None = None) -> GraspDecision:
    """Decide on a primitive given by its wire shape and params (metres)."""
    if shape in ("cube", "box"):
        ext = sorted([params["size"]] * 3 if shape == "cube" else params["extents"])
        span, line = ext[0], ext[1]
        measure = "size" if shape == "cube" else "smallest extent"
        ruled = _rule_or(shape, span, line, m, measure, bounding=bounding)
        if ruled:
            return ruled
        if span <= m.small:
            return _decision(shape, "small", measure, span, "small", m, "pinch", bounding=bounding,
                             why=f"small {shape} ({span * 100:.1f} cm <= {m.small * 100:.1f} cm): pinch")
        if span > m.lateral_max:  # too wide for the thumb-index opening: too large for one hand
            return GraspDecision(shape, "too_large", measure, span, "lateral_max", m.lateral_max, "wrap", 2, None,
                                 bounding, f"{shape} of {span * 100:.1f} cm does not fit between thumb and fingers "
                                 f"({m.lateral_max * 100:.1f} cm): two hands")
        return _decision(shape, "large", measure, span, "lateral_max", m, "lateral", bounding=bounding,
                         why=f"{shape} of {span * 100:.1f} cm fits between thumb and fingers: lateral")
    if shape == "sphere":
        d = 2 * params["radius"]
        ruled = _rule_or(shape, d, d, m, "diameter", bounding=bounding)
        if ruled:
            return ruled
        if d <= m.small:
            return _decision(shape, "small", "diameter", d, "small", m, "tripod", bounding=bounding,
                             why=f"small sphere ({d * 100:.1f} cm diameter): tripod")
        return _decision(shape, "large", "diameter", d, "small", m, "wrap", bounding=bounding,
                         why=f"large sphere ({d * 100:.1f} cm diameter): wrap")
    if shape == "cylinder":
        d, h = 2 * params["radius"], params["height"]
        if h <= DISC_HEIGHT_RATIO * d and d > m.small:
            if d > m.one_hand_span:
                return _rule_or(shape, d, d, m, "diameter", bounding=bounding)
            return GraspDecision(shape, "disc", "height", h, "disc_height_ratio x diameter", DISC_HEIGHT_RATIO * d,
                                 "disk", 1, None, bounding,
                                 f"disc: height {h * 100:.1f} cm <= {DISC_HEIGHT_RATIO} x diameter: disk")
        ruled = _rule_or(shape, d, h, m, "diameter", bounding=bounding)
        if ruled:
            return ruled
        if d <= m.small:
            return _decision(shape, "small", "diameter", d, "small", m, "pinch", bounding=bounding,
                             why=f"thin cylinder ({d * 100:.1f} cm diameter): pinch")
        return _decision(shape, "large", "diameter", d, "small", m, "wrap", bounding=bounding,
                         why=f"cylinder of {d * 100:.1f} cm diameter: wrap")
    if shape == "frustum":
        r0, r1, h = params["bottom_radius"], params["top_radius"], params["height"]
        if part is None:  # the thin part when it is small enough to pinch, else the thick one
            part = "thin" if 2 * min(r0, r1) <= m.small else "thick"
        if part not in ("thin", "thick"):
            raise DecisionError(f"frustum part must be 'thin' or 'thick', got {part!r}")
        d = 2 * (min(r0, r1) if part == "thin" else max(r0, r1))
        ruled = _rule_or(shape, d, h, m, f"{part} part diameter", part, bounding)
        if ruled:
            return ruled
        if part == "thin" and d <= m.small:
            return _decision(shape, "small", "thin part diameter", d, "small", m, "pinch", part, bounding,
                             f"frustum's thin part ({d * 100:.1f} cm): pinch")
        return _decision(shape, "large", f"{part} part diameter", d, "small", m, "wrap", part, bounding,
                         f"frustum's {part} part ({d * 100:.1f} cm): wrap")
    raise DecisionError(f"cannot decide on shape {shape!r}")


def decide(obj, m: HandMeasures, part: str | int | None = None) -> GraspDecision:
    """Decide how to grasp ``obj`` (a prehension.objects object).

    part: for a frustum 'thin' or 'thick' (default: thin if small enough to pinch);
    for a composite the index of the part to grasp (default 0).
    """
    shape = obj.shape
    if shape == "mesh":
        bshape, bparams, _ = bounding_primitive(obj)
        d = decide_primitive(bshape, bparams, m, bounding=f"bounding {bshape}")
        return GraspDecision(**{**d.to_dict(), "shape": "mesh", "reason": f"mesh by its bounding {bshape}: {d.reason}"})
    if shape == "composite":
        parts = obj.parts
        index = 0 if part is None else part
        if not isinstance(index, int) or not 0 <= index < len(parts):
            raise DecisionError(f"composite part must be an index 0..{len(parts) - 1}, got {part!r}")
        d = decide(parts[index], m)
        return GraspDecision(**{**d.to_dict(), "part": index, "bounding": f"part {index} ({parts[index].shape})",
                                "reason": f"part {index}: {d.reason}"})
    return decide_primitive(shape, obj.to_params(), m, part if shape == "frustum" else None)
