"""glTF export of the scene at one frame: objects, and each actor's bones and sensors.

Geometry (world frame, metres, Z up as everywhere in the project; glTF viewers are
Y-up, so the scene's root node carries the rotation (x, y, z) -> (x, z, -y) and the
picture stands upright):

* ``<object>``: the object's mesh from ``prehension.objects.make_object(...).mesh()``,
  blue, orange while an actor holds it;
* ``<actor>.bones``: a thin cylinder (4 mm radius) from every joint to its parent;
* ``<actor>.sensors`` / ``<actor>.sensors_active``: an icosphere per sensor (its
  radius), grey, red when touching.
"""

from __future__ import annotations

import logging

import numpy as np

from prehension.clients.timeline import Snapshot, object_mesh

log = logging.getLogger(__name__)

__all__ = ["scene_of_snapshot", "BONE_RADIUS"]

BONE_RADIUS = 0.004  # metres
_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
_COLORS = {"object": (70, 120, 200, 255), "held": (240, 140, 30, 255), "bone": (40, 40, 40, 255),
           "sensor": (160, 160, 160, 255), "active": (220, 30, 30, 255)}


def scene_of_snapshot(snapshot: Snapshot, *, y_up: bool = True):
    """A trimesh.Scene of ``snapshot`` (see the module docstring)."""
    import trimesh

    scene = trimesh.Scene()
    root = _Y_UP if y_up else np.eye(4)
    if snapshot.scene is not None:
        for obj in snapshot.scene.objects:
            mesh = object_mesh(obj)
            if mesh is None:
                continue
            _paint(mesh, "held" if obj.held_by else "object")
            scene.add_geometry(mesh, node_name=obj.name, geom_name=obj.name, transform=root)
    for state in snapshot.actors:
        p = state.posture
        if p is None:
            continue
        joints = np.asarray(p.joints, float)
        bones = []
        for j, parent in enumerate(state.model.joint_parents):
            if parent < 0:
                continue
            a, b = joints[parent], joints[j]
            if np.linalg.norm(b - a) < 1e-6:
                continue
            bones.append(trimesh.creation.cylinder(BONE_RADIUS, segment=[a, b], sections=8))
        if bones:
            mesh = trimesh.util.concatenate(bones)
            _paint(mesh, "bone")
            scene.add_geometry(mesh, node_name=f"{state.name}.bones", geom_name=f"{state.name}.bones", transform=root)
        spheres = np.asarray(p.sensors, float)
        active = np.asarray(p.active, bool)
        for flag, suffix, color in ((False, "sensors", "sensor"), (True, "sensors_active", "active")):
            chosen = spheres[active == flag]
            if not len(chosen):
                continue
            balls = []
            for x, y, z, r in chosen:
                ball = trimesh.creation.icosphere(subdivisions=1, radius=max(float(r), 1e-4))
                ball.apply_translation((x, y, z))
                balls.append(ball)
            mesh = trimesh.util.concatenate(balls)
            _paint(mesh, color)
            name = f"{state.name}.{suffix}"
            scene.add_geometry(mesh, node_name=name, geom_name=name, transform=root)
    return scene


def _paint(mesh, kind: str) -> None:
    mesh.visual.face_colors = np.tile(_COLORS[kind], (len(mesh.faces), 1))
