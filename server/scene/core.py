"""The :class:`Scene`: commands, per-hand timelines, multi-actor actions, snapshots
(docs/scenes.md). Pure: time passes only in :meth:`Scene.step`."""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from prehension import protocol
from prehension.protocol import commands as cs
from prehension.server.errors import REQUEST_ERRORS
from prehension.server.live.mapping import check_values
from prehension.server.grasp.decision import HandMeasures, decide
from prehension.server.grasp.frame import GraspFrame, hand_shape
from prehension.server.grasp.quality import grasp_quality
from prehension.kinematics.wire import model_message
from prehension.kinematics.model import HAND_DOFS, PREFIX, SIDES, ActorModel, build_model
from prehension.server.motion import JointTrajectory
from prehension.objects import MeshObject, SolidObject, make_object
from prehension.server.live import fingers as live
from prehension.server.live.world import Near, WorldPack
from prehension.server.scene.actors import Actor, BodyPart, SceneError, SceneEvent, base_pose, head_mesh, palm_frustum_params
from prehension.server.sensors.proximity import sphere_query
from prehension.server.sensors.closing import ClosingHand, close_hands
from prehension.server.grasp.strategies import STRATEGIES as _STRATEGIES, get_strategy, preshape

log = logging.getLogger(__name__)

#: Seconds the fingers take from the preshape to the closed posture.
CLOSE_TIME = 0.25
#: Fraction of a release spent opening the fingers (the arm retreats in the rest).
RELEASE_OPEN_FRACTION = 0.4
#: The reach first goes to a pre-grasp pose this far back from the grasp frame (along
#: the strategy's back-off direction), then approaches in a near-straight line.
APPROACH_DISTANCE = 0.03
#: Fraction of the reach time spent on that final approach.
APPROACH_FRACTION = 0.25
#: Friction coefficient of the grasp quality (as prehension.server.grasp.pipeline).
MU = 0.5
#: Friction-cone edges of the scene's grasp quality: 4 instead of the default 8 keeps
#: the 6-D hull of a two-hand wrap (40 contacts) near 0.1 s instead of 0.5 s; epsilon
#: comes out ~10 % lower (an inner approximation of the cone).
QUALITY_EDGES = 4
#: Seconds both actors hold the object during a give before the giver lets go.
GIVE_SHARE_TIME = 0.3
#: The offered hand of a handshake, in the offering actor's body frame, per metre of
#: height (right hand; the left mirrors y): in front of the navel, near the midline.
HANDSHAKE_POSITION_PER_H = (0.24, -0.03, 0.60)
#: The offered palm's normal in the body frame (right hand; the left mirrors y).
HANDSHAKE_PALM = (0.0, 1.0, 0.0)
#: Obstacles farther than this many hand lengths from a closing hand's center are left out.
REACH_PER_L = 1.2
#: ... and farther than the open hand's own extent plus this many hand lengths.
REACH_MARGIN_PER_L = 0.25


# -- jobs: the multi-step actions -------------------------------------------------------------


@dataclass
class _GraspJob:
    id: int
    actor: str
    object: str
    sides: tuple[str, ...]
    strategy: str
    decision: Any
    frames: tuple[GraspFrame, ...]
    arm_targets: dict  # side -> (11,) degrees
    pre_targets: dict | None  # side -> (11,) degrees at the pre-grasp pose, or None
    start: float
    duration: float
    profile: str
    n: int
    stage: str = "waiting"  # waiting, reaching, approaching, closing, done, failed
    closing: Any = None
    record: dict = field(default_factory=dict)
    on_done: Callable | None = None
    extra_static: Callable | None = None  # () -> (spheres, names) added to the closing
    target_override: Callable | None = None  # () -> (name, obj) the closing is done against


@dataclass
class _ReleaseJob:
    actor: str
    sides: tuple[str, ...]
    object: str | None
    end_open: float
    end: float
    stage: str = "opening"
    on_done: Callable | None = None
    reason: str = "release"


@dataclass
class _TimerJob:
    at: float
    fn: Callable
    stage: str = "waiting"


@dataclass
class _SequenceJob:
    """give / handshake: advanced by callbacks of the jobs it starts."""

    kind: str
    details: dict
    stage: str = "running"


# -- the scene -------------------------------------------------------------------------------


#: A live hand's sensor counts as touching an object within this gap (metres).
LIVE_TOUCH = 1e-3
#: Contacts a live hand needs on one object to hold it (thumb or palm against a finger).
LIVE_MIN_CONTACTS = 2
_HAND_DOF_INDEX = {name: i for i, name in enumerate(HAND_DOFS)}


@functools.lru_cache(maxsize=64)
def _sensor_fingers(model: ActorModel) -> np.ndarray:
    """(m,) str: the finger (or ``palm``) of each of ``model``'s sensors, side prefix off."""
    return np.array([n[2:].split("_", 1)[0] for n in model.sensor_names])


class Scene:
    """Actors, objects and hands, advanced by :meth:`step`.

    ``epoch_ns`` is added to the scene time to make message ``t_ns`` values (0 for
    recordings: t_ns is then simulated nanoseconds; the server passes
    ``time.time_ns()`` per message instead). ``quality`` computes the grasp quality of
    every grasp (the cost of a 6-D hull per grasp).
    """

    def __init__(self, *, epoch_ns: int = 0, close_time: float = CLOSE_TIME, quality: bool = True):
        self.time = 0.0
        self.epoch_ns = int(epoch_ns)
        self.close_time = float(close_time)
        self.quality = quality
        self.actors: dict[str, Actor] = {}
        self.objects: dict[str, SolidObject] = {}
        self.body_parts: dict[str, BodyPart] = {}
        self.held_by: dict[str, list[tuple[str, str]]] = {}  # object -> [(actor, side)], primary first
        self.events: list[SceneEvent] = []
        self.grasps: list[dict] = []  # one record per grasp, for summaries
        self._pending: list[protocol.Event] = []
        self._jobs: list[Any] = []
        self._next_id = 1
        self._changed = True
        self._models: dict[tuple[float, float | None], ActorModel] = {}
        self._pack = WorldPack()  # objects and actors as flat arrays, for the compiled cull
        self._scene_objects: dict[str, tuple] = {}  # name -> (object, pose array, holder, SceneObject)

    # -- public API -----------------------------------------------------------------------

    def apply(self, command: cs.Command) -> dict:
        """Carry out one command (a :mod:`prehension.protocol.commands` value) now.

        Returns a plain result map; raises :class:`SceneError` (``unknown_actor``,
        ``unknown_object``, ``unreachable``, ``busy``, ``bad_request``). Nothing changes
        when it raises. Commands the scene does not handle (ping, stats, gloves, ...)
        are ``bad_request``: they belong to the service.
        """
        handler = {
            cs.AddActor: self._add_actor, cs.RemoveActor: self._remove_actor,
            cs.AddObject: self._add_object, cs.RemoveObject: self._remove_object,
            cs.MoveObject: self._move_object, cs.Grasp: self._grasp, cs.Release: self._release,
            cs.Give: self._give, cs.Handshake: self._handshake, cs.Reset: self._reset,
        }.get(type(command))
        if handler is None:
            raise SceneError("bad_request", f"{command.cmd}: not a scene command")
        parts = set(self.body_parts)
        try:
            return handler(command)
        except SceneError:
            for name in set(self.body_parts) - parts:  # body parts looked up for nothing
                del self.body_parts[name]
            raise

    def step(self, dt: float) -> None:
        """Advance the scene by ``dt`` seconds (> 0): motions, transitions, held objects."""
        if not (math.isfinite(dt) and dt > 0):
            raise SceneError("bad_request", f"dt must be a finite number > 0, got {dt!r}")
        self.time += dt
        t = self.time
        for actor in self.actors.values():
            moved = False
            for hand in actor.hands.values():
                if hand.motion is not None:
                    actor.q[hand.motion_dofs] = hand.motion.at(t)
                    moved = True
            if moved:
                actor.refresh()
        self._follow()
        for job in list(self._jobs):
            self._advance(job, t)
        self._jobs = [j for j in self._jobs if j.stage not in ("done", "failed")]
        if all(isinstance(j, _SequenceJob) for j in self._jobs):  # nothing left to drive them
            self._jobs = []

    def drive_hand(self, actor: str, side: str, hand_center_world: np.ndarray,
                   flexion: dict[str, float] | np.ndarray | None = None) -> dict:
        """Drive one hand live for one frame (a glove): arm IK toward ``hand_center_world``
        (4, 4) world pose of the hand-center frame, and the hand DOFs toward ``flexion``:
        a map of hand DOF names without side prefix (``index_fl1``) to degrees, or a
        (23,) array in :data:`prehension.kinematics.model.HAND_DOFS` order, or None to keep the fingers.

        Fingers are blocked by contacts: each finger (and the thumb) moves toward its
        target only as far as none of its sensors goes into an object, another actor's
        body or another actor's sensor (bisection, 1/64 of the step). The hand's phase
        becomes ``approach`` (no finger sensor touching) or ``contact``. A hand that
        holds an object keeps holding it and carries it (its fingers stay closed).
        Raises SceneError ``busy`` while the hand is in an automatic action.
        Returns ``{"phase", "ik_success", "position_error_m", "active"}``.
        """
        a, hand = self._live_hand(actor, side)
        target = np.asarray(hand_center_world, float)
        if target.shape != (4, 4) or not math.isfinite(target.sum()):
            raise SceneError("bad_request", "hand_center_world must be a finite (4, 4) pose")
        hand_dofs = a.model.hand_dofs(side)
        goal = a.q[hand_dofs]  # a copy (fancy indexing)
        if flexion is not None:
            if isinstance(flexion, dict):
                try:
                    idx = [_HAND_DOF_INDEX[name] for name in flexion]
                    values = np.fromiter(flexion.values(), float, len(idx))
                except KeyError as exc:
                    raise SceneError("bad_request", f"unknown hand DOF {exc.args[0]!r}") from None
                except (TypeError, ValueError):
                    raise SceneError("bad_request", "flexion values must be numbers (degrees)") from None
                if not math.isfinite(values.sum()):
                    raise SceneError("bad_request", "flexion values must be finite")
                goal[idx] = values
            else:
                values = np.asarray(flexion, float)
                if values.shape != (len(HAND_DOFS),) or not np.isfinite(values).all():
                    raise SceneError("bad_request", f"flexion must be {len(HAND_DOFS)} finite degrees")
                goal = values.copy()
        q_goal = None
        if hand.phase != "holding":  # a holding live hand keeps its fingers closed
            q_goal = a.q.copy()
            q_goal[hand_dofs] = goal
            q_goal = a.model.clamp(a.model.apply_couplings(q_goal))
        pe, oe, _ = self._live_frame(a, side, hand, a.base_inverse @ target, q_goal)
        return {"phase": hand.phase, "ik_success": a.ik[side].reached(pe, oe), "position_error_m": float(pe),
                "active": [a.model.sensor_names[i] for i in (hand.active if hand.active is not None else [])]}

    def drive_glove(self, actor: str, side: str, values: np.ndarray, mapping) -> float:
        """One glove frame: :meth:`drive_hand` toward what ``mapping``
        (a prehension.server.live.mapping.GloveMapping) makes of the glove's 16 ``values``, the
        mapping compiled into the same call as the hand's frame
        (``live_kernel.glove_step``: the same posture as
        ``drive_hand(actor, side, *mapping.drive(values, base)[:2])``, tested).
        Returns the glove's openness (0 fist … 1 flat) for the live hold/release.
        SceneError as drive_hand; GloveMappingError for bad values."""
        a, hand = self._live_hand(actor, side)
        values = check_values(values)
        glove = (values, mapping.kernel_tables(a.model, side), hand.phase != "holding")
        return self._live_frame(a, side, hand, glove=glove)[2]

    def _live_hand(self, actor: str, side: str):
        a = self._actor(actor)
        if side not in SIDES:
            raise SceneError("bad_request", f"side must be left or right, got {side!r}")
        hand = a.hands[side]
        if hand.busy():
            raise SceneError("busy", f"{actor}'s {side} hand is {hand.phase}")
        return a, hand

    def _live_frame(self, a: Actor, side: str, hand, target_body: np.ndarray | None = None,
                    q_goal: np.ndarray | None = None, glove: tuple | None = None) -> tuple[float, float, float]:
        """The live hand's frame toward ``target_body`` (4, 4, body frame) and the
        posture goal ``q_goal`` (None: a holding hand keeps its fingers), or toward what
        ``glove`` = (values, GloveMapping.kernel_tables, fingers) asks; returns the IK's
        position (m) and orientation (rad) errors and the glove's openness (NaN without)."""
        # One compiled call (server/kernels/live.py live_step, glove_step): arm IK
        # (ArmIK.track), the actor's state, what is near the hand, the finger search, touching.
        self._pack.sync(self)
        masks = self._pack.use_masks(self, a, (side,), "")
        L = a.model.hand_length
        openness = math.nan
        if glove is None:
            (pe, oe, _, _), touching, fallback = live.live_step(
                a, side, target_body, q_goal, self._pack, masks, REACH_PER_L * L, REACH_MARGIN_PER_L * L)
        else:
            (pe, oe, _, _), touching, fallback, q_goal, openness = live.glove_step(
                a, side, *glove, self._pack, masks, REACH_PER_L * L, REACH_MARGIN_PER_L * L)
        if fallback is not None:  # a mesh or composite near the hand: the numpy finger search
            near = Near(self._pack, *fallback)
            obstacles = near.obstacles()[0]
            live.blocked_fingers(a, side, q_goal, obstacles, near.spheres)
            touching = live.touching(a, side, obstacles, near.spheres)
        if q_goal is not None:
            hand.active = touching
            hand.phase = "contact" if touching.size else "approach"
        self._follow(a.name)
        self._changed = True
        return pe, oe, openness

    def live_hold(self, actor: str, side: str, release: bool = False) -> str | None:  # noqa: C901
        """A live (glove-driven) hand takes hold of what its sensors grasp, or lets go.

        In ``contact``, when the hand's active sensors touch one object with the thumb
        (or the palm) opposed by at least one finger (two contacts at least), the
        hand holds it: the object then follows the hand (``grasped`` event, source
        ``live``). When ``release`` (the glove opened past the service's threshold) a
        holding live hand lets go (``released``). Returns the object's name on a change.
        """
        a = self._actor(actor)
        hand = a.hands[side]
        if release:
            if hand.phase != "holding" or not hand.live:
                return None
            name = hand.object
            holders = self.held_by.get(name, [])
            if (a.name, side) in holders:
                holders.remove((a.name, side))
            hand.phase, hand.object, hand.relative, hand.live = "approach", None, None, False
            self._event("released", {"actor": a.name, "object": name, "hands": [side], "source": "live"})
            self._changed = True
            return name
        if hand.phase != "contact" or hand.active is None or not len(hand.active):
            return None
        idx = np.asarray(hand.active, int)
        centres, radii = a.spheres[idx, :3], a.spheres[idx, 3]
        # only objects whose bounding sphere reaches one of the active sensors (every frame
        # of a hand in contact asks: no Python loop over the scene's objects)
        self._pack.sync(self)
        pack = self._pack
        d = np.linalg.norm(pack.obj_bounds[:, None, :3] - centres[None], axis=-1) - radii[None]
        for row in np.flatnonzero((d <= pack.obj_bounds[:, 3:4] + LIVE_TOUCH).any(axis=1)).tolist():
            name, obj = pack.object_names[row], pack.objects[row]
            if name not in self.objects:
                continue
            if any(h[0] == a.name and h[1] == side for h in self.held_by.get(name, [])):
                continue
            near = sphere_query(obj, centres, radii, LIVE_TOUCH)[0] - radii <= LIVE_TOUCH
            if near.sum() < LIVE_MIN_CONTACTS:
                continue
            touched = set(_sensor_fingers(a.model)[idx[near]].tolist())
            if not (touched & {"thumb", "palm"}) or not (touched - {"thumb", "palm"}):
                continue
            hand.phase, hand.object = "holding", name
            hand.relative = np.linalg.inv(a.hand_center(side)) @ obj.pose
            hand.live = True
            self.held_by.setdefault(name, []).append((a.name, side))
            self._event("grasped", {"actor": a.name, "object": name, "hands": [side], "source": "live",
                                    "contacts": int(near.sum())})
            self._changed = True
            return name
        return None

    def idle(self) -> bool:
        """True when no action is running (every hand idle, holding or live)."""
        running = [j for j in self._jobs if not isinstance(j, _SequenceJob)]
        return not running and not any(h.busy() for a in self.actors.values() for h in a.hands.values())

    def actor_names(self) -> list[str]:
        return list(self.actors)

    def object_names(self) -> list[str]:
        """Scene objects, then body parts in use, in insertion order."""
        return list(self.objects) + list(self.body_parts)

    def get_object(self, name: str) -> SolidObject:
        if name in self.objects:
            return self.objects[name]
        if name in self.body_parts:
            return self.body_parts[name].obj
        raise SceneError("unknown_object", f"unknown object {name!r}")

    def t_ns(self) -> int:
        return self.epoch_ns + int(round(self.time * 1e9))

    def model_message(self, actor: str) -> protocol.Model:
        a = self._actor(actor)
        return model_message(actor, a.model, a.base)

    def posture_message(self, actor: str, t_ns: int | None = None,
                        source: protocol.SourceFrame | None = None) -> protocol.Posture:
        """The actor's posture now; each call takes the actor's next ``seq``. ``source``:
        the glove frame that drove it, if any."""
        a = self._actor(actor)
        a.seq += 1
        return protocol.Posture(actor, a.seq, self.t_ns() if t_ns is None else t_ns, a.q, a.frames.positions,
                                a.spheres, a.active_flags(), {s: h.state() for s, h in a.hands.items()}, source)

    def posture_frames(self, actor: str, t_ns: int, source: protocol.SourceFrame | None = None) -> list[bytes]:
        """``protocol.encode(self.posture_message(actor, t_ns, source))`` in one pass
        (protocol.encode_posture: same checks, same bytes, a third of the cost); takes
        the actor's next ``seq`` likewise. The service publishes every posture this way."""
        a = self._actor(actor)
        a.seq += 1
        return protocol.encode_posture(actor, a.seq, t_ns, a.q, a.frames.positions, a.spheres, a.active_flags(),
                                       {s: h.state() for s, h in a.hands.items()}, source)

    def posture_key(self, actor: str) -> tuple:
        """Changes whenever what :meth:`posture_message` would say changes (apart from
        seq and time): the posture version and each hand's state and contacts."""
        a = self._actor(actor)
        return (a.version,) + tuple((h.phase, h.object, h.strategy, None if h.active is None else np.asarray(h.active).tobytes())
                                    for h in a.hands.values())

    def posture_messages(self, t_ns: int | None = None) -> list[protocol.Posture]:
        return [self.posture_message(name, t_ns) for name in self.actors]

    def scene_message(self, t_ns: int | None = None) -> protocol.Scene:
        """The scene now. Each object's SceneObject is kept and reused while the object,
        its pose and its primary holder stay the same (the server sends this at every
        tick in which a held object moved; most objects did not)."""
        objects, cache = [], {}
        for name in self.object_names():
            obj = self.get_object(name)
            holders = self.held_by.get(name, [])
            holder = holders[0][0] if holders else None
            kept = self._scene_objects.get(name)
            if kept is not None and kept[0] is obj and kept[1] is obj._pose and kept[2] == holder:
                record = kept[3]
            else:
                params = kept[3].params if kept is not None and kept[0] is obj else _wire_params(obj.to_params())
                record = protocol.SceneObject(name, obj.shape, params, obj._pose, holder)
            cache[name] = (obj, obj._pose, holder, record)
            objects.append(record)
        self._scene_objects = cache
        return protocol.Scene(self.t_ns() if t_ns is None else t_ns, tuple(self.actors), tuple(objects))

    def take_changed(self) -> bool:
        """True once after something in the scene message changed (objects, holders)."""
        changed, self._changed = self._changed, False
        return changed

    def drain_events(self) -> list[protocol.Event]:
        """Events since the last call, as protocol messages (t_ns from the scene time)."""
        out, self._pending = self._pending, []
        return out

    def holders(self, obj: str) -> list[tuple[str, str]]:
        """(actor, side) of the hands holding ``obj``, primary (the one it follows) first."""
        return list(self.held_by.get(obj, []))

    def max_penetration(self) -> tuple[float, str | None]:
        """Deepest contact sensor (hand-center sensors excluded) inside any object or another
        actor's body volume now: (metres, ``"actor/sensor in thing"``); (0, None) if none."""
        deepest, where = 0.0, None
        names = self.object_names()
        for a in self.actors.values():
            idx = np.flatnonzero(a.contact_mask)
            spheres = a.spheres[idx]
            things = [(n, self.get_object(n)) for n in names if not self._owned_by(n, a.name)]
            for other in self.actors.values():
                if other is not a:
                    depth, k, v = other.deepest_in_body(spheres)
                    if depth > deepest:
                        deepest = depth
                        where = f"{a.name}/{a.model.sensor_names[idx[k]]} in {other.name}.{other.model.volumes[v].name}"
            for name, obj in things:
                # only sensors inside the thing's bounding ball can be inside the thing
                near = np.linalg.norm(spheres[:, :3] - obj.center, axis=1) - spheres[:, 3] < obj.bounding_radius
                if not near.any():
                    continue
                d = obj.query(spheres[near, :3]).distance - spheres[near, 3]
                k = int(np.argmin(d))
                if -d[k] > deepest:
                    deepest, where = float(-d[k]), f"{a.name}/{a.model.sensor_names[idx[near][k]]} in {name}"
        return deepest, where

    # -- commands ----------------------------------------------------------------------------

    def _add_actor(self, c: cs.AddActor) -> dict:
        self._check_new_name(c.name)
        key = (c.height, c.hand_length)
        if key not in self._models:
            try:
                self._models[key] = build_model(c.height, c.hand_length)
            except REQUEST_ERRORS as exc:
                raise SceneError("bad_request", f"add_actor: {exc}") from None
        self.actors[c.name] = Actor(c.name, self._models[key], base_pose(c.position, c.yaw_deg))
        self._changed = True
        return {"actor": c.name, "dofs": self._models[key].n_dofs}

    def _remove_actor(self, c: cs.RemoveActor) -> dict:
        self._actor(c.name)
        for job in self._jobs:  # actions involving the actor stop where they are
            if self._job_involves(job, c.name):
                job.stage = "failed"
        for obj, holders in list(self.held_by.items()):
            self.held_by[obj] = [h for h in holders if h[0] != c.name]
        for part, bp in list(self.body_parts.items()):
            if bp.owner == c.name:
                self._drop_target(part, "owner removed")
        del self.actors[c.name]
        self._cleanup()
        self._changed = True
        return {"actor": c.name}

    def _add_object(self, c: cs.AddObject) -> dict:
        self._check_new_name(c.name)
        try:
            obj = make_object(c.shape, _plain(c.params), np.array(c.pose, float))
        except REQUEST_ERRORS as exc:
            raise SceneError("bad_request", f"add_object: {exc}") from None
        self.objects[c.name] = obj
        self._changed = True
        return {"object": c.name, "shape": c.shape}

    def _remove_object(self, c: cs.RemoveObject) -> dict:
        if c.name not in self.objects:
            if c.name in self.actors or c.name.split(".", 1)[0] in self.actors:
                raise SceneError("bad_request", f"remove_object: {c.name!r} is an actor's body")
            raise SceneError("unknown_object", f"unknown object {c.name!r}")
        self._drop_target(c.name, "object removed")
        del self.objects[c.name]
        self.held_by.pop(c.name, None)
        self._changed = True
        return {"object": c.name}

    def _move_object(self, c: cs.MoveObject) -> dict:
        if c.name not in self.objects:
            raise SceneError("unknown_object", f"unknown object {c.name!r}")
        if self.held_by.get(c.name):
            raise SceneError("busy", f"{c.name!r} is held by {self.held_by[c.name][0][0]}: it moves with the hand")
        if any(getattr(j, "object", None) == c.name and j.stage in ("waiting", "reaching", "approaching", "closing")
               for j in self._jobs):
            raise SceneError("busy", f"a hand is reaching for {c.name!r}")
        self.objects[c.name].pose = np.array(c.pose, float)
        self._changed = True
        return {"object": c.name}

    def _grasp(self, c: cs.Grasp) -> dict:
        job = self._plan_grasp(c.actor, c.object, c.hands, c.strategy, c.duration, c.profile, c.n, self.time)
        self._start_grasp(job)
        return self._grasp_reply(job)

    def _release(self, c: cs.Release) -> dict:
        a = self._actor(c.actor)
        if c.object is not None:
            self._resolve_target(c.object, a)
        sides = self._holding_sides(a, c.object, c.hands)
        job = self._start_release(a, sides, c.duration, c.profile, c.n)
        return {"actor": a.name, "hands": list(job.sides), "objects": sorted({a.hands[s].object or "" for s in sides} - {""})}

    def _give(self, c: cs.Give) -> dict:
        giver = self._actor(c.from_actor)
        self._actor(c.to_actor)
        name = self._resolve_target(c.object, self._actor(c.to_actor))
        giver_sides = tuple(s for s, h in giver.hands.items() if h.phase == "holding" and h.object == name)
        if not giver_sides:
            raise SceneError("bad_request", f"give: {c.from_actor} does not hold {name!r}")
        job = self._plan_grasp(c.to_actor, name, c.hands, c.strategy, c.duration, c.profile, c.n, self.time)
        seq = _SequenceJob("give", {"from": c.from_actor, "to": c.to_actor, "object": name})

        def received(grasp_job: _GraspJob) -> None:
            if giver.name not in self.actors:
                seq.stage = "failed"
                return
            sides = tuple(s for s in giver_sides if giver.hands[s].phase == "holding" and giver.hands[s].object == name)

            def released(_job) -> None:
                seq.stage = "done"
                self._event("given", {"from": c.from_actor, "to": c.to_actor, "object": name,
                                      "grasp": grasp_job.id})

            if not sides:
                released(None)
                return
            rel = self._start_release(giver, sides, max(0.5 * c.duration, 0.2), c.profile, c.n)
            rel.on_done = released

        def shared(grasp_job: _GraspJob) -> None:  # both hold it for a moment, then the giver lets go
            self._jobs.append(_TimerJob(self.time + GIVE_SHARE_TIME, lambda: received(grasp_job)))

        job.on_done = shared
        self._start_grasp(job)
        self._jobs.append(seq)
        return {**self._grasp_reply(job), "from": c.from_actor, "to": c.to_actor}

    def _handshake(self, c: cs.Handshake) -> dict:
        offer_name, grasp_name = c.actors
        offerer, grasper = self._actor(offer_name), self._actor(grasp_name)
        side = c.side
        for who in (offerer, grasper):
            if who.hands[side].busy() or who.hands[side].phase == "holding":
                raise SceneError("busy", f"{who.name}'s {side} hand is {who.hands[side].phase}")
        # the offered hand: forward, palm facing the midline, thumb up, wrap preshape
        H = offerer.model.height
        x, y, z = HANDSHAKE_POSITION_PER_H
        sign = 1.0 if side == "right" else -1.0
        local = np.eye(4)
        local[:3, 3] = (x * H, sign * y * H, z * H)
        palm_normal = np.array(HANDSHAKE_PALM) * np.array([1.0, sign, 1.0])  # Z: out of the palm
        fingers = np.array([1.0, 0.0, 0.0])
        local[:3, :3] = np.column_stack([fingers, np.cross(palm_normal, fingers), palm_normal])
        ik = offerer.ik[side].solve(local, offerer.q)
        if not ik.success:
            raise SceneError("unreachable", f"handshake: {offer_name} cannot put the {side} hand forward "
                                            f"({ik.reason}, {ik.position_error * 1000:.0f} mm off)")
        wrap = get_strategy("wrap")
        q_offer = preshape(offerer.model, side, wrap, ik.posture)
        arm, hand_dofs = offerer.model.arm_dofs(side), offerer.model.hand_dofs(side)
        dofs = np.concatenate([arm, hand_dofs])
        # plan the grasper's reach against the offered hand where it will be
        q_saved = offerer.q.copy()
        offerer.q = q_offer.copy()
        offerer.refresh()
        try:
            part = f"{offer_name}.{PREFIX[side]}hand"
            job = self._plan_grasp(grasp_name, part, side, "auto", c.duration, c.profile, c.n,
                                   self.time + c.duration)
        finally:
            offerer.q = q_saved
            offerer.refresh()
        hand = offerer.hands[side]
        hand.home = offerer.q[arm].copy()
        hand.phase, hand.object, hand.strategy = "offering", part, "wrap"
        hand.motion = JointTrajectory(offerer.q[dofs], q_offer[dofs], self.time, c.duration, c.profile, c.n)
        hand.motion_dofs = dofs
        grasper.hands[side].reserved = True
        seq = _SequenceJob("handshake", {"actors": [offer_name, grasp_name], "side": side})
        gid = self._new_id()

        def grasped(_job: _GraspJob) -> None:  # the offerer closes around the grasper's hand
            if offerer.name not in self.actors or grasper.name not in self.actors:
                seq.stage = "failed"
                return
            target = f"{grasp_name}.{PREFIX[side]}palm"
            close = _GraspJob(gid, offer_name, target, (side,), "wrap", None, (), {}, None, self.time, c.duration,
                              c.profile, c.n, stage="approaching")
            close.on_done = lambda _j: setattr(seq, "stage", "done")
            try:
                self._resolve_target(target, offerer)
            except SceneError:
                seq.stage = "failed"
                return
            offerer.hands[side].grasp_id = gid
            offerer.hands[side].object = target
            self._jobs.append(close)
            self._event("grasp_started", {"actor": offer_name, "object": target, "hands": [side],
                                          "strategy": "wrap", "grasp": gid})

        job.on_done = grasped
        self._start_grasp(job, reserve_only=True)
        self._jobs.append(seq)
        return {"actors": [offer_name, grasp_name], "side": side, "grasp": job.id,
                "decision": job.decision.to_dict() if job.decision else None}

    def _reset(self, _c: cs.Reset) -> dict:
        self.actors.clear()
        self.objects.clear()
        self.body_parts.clear()
        self.held_by.clear()
        self._jobs.clear()
        self._changed = True
        return {}

    # -- grasp planning ----------------------------------------------------------------------

    def _plan_grasp(self, actor: str, target: str, hands: str, strategy: str, duration: float,
                    profile: str, n: int, start: float) -> _GraspJob:
        a = self._actor(actor)
        name = self._resolve_target(target, a)
        obj = self.get_object(name)
        sides = None if hands == "auto" else (("right", "left") if hands == "both" else (hands,))
        holders = self.held_by.get(name, [])
        part = self._free_part(obj, name, holders, sides)
        try:
            decision = decide(obj, HandMeasures.from_model(a.model), part)
        except REQUEST_ERRORS as exc:
            raise SceneError("bad_request", f"grasp: {exc}") from None
        if strategy != "auto":
            decision = replace(decision, strategy=strategy, reason=f"{decision.reason}; strategy {strategy} asked for")
        if sides is None and decision.hands == 2:
            sides = ("right", "left")
        for s in sides or ("right", "left"):
            h = a.hands[s]
            if sides is not None and (h.busy() or h.phase == "holding"):
                raise SceneError("busy", f"{actor}'s {s} hand is {h.phase}"
                                 + (f" ({h.object})" if h.object else ""))
        if sides is None:
            free = [s for s in SIDES if not a.hands[s].busy() and a.hands[s].phase != "holding"]
            if not free:
                raise SceneError("busy", f"both of {actor}'s hands are busy")
            frames = a.search.plan(obj, decision, a.q, None if len(free) == 2 else (free[0],))
        else:
            frames = a.search.plan(obj, decision, a.q, sides)
        frames = tuple(frames)
        if not frames or not all(f.reachable for f in frames):
            err = min((f.ik.position_error for f in frames if f.ik is not None), default=float("nan"))
            raise SceneError("unreachable", f"{actor} cannot reach {name!r}"
                             + (f" (closest {err * 1000:.0f} mm off)" if math.isfinite(err) else " (no grasp frame)"))
        self._check_clear(a, frames, decision.strategy, holders)
        targets = {f.side: f.ik.posture[a.model.arm_dofs(f.side)].copy() for f in frames}
        pre = self._pre_targets(a, frames, decision.strategy)
        job = _GraspJob(self._new_id(), actor, name, tuple(f.side for f in frames), decision.strategy, decision,
                        frames, targets, pre, start, duration, profile, n)
        job.record = {"part": decision.part}
        return job

    def _pre_targets(self, a: Actor, frames, strategy: str) -> dict | None:
        """Arm postures at the pre-grasp poses (None if any is out of reach: reach directly)."""
        out = {}
        for f in frames:
            back = hand_shape(a.model, f.side, strategy).back
            pose = f.pose.copy()
            pose[:3, 3] += f.pose[:3, :3] @ back * APPROACH_DISTANCE
            r = a.ik[f.side].solve(np.linalg.inv(a.base) @ pose, f.ik.posture)
            if not r.success:
                return None
            out[f.side] = r.posture[a.model.arm_dofs(f.side)].copy()
        return out

    def _free_part(self, obj, name: str, holders, sides) -> Any:
        """The part to grasp: a frustum held at one part is grasped at the other; two
        hands on a frustum take the thick part; a composite the first part not held."""
        held_parts = {self.actors[h[0]].hands[h[1]].part for h in holders if h[0] in self.actors}
        if obj.shape == "frustum":
            if held_parts & {"thin", "thick"}:
                return "thick" if "thin" in held_parts else "thin"
            return "thick" if sides == ("right", "left") else None
        if obj.shape == "composite":
            for i in range(len(obj.parts)):
                if i not in held_parts:
                    return i
        return None

    def _check_clear(self, a: Actor, frames, strategy: str, holders) -> None:
        """Refuse frames whose open hand would land on a hand already holding the object."""
        for f in frames:
            shape = hand_shape(a.model, f.side, strategy)
            pts = f.pose[:3, :3] @ shape.centres.T + f.pose[:3, 3:4]
            for actor, side in holders:
                other = self.actors[actor]
                idx = other.model.side_sensors(side)
                sp = other.spheres[idx]
                d = np.linalg.norm(pts.T[:, None, :] - sp[None, :, :3], axis=-1)
                if np.any(d < shape.radii[:, None] + sp[None, :, 3]):
                    raise SceneError("unreachable", f"{a.name}'s {f.side} hand would land on {actor}'s {side} hand "
                                     "(no free place on the object)")

    def _start_grasp(self, job: _GraspJob, reserve_only: bool = False) -> None:
        a = self.actors[job.actor]
        for side in job.sides:
            h = a.hands[side]
            h.phase, h.object, h.strategy, h.grasp_id = ("idle" if reserve_only else "reaching"), job.object, \
                job.strategy, job.id
            if reserve_only:
                h.object = None
            h.reserved = True
        if not reserve_only:
            self._begin_reach(job)
        self._jobs.append(job)
        self._event("grasp_started", {"actor": job.actor, "object": job.object, "hands": list(job.sides),
                                      "strategy": job.strategy, "grasp": job.id,
                                      "reason": job.decision.reason if job.decision else None})

    def _begin_reach(self, job: _GraspJob) -> None:
        a = self.actors[job.actor]
        st = get_strategy(job.strategy)
        first = job.duration * (1.0 - APPROACH_FRACTION) if job.pre_targets else job.duration
        for side in job.sides:
            h = a.hands[side]
            arm, hand_dofs = a.model.arm_dofs(side), a.model.hand_dofs(side)
            q1 = a.q.copy()
            q1[arm] = job.pre_targets[side] if job.pre_targets else job.arm_targets[side]
            q1 = preshape(a.model, side, st, q1)
            dofs = np.concatenate([arm, hand_dofs])
            h.home = a.q[arm].copy()
            h.pre = job.pre_targets[side].copy() if job.pre_targets else None
            h.phase, h.object, h.reserved = "reaching", job.object, False
            h.motion = JointTrajectory(a.q[dofs], q1[dofs], self.time, first, job.profile, job.n)
            h.motion_dofs = dofs
        job.stage = "reaching" if job.pre_targets else "approaching"

    def _begin_approach(self, job: _GraspJob, a: Actor) -> None:
        for side in job.sides:
            h = a.hands[side]
            arm = a.model.arm_dofs(side)
            h.motion = JointTrajectory(a.q[arm], job.arm_targets[side], self.time,
                                       job.duration * APPROACH_FRACTION, job.profile, job.n)
            h.motion_dofs = arm
        job.stage = "approaching"

    def _grasp_reply(self, job: _GraspJob) -> dict:
        return {"grasp": job.id, "actor": job.actor, "object": job.object, "hands": list(job.sides),
                "decision": job.decision.to_dict() if job.decision else None,
                "frames": [{"side": f.side, "pose": f.pose.tolist()} for f in job.frames]}

    # -- job stepping -----------------------------------------------------------------------

    def _advance(self, job, t: float) -> None:
        if isinstance(job, _GraspJob):
            self._advance_grasp(job, t)
        elif isinstance(job, _ReleaseJob):
            self._advance_release(job, t)
        elif isinstance(job, _TimerJob) and t + 1e-9 >= job.at:
            job.stage = "done"
            job.fn()

    def _advance_grasp(self, job: _GraspJob, t: float) -> None:
        a = self.actors.get(job.actor)
        if a is None:
            job.stage = "failed"
            return
        if job.stage == "waiting":
            if t + 1e-9 >= job.start:
                self._begin_reach(job)
            return
        hands = [a.hands[s] for s in job.sides]
        if any(h.motion is not None and not h.motion.done(t) for h in hands):
            return
        if job.stage == "reaching":
            self._begin_approach(job, a)
        elif job.stage == "approaching":
            for h in hands:
                h.motion = None
            self._close(job, a)
        elif job.stage == "closing":
            for h in hands:
                h.motion = None
            self._hold(job, a)

    def _close(self, job: _GraspJob, a: Actor) -> None:
        """Run the multi-sensor closing against the world as it is now; start the finger motion."""
        name = job.object
        try:
            target = self.get_object(name)
        except SceneError:
            self._fail(job, a, f"{name!r} is gone")
            return
        st = get_strategy(job.strategy)
        specs = []
        for side in job.sides:
            q = preshape(a.model, side, st, a.q) if job.decision is not None else a.q.copy()
            specs.append(ClosingHand(a.model, side, st, q, a.base, label=f"{a.name}/{side}"))
        obstacles, obstacle_names, spheres, sphere_names = self._world_near(a, job.sides, name)
        result = close_hands(specs, [target, *obstacles], [name, *obstacle_names], spheres, sphere_names)
        job.closing = result
        for side, hres in zip(job.sides, result.hands):
            h = a.hands[side]
            dofs = a.model.hand_dofs(side)
            h.phase = "closing"
            h.motion = JointTrajectory(a.q[dofs], hres.posture[dofs], self.time, self.close_time, "poly", 1)
            h.motion_dofs = dofs
            h.active = np.array([a.model.sensor(c.sensor) for c in hres.contacts], int)
        job.stage = "closing"

    def _hold(self, job: _GraspJob, a: Actor) -> None:
        name = job.object
        try:
            obj = self.get_object(name)
        except SceneError:
            self._fail(job, a, f"{name!r} is gone")
            return
        contacts = [c for h in job.closing.hands for c in h.contacts if c.target == f"object:{name}"]
        quality_soft = None
        if contacts and self.quality:
            pts = np.array([c.point for c in contacts])
            nrm = np.array([c.normal for c in contacts])
            quality_soft = grasp_quality(pts, nrm, obj.center, float(obj.bounding_radius), mu=MU,
                                         edges=QUALITY_EDGES, model="soft")
        holders = self.held_by.setdefault(name, [])
        for side, hres in zip(job.sides, job.closing.hands):
            h = a.hands[side]
            h.phase = "holding"
            h.part = job.record.get("part")
            h.relative = np.linalg.inv(a.hand_center(side)) @ obj.pose
            if (a.name, side) not in holders:
                holders.append((a.name, side))
        self._changed = True
        holds = bool(quality_soft.force_closure) if quality_soft else None
        record = {
            "grasp": job.id, "time": round(self.time, 9), "actor": a.name, "object": name, "hands": list(job.sides),
            "strategy": job.strategy, "decision": job.decision.to_dict() if job.decision else None,
            "contacts": [{"hand": h.label, **c.to_dict()} for h in job.closing.hands for c in h.contacts],
            "object_contacts": len(contacts), "complete": job.closing.complete,
            "quality": quality_soft.to_dict() if quality_soft else None, "quality_edges": QUALITY_EDGES,
            "holds": holds,
            "max_penetration_m": max(0.0, max((h.max_penetration for h in job.closing.hands), default=0.0)),
        }
        self.grasps.append(record)
        self._event("grasped", {"actor": a.name, "object": name, "hands": list(job.sides), "grasp": job.id,
                                "strategy": job.strategy, "contacts": len(contacts), "holds": holds,
                                "epsilon": quality_soft.epsilon if quality_soft else None})
        job.stage = "done"
        if job.on_done:
            job.on_done(job)

    def _fail(self, job, a: Actor, reason: str) -> None:
        job.stage = "failed"
        self._event("error", {"actor": a.name, "object": getattr(job, "object", None), "message": reason})
        sides = [s for s in job.sides if a.hands[s].phase in ("reaching", "closing")]
        for s in sides:
            a.hands[s].phase = "holding"  # so that _start_release takes it
        if sides:
            self._start_release(a, tuple(sides), 0.5, "poly", 1)

    def _advance_release(self, job: _ReleaseJob, t: float) -> None:
        a = self.actors.get(job.actor)
        if a is None:
            job.stage = "failed"
            return
        hands = [a.hands[s] for s in job.sides]
        if any(h.motion is not None and not h.motion.done(t) for h in hands):
            return
        if job.stage == "opening":  # back out along the approach first, if there was one
            span = max(job.end - t, 2e-3)
            for side, h in zip(job.sides, hands):
                arm = a.model.arm_dofs(side)
                if h.pre is not None:
                    h.motion = JointTrajectory(a.q[arm], h.pre, t, span * APPROACH_FRACTION, "poly", 1)
                    h.motion_dofs = arm
            job.stage = "backing"
            if any(h.motion is not None for h in hands):
                return
        if job.stage == "backing":
            span = max(job.end - t, 1e-3)
            for side, h in zip(job.sides, hands):
                arm, hand_dofs = a.model.arm_dofs(side), a.model.hand_dofs(side)
                home = h.home if h.home is not None else a.q[arm]
                dofs = np.concatenate([arm, hand_dofs])
                h.motion = JointTrajectory(a.q[dofs], np.concatenate([home, np.zeros(len(hand_dofs))]), t, span,
                                           "poly", 1)
                h.motion_dofs = dofs
            job.stage = "retreating"
            return
        for h in hands:
            h.motion = None
            h.phase, h.object, h.strategy, h.relative, h.part, h.active, h.grasp_id, h.pre = \
                "idle", None, None, None, None, None, None, None
        job.stage = "done"
        self._event("released", {"actor": a.name, "object": job.object, "hands": list(job.sides),
                                 "reason": job.reason})
        self._cleanup()
        if job.on_done:
            job.on_done(job)

    def _start_release(self, a: Actor, sides: tuple[str, ...], duration: float, profile: str, n: int,
                       reason: str = "release") -> _ReleaseJob:
        objects = {a.hands[s].object for s in sides}
        for s in sides:
            h = a.hands[s]
            if h.object in self.held_by:
                self.held_by[h.object] = [x for x in self.held_by[h.object] if x != (a.name, s)]
            self._reprime(h.object)
            h.phase = "releasing"
            h.reserved = False
            dofs = a.model.hand_dofs(s)
            # open to the strategy's preshape, the hand that was clear of the object
            opened = preshape(a.model, s, get_strategy(h.strategy), a.q)[dofs] if h.strategy in _STRATEGIES \
                else np.zeros(len(dofs))
            h.motion = JointTrajectory(a.q[dofs], opened, self.time, RELEASE_OPEN_FRACTION * duration, profile, n)
            h.motion_dofs = dofs
        self._changed = True
        obj = next(iter(objects)) if len(objects) == 1 else None
        job = _ReleaseJob(a.name, sides, obj, self.time + RELEASE_OPEN_FRACTION * duration, self.time + duration,
                          reason=reason)
        self._jobs.append(job)
        return job

    def _reprime(self, name: str | None) -> None:
        """After a holder lets go, the next holder's relative pose is re-taken from where the
        object is now, so it does not jump."""
        holders = self.held_by.get(name or "", [])
        if holders and name is not None:
            actor, side = holders[0]
            a = self.actors[actor]
            a.hands[side].relative = np.linalg.inv(a.hand_center(side)) @ self.get_object(name).pose

    def _holding_sides(self, a: Actor, obj: str | None, hands: str) -> tuple[str, ...]:
        wanted = SIDES if hands in ("auto", "both") else (hands,)
        sides = tuple(s for s in wanted if a.hands[s].phase in ("holding", "contact", "approach")
                      and (obj is None or a.hands[s].object == obj))
        if hands in ("left", "right") and not sides:
            raise SceneError("bad_request", f"release: {a.name}'s {hands} hand holds "
                             + (f"not {obj!r}" if obj else "nothing"))
        if not sides:
            busy = [s for s in wanted if a.hands[s].busy()]
            if busy:
                raise SceneError("busy", f"{a.name}'s {busy[0]} hand is {a.hands[busy[0]].phase}")
            raise SceneError("bad_request", f"release: {a.name} holds " + (f"not {obj!r}" if obj else "nothing"))
        return sides

    # -- world and targets -----------------------------------------------------------------------

    def _near(self, a: Actor, sides, target: str) -> Near:
        """What ``a``'s closing or live hands ``sides`` could touch: every other object,
        other actors' body volumes and sensors, and ``a``'s own other hand, kept when
        within reach of one of the hand centers (REACH_PER_L hand lengths, or less for a
        hand whose open extent is smaller; the closing itself then tests every sensor
        against what is kept). One compiled pass over the scene's packed arrays
        (server/live/world.py), whose cost follows what is near, not the scene's size."""
        self._pack.sync(self)
        L = a.model.hand_length
        return self._pack.near(self, a, sides, target, REACH_PER_L * L, REACH_MARGIN_PER_L * L)

    def _world_near(self, a: Actor, sides, target: str):
        """:meth:`_near` as objects and names: (obstacles, names, spheres (k, 4), sphere names)."""
        near = self._near(a, sides, target)
        obstacles, names = near.obstacles()
        return obstacles, names, near.spheres, near.sphere_names()

    def _resolve_target(self, name: str, grasper: Actor) -> str:
        """The object name a command refers to (an object, ``actor.part`` or ``actor``)."""
        if name in self.objects or name in self.body_parts:
            return name
        owner, _, part = name.partition(".")
        if owner not in self.actors:
            raise SceneError("unknown_object", f"unknown object {name!r}")
        if owner == grasper.name:
            raise SceneError("bad_request", f"{grasper.name} cannot grasp its own body ({name!r})")
        other = self.actors[owner]
        names = [v.name for v in other.model.volumes]
        palms = {PREFIX[s] + "hand" for s in SIDES}
        if not part:  # the body part nearest the grasper's hands
            hc = np.mean([grasper.hand_center(s)[:3, 3] for s in SIDES], axis=0)
            d = [float(o.query(hc[None]).distance[0]) for _, o in other.volumes()]
            part = names[int(np.argmin(d))]
            name = f"{owner}.{part}"
            if name in self.body_parts:
                return name
        if part not in names and part not in palms:
            raise SceneError("unknown_object", f"{owner} has no body part {part!r} "
                                               f"(parts: {', '.join(names + sorted(palms))})")
        if part in palms:
            vi = names.index(part[:2] + "palm")
            params, local = palm_frustum_params(other.model, "right" if part.startswith("r_") else "left")
            obj = make_object("frustum", params)
        else:
            vi = names.index(part)
            v = other.model.volumes[vi]
            local = np.eye(4)
            if part == "head":
                obj = MeshObject(head_mesh(v.params["radius"]))
            else:
                obj = make_object(v.shape, v.params)
        bp = BodyPart(owner, vi, local, obj)
        obj.pose = other.volume_pose[vi] @ local
        self.body_parts[name] = bp
        self._changed = True
        return name

    def _follow(self, moved: str | None = None) -> None:
        """Body parts follow their owners; held objects follow their primary holder.
        ``moved``: only that actor moved since the last call (a glove frame), so only
        what it holds or owns needs looking at."""
        for bp in self.body_parts.values():
            owner = self.actors.get(bp.owner)
            if owner is not None and bp.version != owner.version:
                bp.obj.pose = owner.volume_pose[bp.volume] @ bp.local
                bp.version = owner.version
                self._changed = True
        if moved is not None:  # a glove frame: only what this actor's own hands hold
            a = self.actors.get(moved)
            held = [] if a is None else [(h.object, (moved, side)) for side, h in a.hands.items()
                                         if h.object is not None and h.relative is not None]
        else:
            held = [(name, holders[0]) for name, holders in self.held_by.items() if holders]
        for name, primary in held:
            holders = self.held_by.get(name)
            if name in self.body_parts or not holders or holders[0] != primary:
                continue  # a body part follows its owner; an object follows its primary holder only
            actor, side = primary
            a = self.actors.get(actor)
            h = a.hands[side] if a else None
            if h is None or h.relative is None:
                continue
            pose = a.hand_center(side) @ h.relative
            obj = self.objects[name]
            if not (pose == obj._pose).all():  # np.array_equal's checks, without its overhead
                obj.pose = pose
                self._changed = True

    def _drop_target(self, name: str, reason: str) -> None:
        """Hands holding or reaching for ``name`` let go (it is being removed)."""
        for job in self._jobs:
            if getattr(job, "object", None) == name and isinstance(job, _GraspJob) and job.stage != "done":
                job.stage = "failed"
        for a in self.actors.values():
            sides = tuple(s for s, h in a.hands.items() if h.object == name and h.phase != "releasing")
            if sides:
                for s in sides:
                    a.hands[s].phase = "holding"
                self.held_by.pop(name, None)
                self._start_release(a, sides, 0.5, "poly", 1, reason=reason)
        self.held_by.pop(name, None)

    def _cleanup(self) -> None:
        """Forget body parts no hand refers to any more."""
        used = {h.object for a in self.actors.values() for h in a.hands.values()}
        used |= {j.object for j in self._jobs if isinstance(j, _GraspJob) and j.stage not in ("done", "failed")}
        for name in list(self.body_parts):
            if name not in used:
                del self.body_parts[name]
                self.held_by.pop(name, None)
                self._changed = True

    # -- live hands ------------------------------------------------------------------------------

    # -- restore (server/snapshot.py) ------------------------------------------------------------

    def restore_hold(self, actor: str, side: str, obj: str, relative: np.ndarray, *, strategy: str | None = None,
                     live: bool = False, part: Any = None, home: np.ndarray | None = None,
                     pre: np.ndarray | None = None, active: list[int] | None = None) -> None:
        """Put an idle hand back to ``holding`` the scene object ``obj`` (a snapshot restore).

        ``relative`` (4, 4): the object's pose in the hand-center frame; ``home``/``pre``
        (11,) arm degrees the release retreats through; ``active`` sensor indices in
        contact; ``live`` a glove-held object (the glove opening releases it). The hand
        is appended to ``held_by`` (restore holders primary first) and the object moves
        to where its primary holder holds it. Raises SceneError for an unknown actor,
        side or object, a hand not idle, or a ``relative`` that is not a finite (4, 4).
        """
        a = self._actor(actor)
        if side not in SIDES:
            raise SceneError("bad_request", f"side must be left or right, got {side!r}")
        if obj not in self.objects:
            raise SceneError("unknown_object", f"unknown object {obj!r}")
        hand = a.hands[side]
        if hand.phase != "idle" or hand.busy():
            raise SceneError("busy", f"{actor}'s {side} hand is {hand.phase}")
        rel = np.asarray(relative, float)
        if rel.shape != (4, 4) or not np.isfinite(rel).all():
            raise SceneError("bad_request", "relative must be a finite (4, 4) pose")
        hand.phase, hand.object, hand.strategy, hand.relative = "holding", obj, strategy, rel.copy()
        hand.live, hand.part = bool(live), part
        hand.home = None if home is None else np.asarray(home, float).copy()
        hand.pre = None if pre is None else np.asarray(pre, float).copy()
        hand.active = np.asarray(active, int) if active else None
        self.held_by.setdefault(obj, []).append((a.name, side))
        self._follow()
        self._changed = True

    # -- helpers -----------------------------------------------------------------------------

    def _owned_by(self, name: str, actor: str) -> bool:
        bp = self.body_parts.get(name)
        return bp is not None and bp.owner == actor

    def _actor(self, name: str) -> Actor:
        try:
            return self.actors[name]
        except KeyError:
            raise SceneError("unknown_actor", f"unknown actor {name!r}") from None

    def _check_new_name(self, name: str) -> None:
        if name in self.actors or name in self.objects:
            raise SceneError("bad_request", f"name {name!r} is already used by an actor or object")

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id - 1

    def _job_involves(self, job, actor: str) -> bool:
        if isinstance(job, (_GraspJob, _ReleaseJob)):
            return job.actor == actor or (getattr(job, "object", None) or "").split(".", 1)[0] == actor
        return actor in str(getattr(job, "details", ""))

    def _event(self, kind: str, details: dict) -> None:
        details = {k: _plain_value(v) for k, v in details.items() if v is not None}
        self.events.append(SceneEvent(self.time, kind, details))
        self._pending.append(protocol.Event(kind, self.t_ns(), details))


def _plain_value(value: Any) -> Any:
    """Event detail values as plain Python (str subclasses, tuples, numpy scalars)."""
    if isinstance(value, str):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_plain_value(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _plain(value: Any) -> Any:
    """Read-only maps and tuples of command values -> dicts and lists for the objects module."""
    if isinstance(value, (dict,)) or hasattr(value, "items"):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _wire_params(params: dict) -> dict:
    """Object params as plain msgpack-ready values (arrays -> lists of floats)."""
    def conv(v):
        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, dict) or hasattr(v, "items"):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, np.generic):
            return v.item()
        return v
    return conv(params)
