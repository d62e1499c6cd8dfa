"""What a hand could touch, packed for the compiled cull (server/kernels/live.py).

A closing or glove-driven hand tests its sensors against every object of the scene,
every other actor's body volumes and sensors, and its own actor's other hand. Gathering
those from Python objects costs O(scene) per call (~0.1 ms for one actor, ~8 ms for 32
before this module); a glove frame needs it 120 times a second per hand. So the scene
keeps them in flat arrays, refreshed lazily: a row is rewritten only when its object's
pose or its actor's posture version changed since the last call, the arrays are rebuilt
only when objects or actors come or go. One compiled call then keeps what is within
reach (``live_kernel.gather_near``).

Rows: objects in ``Scene.object_names()`` order (scene objects, then body parts);
actors in ``Scene.actors`` order, each with its model's body volumes and sensors
(padded with unused rows when models differ in size).
"""

from __future__ import annotations

import operator
from functools import lru_cache
from typing import Any

import numpy as np

from prehension.server.kernels import live as live_kernel
from prehension.server.kernels.live import WorldArrays
from prehension.server.sensors.proximity import sdf_spec

#: Kind code of an object the compiled kernels cannot query (a mesh, a composite).
OTHER = -1


def _spec(obj) -> tuple[int, np.ndarray]:
    spec = sdf_spec(obj)
    return (OTHER, np.zeros(4)) if spec is None else (spec[0], spec[1])


class WorldPack:
    """Flat arrays of a scene's objects and actors; call :meth:`sync` before use."""

    def __init__(self) -> None:
        self.object_names: list[str] = []
        self.objects: list[Any] = []
        self._object_refs: list[Any] = []
        self.obj_kinds = np.zeros(0, np.int64)
        self.obj_params = np.zeros((0, 4))
        self.obj_poses = np.zeros((0, 4, 4))
        self.obj_bounds = np.zeros((0, 4))
        self.actors: tuple[Any, ...] = ()
        self.row: dict[int, int] = {}  # id(actor) -> row
        self._versions: list[int] = []
        self.act_bounds = np.zeros((0, 4))
        self.vol_kinds = np.zeros((0, 0), np.int64)
        self.vol_params = np.zeros((0, 0, 4))
        self.vol_poses = np.zeros((0, 0, 4, 4))
        self.vol_bounds = np.zeros((0, 0, 4))
        self.vol_valid = np.zeros((0, 0), bool)
        self.spheres = np.zeros((0, 0, 4))
        self.sph_contact = np.zeros((0, 0), bool)  # a contact sensor (not the hand center), not padding
        self._plain_masks: dict[tuple, tuple] = {}  # (row, sides) -> use masks with no target, no body parts

    def sync(self, scene) -> None:
        """Bring the arrays up to date with ``scene`` (cost: O(rows) identity checks,
        plus the rows that changed)."""
        # every glove frame asks: the comparisons run in C (list and tuple equality, map),
        # the Python loops only over rows known to have changed
        names = scene.object_names()
        if names != self.object_names:
            self._rebuild_objects(scene, names)
        else:
            poses = [obj._pose for obj in self.objects]
            if not all(map(operator.is_, poses, self._object_refs)):
                for i, obj in enumerate(self.objects):
                    if poses[i] is not self._object_refs[i]:
                        self._object_row(i, obj)
        actors = tuple(scene.actors.values())
        if actors != self.actors:  # Actor has no __eq__: identity, compared in C
            self._rebuild_actors(actors)
        else:
            versions = [a.version for a in actors]
            if versions != self._versions:
                for i, a in enumerate(actors):
                    if versions[i] != self._versions[i]:
                        self._actor_row(i, a)

    # -- objects ------------------------------------------------------------------------

    def _rebuild_objects(self, scene, names: list[str]) -> None:
        self._plain_masks = {}
        self.object_names = list(names)
        self.objects = [scene.get_object(n) for n in names]
        k = len(names)
        self._object_refs = [None] * k
        self.obj_kinds = np.zeros(k, np.int64)
        self.obj_params = np.zeros((k, 4))
        self.obj_poses = np.zeros((k, 4, 4))
        self.obj_bounds = np.zeros((k, 4))
        for i, obj in enumerate(self.objects):
            self.obj_kinds[i], self.obj_params[i] = _spec(obj)
            self._object_row(i, obj)

    def _object_row(self, i: int, obj) -> None:
        self._object_refs[i] = obj._pose
        self.obj_poses[i] = obj._pose
        self.obj_bounds[i, :3] = obj.center
        self.obj_bounds[i, 3] = obj.bounding_radius

    # -- actors -------------------------------------------------------------------------

    def _rebuild_actors(self, actors: tuple) -> None:
        self._plain_masks = {}
        self.actors = actors
        self.row = {id(a): i for i, a in enumerate(actors)}
        n = len(actors)
        V = max((len(a.model.volumes) for a in actors), default=0)
        m = max((len(a.model.sensor_names) for a in actors), default=0)
        self._versions = [-1] * n
        self.act_bounds = np.zeros((n, 4))
        self.vol_kinds = np.zeros((n, V), np.int64)
        self.vol_params = np.zeros((n, V, 4))
        self.vol_poses = np.zeros((n, V, 4, 4))
        self.vol_bounds = np.zeros((n, V, 4))
        self.vol_valid = np.zeros((n, V), bool)
        self.spheres = np.zeros((n, m, 4))
        self.sph_contact = np.zeros((n, m), bool)
        for i, a in enumerate(actors):
            for v, obj in enumerate(a._volume_objects):
                self.vol_kinds[i, v], self.vol_params[i, v] = _spec(obj)
            self.vol_valid[i, :len(a.model.volumes)] = True
            self.sph_contact[i, :len(a.model.sensor_names)] = a.contact_mask
            self._actor_row(i, a)

    def _actor_row(self, i: int, a) -> None:
        self._versions[i] = a.version
        V, m = len(a.model.volumes), len(a.model.sensor_names)
        self.act_bounds[i] = a.bound()
        self.vol_poses[i, :V] = a.volume_pose
        self.vol_bounds[i, :V] = a.volume_spheres()
        self.spheres[i, :m] = a.spheres

    def use_masks(self, scene, a, sides, target: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(obj_use (K,), vol_use (A, V), sph_use (A, m)): what ``a``'s hands ``sides``
        test against: every object but ``target`` and ``a``'s own body parts, the other
        actors' volumes (but the one ``target`` is, when it is a body part) and contact
        sensors, and ``a``'s other hand's contact sensors. Call :meth:`sync` first."""
        row = self.row[id(a)]
        plain = not target and not scene.body_parts  # a live hand's question: cached per actor and sides
        if plain:
            key = (row, tuple(sides))
            cached = self._plain_masks.get(key)
            if cached is not None:
                return cached
        obj_use = np.ones(len(self.objects), bool)
        if target or scene.body_parts:
            for i, n in enumerate(self.object_names):
                bp = scene.body_parts.get(n)
                if n == target or (bp is not None and bp.owner == a.name):
                    obj_use[i] = False
        vol_use = self.vol_valid.copy()
        vol_use[row] = False
        part = scene.body_parts.get(target)
        if part is not None:
            owner = next((i for i, b in enumerate(self.actors) if b.name == part.owner), None)
            if owner is not None:
                vol_use[owner, part.volume] = False
        sph_use = self.sph_contact.copy()
        sph_use[row] = _other_hands(a.model, tuple(sides), sph_use.shape[1])
        if plain:
            for m in (obj_use, vol_use, sph_use):
                m.flags.writeable = False
            self._plain_masks[key] = (obj_use, vol_use, sph_use)
        return obj_use, vol_use, sph_use

    def world_arrays(self, obj_use, vol_use, sph_use) -> WorldArrays:
        """The pack with this call's use masks (see :meth:`use_masks`), as the live
        kernels take it (their entry points: as ``tuple(...)``, ``live_kernel.plain``)."""
        return WorldArrays(self.obj_kinds, self.obj_params, self.obj_poses, self.obj_bounds, obj_use, self.act_bounds,
                           vol_use, self.vol_kinds, self.vol_params, self.vol_poses, self.vol_bounds, self.spheres,
                           sph_use)

    def near(self, scene, a, sides, target: str, reach_cap: float, margin: float) -> Near:
        """What ``a``'s hands ``sides`` could touch (see live_kernel.gather_near and
        :meth:`use_masks`). Call :meth:`sync` first."""
        from prehension.server.live.fingers import side_sensor_index  # fingers imports the scene: a cycle

        model = a.model
        hc = np.array([a.frames.positions[model.hand_center_joint(s)] for s in sides])
        own_idx = [side_sensor_index(model, s) for s in sides]
        own = a.spheres[own_idx[0]] if len(own_idx) == 1 else a.spheres[np.concatenate(own_idx)]
        out = live_kernel.gather_near(hc, np.ascontiguousarray(own), reach_cap, margin,
                                      tuple(self.world_arrays(*self.use_masks(scene, a, sides, target))))
        return Near(self, *out)


@lru_cache(maxsize=64)
def _other_hands(model, sides: tuple[str, ...], width: int) -> np.ndarray:
    """(width,) bool, read-only: the contact sensors of ``model``'s hands not in ``sides``."""
    from prehension.kinematics.model import SIDES
    from prehension.server.live.fingers import side_sensor_index
    from prehension.server.scene.actors import EXCLUDED_SENSOR

    mask = np.zeros(width, bool)
    contact = np.array([not n.endswith(EXCLUDED_SENSOR) for n in model.sensor_names])
    for s in SIDES:
        if s not in sides:
            idx = side_sensor_index(model, s)
            mask[idx[contact[idx]]] = True
    mask.flags.writeable = False
    return mask


class Near:
    """What one call of :meth:`WorldPack.near` kept: compact arrays for the compiled
    kernels, and the way back to objects and names for everything else."""

    def __init__(self, pack: WorldPack, kinds, params, poses, o_src, spheres, s_src):
        self.pack = pack
        self.kinds, self.params, self.poses = kinds, params, poses
        self.o_src, self.spheres, self.s_src = o_src, spheres, s_src

    def obstacles(self) -> tuple[list[Any], list[str]]:
        """The kept obstacles as posed objects, and their names."""
        objects, names = [], []
        for a, i in self.o_src.tolist():
            if a < 0:
                objects.append(self.pack.objects[i])
                names.append(self.pack.object_names[i])
            else:
                (name, obj), = self.pack.actors[a].volumes(None, [i])
                objects.append(obj)
                names.append(name)
        return objects, names

    def sphere_names(self) -> list[str]:
        return [f"{self.pack.actors[a].name}/{self.pack.actors[a].model.sensor_names[s]}"
                for a, s in self.s_src.tolist()]
