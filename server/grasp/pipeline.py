"""One grasp, start to finish: decision, object frame, IK, preshape, closing, quality.

This is the pure pipeline the CLI, the scenes and the server share. Nothing moves in
time here (the arm's trajectory is the scene's business): the arm is put at the IK
posture and the fingers close from the strategy's preshape.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from prehension.server.grasp.decision import GraspDecision, HandMeasures, decide
from prehension.server.grasp.frame import FrameSearch, GraspFrame
from prehension.server.grasp.quality import GraspQuality, grasp_quality
from prehension.kinematics.model import ActorModel
from prehension.server.sensors.closing import ClosingHand, ClosingResult, close_hands
from prehension.server.grasp.strategies import get_strategy, preshape

#: Friction coefficient for the quality measure (the issue's default).
DEFAULT_MU = 0.5


@dataclass(frozen=True)
class GraspOutcome:
    """Everything one grasp produced. ``posture`` (n,) degrees: the actor at the end."""

    decision: GraspDecision
    frames: tuple[GraspFrame, ...]
    closing: ClosingResult | None
    posture: np.ndarray
    quality: GraspQuality | None  # hard-finger
    quality_soft: GraspQuality | None
    holds: bool
    reason: str
    timings_ms: dict

    @property
    def reachable(self) -> bool:
        return bool(self.frames) and all(f.reachable for f in self.frames)

    def object_contacts(self, name: str = "object") -> list:
        if self.closing is None:
            return []
        return [c for h in self.closing.hands for c in h.contacts if c.target == f"object:{name}"]

    def max_penetration(self) -> float:
        if self.closing is None:
            return 0.0
        return max([h.max_penetration for h in self.closing.hands], default=0.0)

    def to_dict(self) -> dict:
        return {
            "decision": self.decision.to_dict(),
            "frames": [f.to_dict() for f in self.frames],
            "reachable": self.reachable,
            "hands": [h.to_dict() for h in self.closing.hands] if self.closing else [],
            "complete": bool(self.closing and self.closing.complete),
            "quality": self.quality.to_dict() if self.quality else None,
            "quality_soft": self.quality_soft.to_dict() if self.quality_soft else None,
            "holds": self.holds,
            "reason": self.reason,
            "max_penetration_m": max(self.max_penetration(), 0.0),
            "timings_ms": self.timings_ms,
        }


def grasp(model: ActorModel, obj, *, name: str = "object", base: np.ndarray | None = None,
          q_current: np.ndarray | None = None, strategy: str | None = None, sides: tuple[str, ...] | None = None,
          part=None, obstacles=(), obstacle_names=(), mu: float = DEFAULT_MU,
          search: FrameSearch | None = None) -> GraspOutcome:
    """Grasp ``obj`` with ``model`` standing at ``base``; a strategy overrides Table 1.

    The outcome says whether the hands hold the object: force closure of the contacts
    with the soft-finger model (so that a two-finger pinch can hold), at friction ``mu``.
    """
    t0 = time.perf_counter()
    base = np.eye(4) if base is None else np.asarray(base, float)
    q = model.rest_posture() if q_current is None else np.array(q_current, float)
    decision = decide(obj, HandMeasures.from_model(model), part)
    if strategy not in (None, "auto"):
        get_strategy(strategy)
        decision = replace(decision, strategy=strategy, reason=f"{decision.reason}; strategy {strategy} asked for")
    search = search or FrameSearch(model, base)
    frames = tuple(search.plan(obj, decision, q, sides))
    t1 = time.perf_counter()
    if not frames or not all(f.reachable for f in frames):
        return GraspOutcome(decision, frames, None, q, None, None, False, "unreachable",
                            {"plan": (t1 - t0) * 1e3})
    st = get_strategy(decision.strategy)
    posture = q.copy()
    for f in frames:  # arms at their IK postures (each only changes its own arm)
        arm = search._ik[f.side].chain.dofs
        posture[arm] = f.ik.posture[arm]
    for f in frames:
        posture = preshape(model, f.side, st, posture)
    hands = [ClosingHand(model, f.side, st, posture, base, label=f.side) for f in frames]
    closing = close_hands(hands, [obj, *obstacles], [name, *obstacle_names])
    for h in closing.hands:  # merge each hand's closed DOFs into one posture
        dofs = model.hand_dofs(h.side)
        posture[dofs] = h.posture[dofs]
    t2 = time.perf_counter()
    contacts = [c for h in closing.hands for c in h.contacts if c.target == f"object:{name}"]
    quality = quality_soft = None
    if contacts:
        pts = np.array([c.point for c in contacts])
        nrm = np.array([c.normal for c in contacts])
        scale = float(obj.bounding_radius)
        quality = grasp_quality(pts, nrm, obj.center, scale, mu=mu, model="hard")
        quality_soft = grasp_quality(pts, nrm, obj.center, scale, mu=mu, model="soft")
    holds = bool(quality_soft and quality_soft.force_closure)
    reason = "holds (force closure)" if holds else (
        "no contact" if not contacts else f"does not hold: {quality_soft.reason}")
    t3 = time.perf_counter()
    return GraspOutcome(decision, frames, closing, posture, quality, quality_soft, holds, reason,
                        {"plan": (t1 - t0) * 1e3, "close": (t2 - t1) * 1e3, "quality": (t3 - t2) * 1e3})
