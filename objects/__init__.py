"""Graspable objects: box/cube, sphere, cylinder, frustum, triangle mesh and composites.

Every object has a world pose and answers, for a batch of sphere centres at once, signed
distance, closest surface point and outward normal (:meth:`SolidObject.query`); it gives a
mesh for viewers and its faces' visibility from a viewpoint. Build objects from the wire
form (shape + params + pose, docs/objects.md) with :func:`make_object`.
"""

from __future__ import annotations

from typing import Any, Mapping

from prehension.objects.base import ObjectError, SolidObject, SurfaceQuery, check_pose
from prehension.objects.composite import Composite
from prehension.objects.mesh import MeshObject, TriangleProximity
from prehension.objects.primitives import Box, Cube, Cylinder, Frustum, Sphere

SHAPES: dict[str, type[SolidObject]] = {
    "cube": Cube,
    "box": Box,
    "sphere": Sphere,
    "cylinder": Cylinder,
    "frustum": Frustum,
    "mesh": MeshObject,
    "composite": Composite,
}


def make_object(shape: str, params: Mapping[str, Any], pose: Any = None, *, _depth: int = 0) -> SolidObject:
    """Build an object from its wire description.

    shape  : one of SHAPES ("cube", "box", "sphere", "cylinder", "frustum", "mesh",
             "composite").
    params : per docs/objects.md: cube {size}, box {extents: [x, y, z]}, sphere {radius},
             cylinder {radius, height}, frustum {bottom_radius, top_radius, height},
             mesh {path} or {vertices, faces}, composite {parts: [{shape, params, pose}]};
             lengths in metres.
    pose   : 4×4 local→world rigid transform (list of rows or array); identity if None.
    Raises ObjectError for an unknown shape, missing/unknown/wrong-typed
    params, non-positive or non-finite sizes, a bad pose, or a missing/broken/empty mesh.
    """
    if not isinstance(shape, str):
        raise ObjectError(f"shape must be a string, got {type(shape).__name__}")
    cls = SHAPES.get(shape)
    if cls is None:
        raise ObjectError(f"unknown shape {shape!r} (expected one of: {', '.join(SHAPES)})")
    pose = check_pose(pose)
    if cls is Composite:
        return Composite.from_params(params, pose, make=make_object, depth=_depth)
    return cls.from_params(params, pose)


__all__ = [
    "SHAPES", "make_object", "ObjectError", "SolidObject", "SurfaceQuery", "Box", "Cube", "Sphere",
    "Cylinder", "Frustum", "MeshObject", "TriangleProximity", "Composite",
]
