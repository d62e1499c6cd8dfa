"""Sphere-against-object queries that skip the expensive part where it cannot matter.

A mesh is contained in its tightest bounding primitive, so a sphere whose centre is
farther from that primitive than its radius (plus a margin) cannot touch the mesh: the
primitive's answer (a lower bound of the true distance) is enough there, and only the
few spheres near the object pay for the exact mesh query. Other shapes are exact and
cheap already and are queried directly (compiled: prehension.server.kernels.primitives).
"""

from __future__ import annotations

import numpy as np

from prehension.server.grasp.decision import bounding_primitive
from prehension.objects import make_object
from prehension.server.kernels.primitives import primitive_spec
from prehension.server.kernels.primitives import query as primitive_query

_BOUNDS: dict[int, tuple] = {}


def bounding_object(obj):
    """The mesh's tightest bounding primitive as an object posed like it (cached)."""
    cached = _BOUNDS.get(id(obj))
    if cached is None or cached[0] is not obj:
        shape, params, local = bounding_primitive(obj)
        cached = (obj, make_object(shape, params), local)
        _BOUNDS[id(obj)] = cached
        if len(_BOUNDS) > 64:
            _BOUNDS.pop(next(iter(_BOUNDS)))
    _, solid, local = cached
    solid.pose = obj.pose @ local
    return solid


def _query(obj, centres: np.ndarray):
    """(distance, closest, normal) of ``obj.query``, compiled for the analytic
    primitives (prehension.server.kernels.primitives: equal within 1e-12 m)."""
    spec = primitive_spec(obj)
    if spec is None:
        q = obj.query(centres)
        return q.distance, q.closest, q.normal
    pts = np.ascontiguousarray(centres, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        q = obj.query(centres)  # raises the object's own error
        return q.distance, q.closest, q.normal
    return primitive_query(*spec, pts)


def sphere_query(obj, centres: np.ndarray, radii: np.ndarray, margin: float = 1e-3):
    """(distance, closest, normal) for sphere centres (n, 3) of radii (n,) broadcastable.

    Exact wherever ``distance - radius <= margin`` can hold; elsewhere the distance is a
    lower bound (still more than radius + margin away)."""
    if obj.shape != "mesh":
        return _query(obj, centres)
    distance, closest, normal = _query(bounding_object(obj), centres)
    near = np.flatnonzero(distance - np.broadcast_to(radii, distance.shape) <= margin)
    if near.size:
        q = obj.query(centres[near])
        distance[near], closest[near], normal[near] = q.distance, q.closest, q.normal
    return distance, closest, normal
