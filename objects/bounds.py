"""Bounding volumes of objects: a mesh's tightest bounding primitive.

A mesh is contained in its bounding primitive, so a sphere farther from that primitive
than its radius cannot touch the mesh (server/sensors/proximity.py skips the exact mesh
query there), and the grasp decision and frame planner treat a mesh by it.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from prehension.objects.base import SolidObject
from prehension.objects.primitives import Box, Cylinder, Sphere

#: mesh -> (bounding primitive object, its pose in the mesh's local frame); an entry
#: lives as long as its mesh (objects are immutable but for their pose).
_SOLIDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def bounding_primitive(obj) -> tuple[str, dict, np.ndarray]:
    """The tightest of a mesh's oriented bounding box, bounding sphere and bounding
    cylinder (around the box's longest axis): (shape, params, pose (4, 4) of that volume
    in the mesh's local frame)."""
    world_box, ext = obj.oriented_bounds()
    to_box = np.linalg.inv(obj.pose) @ world_box
    ext = np.asarray(ext, float)
    vertices = np.asarray(obj.local_mesh().vertices)
    centre = to_box[:3, 3]
    r_sphere = float(np.linalg.norm(vertices - centre, axis=1).max())
    order = np.argsort(ext)
    axis = to_box[:3, order[2]]
    rel = vertices - centre
    r_cyl = float(np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1).max())
    volumes = {"box": float(np.prod(ext)), "sphere": 4 / 3 * math.pi * r_sphere**3,
               "cylinder": math.pi * r_cyl**2 * ext[order[2]]}
    best = min(volumes, key=volumes.get)
    if best == "box":
        return "box", {"extents": ext.tolist()}, to_box
    pose = np.eye(4)
    pose[:3, 3] = centre
    if best == "sphere":
        return "sphere", {"radius": r_sphere}, pose
    x = to_box[:3, order[0]]
    pose[:3, :3] = np.column_stack([x, np.cross(axis, x), axis])
    return "cylinder", {"radius": r_cyl, "height": float(ext[order[2]])}, pose


def bounding_object(obj) -> SolidObject:
    """The mesh's tightest bounding primitive as an object posed like the mesh now
    (built once per mesh; the returned object is shared: its pose follows the mesh's
    at each call)."""
    cached = _SOLIDS.get(obj)
    if cached is None:
        shape, params, local = bounding_primitive(obj)
        solid = {"box": Box, "sphere": Sphere, "cylinder": Cylinder}[shape](**params)
        cached = _SOLIDS[obj] = (solid, local)
    solid, local = cached
    solid.pose = obj.pose @ local
    return solid
