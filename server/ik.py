"""Hand-center inverse kinematics over one side's 11-DOF arm (clavicle to wrist).

Damped least squares on the geometric Jacobian, linearised at the current posture
(the paper's Phillips et al. 1990 scheme), with

* joint limits always respected: a joint that sits on a limit and is pushed outward
  is removed from the Jacobian for that step (an active set), then every step is
  clamped into the limits;
* a secondary pull toward a natural posture (:data:`prehension.kinematics.model.NATURAL_ARM_DEG`)
  projected into the task's null space, so arms do not end with odd elbows;
* restarts from the natural posture and seeded random postures when a cold solve
  stalls (the rest posture has the elbow on its 0-degree limit);
* a batch mode that solves many hands in one call; the single solve is a batch of
  one, so both follow exactly the same arithmetic. The iteration itself is compiled
  with numba (:mod:`prehension.server.kernels.ik` says why).

Targets are hand-center poses (4, 4) in the actor's body frame (the exported URDF's
root). Errors a caller expects (an unreachable target) are results with a reason;
a broken contract (NaN, wrong shape) raises :class:`IKError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from prehension.kinematics.model import ARM_DOFS, NATURAL_ARM_DEG, PREFIX, ActorModel, ModelError, _side
from prehension.server.errors import ServerError
from prehension.server.kernels import ik as ik_kernel
from prehension.server.kernels.ik import ArmTables, IKParams

#: Success thresholds (the issue's targets).
POSITION_TOLERANCE = 1e-3  # metres
ORIENTATION_TOLERANCE_DEG = 1.0
#: Metres per radian when position and orientation errors share one vector: 1 degree
#: of hand rotation weighs like 3.5 mm of hand travel (about a forearm's length).
ORIENTATION_SCALE = 0.2
DAMPING = 0.01  # metres; the DLS lambda
NULL_SPACE_GAIN = 0.05  # per iteration, toward the natural posture
MAX_STEP_RAD = 0.6  # largest joint change per iteration
MAX_ITERATIONS = 60  # per try
RESTARTS = 16  # tries after the first one, while the target is not reached
RESTART_SPREAD = 0.8  # random restarts within +-80 % of each joint's half range

REASONS = ("converged", "unreachable", "iteration_limit")


class IKError(ServerError):
    """A malformed IK request: non-finite or badly shaped target or posture."""


@dataclass(frozen=True)
class IKResult:
    """Outcome of one solve. ``posture`` (n,) degrees is the whole actor's posture
    (only the side's arm DOFs changed); errors are the reached vs target hand-center
    pose: metres and degrees. ``reason`` is one of :data:`REASONS`."""

    posture: np.ndarray
    success: bool
    position_error: float
    orientation_error_deg: float
    iterations: int
    reason: str
    hand_center: np.ndarray  # (4, 4) pose reached


@lru_cache(maxsize=64)
def arm_chain(model: ActorModel, side: str) -> ArmTables:
    """One side's arm as the kernel's flat arrays (radians, metres, rest-aligned
    frames); cached per model and side. ModelError when the arm DOFs do not form a
    chain from the body frame to the hand center."""
    prefix = PREFIX[_side(side)]
    joints = [model.joint(prefix + d) for d in ARM_DOFS]
    if any(model.joint_parent[child] != parent for parent, child in zip(joints, joints[1:])):
        raise ModelError(f"the {side} arm DOFs must form a chain")
    if model.joint_parent[joints[0]] >= 0:
        raise ModelError(f"the {side} clavicle must hang off the body frame")
    hc = model.hand_center_joint(side)
    if model.joint_parent[hc] != joints[-1]:
        raise ModelError(f"the {side} hand center must hang off the wrist")
    dofs = np.array([model.dof(prefix + d) for d in ARM_DOFS], dtype=np.int64)
    limits = np.radians(model.dof_limits[dofs])
    natural = np.radians([NATURAL_ARM_DEG.get(d, 0.0) for d in ARM_DOFS])
    return ArmTables(dofs, np.ascontiguousarray(model.joint_offset[joints], dtype=np.float64),
                     np.ascontiguousarray(model.joint_axis[joints], dtype=np.float64),
                     np.ascontiguousarray(model.joint_offset[hc], dtype=np.float64),
                     np.ascontiguousarray(model.joint_rotation[hc], dtype=np.float64),
                     np.ascontiguousarray(limits[:, 0]), np.ascontiguousarray(limits[:, 1]), natural)


_ORIENTATION_TOLERANCE_RAD = math.radians(ORIENTATION_TOLERANCE_DEG)
_HALF_ORIENTATION_TOLERANCE_RAD = math.radians(0.5 * ORIENTATION_TOLERANCE_DEG)


def _validate_one(T: np.ndarray) -> np.ndarray:
    """_validate_targets for one (4, 4) float target, in plain Python arithmetic (the
    numpy checks cost ~25 µs, a third of a warm solve)."""
    if not np.isfinite(T).all():
        raise IKError("target contains non-finite values")
    (a, b, c), (d, e, f), (g, h, i) = T[0, :3].tolist(), T[1, :3].tolist(), T[2, :3].tolist()
    gram = (a * a + b * b + c * c - 1, d * d + e * e + f * f - 1, g * g + h * h + i * i - 1,
            a * d + b * e + c * f, a * g + b * h + c * i, d * g + e * h + f * i)
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if max(abs(x) for x in gram) > 1e-6 or abs(det - 1.0) > 1e-6:
        raise IKError("target rotation is not a rotation matrix")
    return T


def _validate_targets(targets: np.ndarray) -> np.ndarray:
    T = np.asarray(targets, float)
    if T.shape == (4, 4):
        return _validate_one(T)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise IKError(f"targets must be (..., 4, 4) poses, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise IKError("target contains non-finite values")
    R = T[..., :3, :3]
    # plain max-abs checks: np.allclose costs ~30 us each, a third of a warm solve
    if np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max() > 1e-6 or np.abs(np.linalg.det(R) - 1.0).max() > 1e-6:
        raise IKError("target rotation is not a rotation matrix")
    return T



class ArmIK:
    """IK for one side of one actor model. Reuse it: the chain is precomputed.

    ``orientation_weight`` 1 solves the full 6-D hand-center pose, 0 position only,
    values between trade orientation accuracy for reach.
    """

    def __init__(self, model: ActorModel, side: str, *, orientation_weight: float = 1.0,
                 max_iterations: int = MAX_ITERATIONS, restarts: int = RESTARTS, seed: int = 0):
        if not 0.0 <= orientation_weight <= 1.0:
            raise IKError("orientation_weight must be within [0, 1]")
        self.model = model
        self.side = _side(side)
        self.chain = arm_chain(model, side)
        self.orientation_weight = float(orientation_weight)
        self.max_iterations = int(max_iterations)
        # Restart postures: the natural posture, then seeded random postures. The same
        # table serves every target, so a batch gives exactly the one-by-one answers.
        c = self.chain
        mid, half = (c.lower + c.upper) / 2, (c.upper - c.lower) / 2
        rng = np.random.default_rng(seed)
        random_starts = mid + half * rng.uniform(-RESTART_SPREAD, RESTART_SPREAD, size=(max(restarts - 1, 0), 11))
        self._starts = np.ascontiguousarray(np.vstack([c.natural[None], random_starts])[:max(restarts, 0)])
        self._no_starts = np.zeros((0, 11))
        #: the kernel's parameters (server/kernels/live.py takes them too, for glove frames)
        self.params = IKParams(self.orientation_weight * ORIENTATION_SCALE, self.max_iterations, NULL_SPACE_GAIN,
                               DAMPING, MAX_STEP_RAD, 0.5 * POSITION_TOLERANCE, _HALF_ORIENTATION_TOLERANCE_RAD,
                               POSITION_TOLERANCE, _ORIENTATION_TOLERANCE_RAD)

    def solve(self, target: np.ndarray, initial: np.ndarray | None = None) -> IKResult:
        """Solve one target (4, 4) from ``initial`` (n,) degrees (default: rest)."""
        T = _validate_targets(target)
        if T.shape != (4, 4):
            raise IKError(f"solve takes one (4, 4) target, got shape {T.shape}; use solve_batch")
        return self._solve(T[None], self._initial(initial, 1))[0]

    def solve_batch(self, targets: np.ndarray, initial: np.ndarray | None = None) -> list[IKResult]:
        """Solve B targets (B, 4, 4) from ``initial`` (n,) or (B, n) degrees."""
        T = _validate_targets(targets)
        if T.ndim != 3:
            raise IKError(f"solve_batch takes (B, 4, 4) targets, got shape {T.shape}")
        return self._solve(T, self._initial(initial, T.shape[0]))

    def track(self, target: np.ndarray, current: np.ndarray) -> IKResult:
        """Follow a moving target (a glove frame) from ``current`` (n,) degrees: one
        warm-started solve and no restarts. A tracked hand must not jump to another arm
        configuration from one frame to the next, and an unreachable target (the glove
        held out of reach) then costs one solve instead of 1 + RESTARTS; the arm ends as
        close as it gets and follows on from there. IKError on a bad target or posture."""
        T = np.ascontiguousarray(target, dtype=float)
        if T.shape != (4, 4):
            raise IKError(f"track takes one (4, 4) target, got shape {T.shape}")
        _validate_one(T)
        q = np.asarray(current, float)
        if q.shape != (self.model.n_dofs,) or not math.isfinite(q.sum()):
            raise IKError(f"current posture must be {self.model.n_dofs} finite degrees")
        # (the iteration clamps to the limits from its first step: no clamping here)
        return self._solve(T[None], q[None], self._no_starts)[0]

    def reached(self, position_error: float, orientation_error_rad: float) -> bool:
        """Whether a solve with these errors (metres, radians) counts as a success: the
        one definition of ``IKResult.success``."""
        return position_error <= POSITION_TOLERANCE and (
            self.orientation_weight == 0 or math.degrees(orientation_error_rad) <= ORIENTATION_TOLERANCE_DEG)

    def _initial(self, initial, B: int) -> np.ndarray:
        n = self.model.n_dofs
        if initial is None:
            return np.zeros((B, n))
        q = np.asarray(initial, float)
        if q.shape == (n,):
            q = q[None]
        if q.shape not in ((B, n), (1, n)):
            raise IKError(f"initial posture must be ({n},) or ({B}, {n}) degrees, got shape {q.shape}")
        if not np.isfinite(q).all():
            raise IKError("initial posture contains non-finite values")
        lo, hi = self.model.dof_limits[:, 0], self.model.dof_limits[:, 1]
        return np.broadcast_to(np.minimum(np.maximum(q, lo), hi), (B, n))

    def _solve(self, T: np.ndarray, q0: np.ndarray, starts: np.ndarray | None = None) -> list[IKResult]:
        """The one kernel call: targets T (B, 4, 4) from postures q0 (B, n) degrees
        (broadcastable), restarting from ``starts`` (S, 11) radians (default: the
        restart table)."""
        c = self.chain
        theta0 = np.ascontiguousarray(np.radians(q0[:, c.dofs]))
        theta, pe, oe, its, reason, reached = ik_kernel.solve_batch(
            c, self.params, np.ascontiguousarray(T), theta0, self._starts if starts is None else starts)
        q = np.array(q0)  # q0 may be a broadcast view
        q[:, c.dofs] = np.degrees(theta)
        out = []
        for b, (p, o) in enumerate(zip(pe.tolist(), oe.tolist())):
            ok = self.reached(p, o)
            out.append(IKResult(q[b], ok, p, math.degrees(o), int(its[b]), "converged" if ok else
                                ("iteration_limit" if reason[b] == ik_kernel.ITERATION_LIMIT else "unreachable"),
                                reached[b]))
        return out


def pose_from(position, rotation=None) -> np.ndarray:
    """(4, 4) pose from a position (3,) and an optional rotation (3, 3)."""
    T = np.eye(4)
    T[:3, 3] = position
    if rotation is not None:
        T[:3, :3] = rotation
    return T
