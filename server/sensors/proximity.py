"""Point and sphere queries against any object, with the one dispatch the server uses.

The analytic primitives are queried compiled (prehension.server.kernels.primitives,
equal to ``obj.query`` within 1e-12 m); meshes and composites answer with their own
``query``. :func:`sdf_spec` decides which, and every caller asks through
:func:`surface_query`, :func:`sphere_query`, :func:`offer_to_spheres` or
:func:`spheres_collide`.

A mesh is contained in its tightest bounding primitive (prehension.objects.bounds), so
a sphere whose centre is farther from that primitive than its radius (plus a margin)
cannot touch the mesh: the primitive's answer (a lower bound of the true distance) is
enough there, and only the few spheres near the object pay for the exact mesh query.
"""

from __future__ import annotations

import numpy as np

from prehension.objects.bounds import bounding_object
from prehension.objects.primitives import Box, Cylinder, Frustum, Sphere
from prehension.server.kernels import primitives as primitive_kernel

#: The shapes with a compiled signed distance (their ``sdf_spec()``); Cube is a Box.
_ANALYTIC = (Box, Sphere, Cylinder, Frustum)


def sdf_spec(obj) -> tuple[int, np.ndarray, np.ndarray] | None:
    """``obj.sdf_spec()`` (kind, params (4,), pose (4, 4)) for an analytic primitive,
    None for any other object (meshes, composites: they keep their own query)."""
    return obj.sdf_spec() if isinstance(obj, _ANALYTIC) else None


def surface_query(obj, points: np.ndarray):
    """(distance (n,), closest (n, 3), normal (n, 3)) of ``obj.query(points)`` for
    points (n, 3) world, compiled for the analytic primitives (equal within 1e-12 m).
    Malformed points raise the object's own error."""
    spec = sdf_spec(obj)
    if spec is not None:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim == 2 and pts.shape[1] == 3 and np.isfinite(pts.sum()):  # a NaN or Inf makes the sum non-finite
            return primitive_kernel.query(*spec, pts)
    q = obj.query(points)
    return q.distance, q.closest, q.normal


def sphere_query(obj, centres: np.ndarray, radii: np.ndarray, margin: float = 1e-3):
    """(distance, closest, normal) for sphere centres (n, 3) of radii (n,) broadcastable.

    Exact wherever ``distance - radius <= margin`` can hold; elsewhere (meshes only) the
    distance is a lower bound (still more than radius + margin away)."""
    if obj.shape != "mesh":
        return surface_query(obj, centres)
    distance, closest, normal = surface_query(bounding_object(obj), centres)
    near = np.flatnonzero(distance - np.broadcast_to(radii, distance.shape) <= margin)
    if near.size:
        q = obj.query(centres[near])
        distance[near], closest[near], normal[near] = q.distance, q.closest, q.normal
    return distance, closest, normal


def offer_to_spheres(obj, centres: np.ndarray, radius: np.ndarray, code: int, gaps: np.ndarray, best: np.ndarray,
                     points: np.ndarray, normals: np.ndarray, margin: float) -> None:
    """Offer ``obj`` to sphere sensors: centres (k, m, 3) world, radius (m,) metres.
    Where distance − radius < gaps (k, m), store that gap, ``code`` in best (k, m) int64
    and the closest point and outward normal in points / normals (k, m, 3), in place
    (the closing's step). Compiled in one pass for the analytic primitives;
    :func:`sphere_query` (exact within ``margin``) otherwise."""
    spec = sdf_spec(obj)
    if spec is not None:
        primitive_kernel.offer_primitive(*spec, centres, radius, code, gaps, best, points, normals)
        return
    shape = gaps.shape
    dist, closest, normal = sphere_query(obj, centres.reshape(-1, 3), np.broadcast_to(radius, shape).reshape(-1),
                                         margin)
    primitive_kernel.offer(gaps, best, points, normals, dist.reshape(shape) - radius, np.full(shape, code, np.int64),
                           closest.reshape(centres.shape), normal.reshape(centres.shape))


def spheres_collide(obj, origin: np.ndarray, local: np.ndarray, back: np.ndarray, ts: np.ndarray,
                    radii: np.ndarray) -> np.ndarray:
    """(k, s) bool: does any sphere of candidate c, at offset ``ts[c, j]`` (k, s) metres
    along ``back[c]`` (k, 3), have its centre nearer ``obj`` than its radius (or inside)?
    Sphere centres are ``origin[c] + local[c, i] + ts[c, j] * back[c]``: origin (k, 3),
    local (k, m, 3) world, float64 contiguous; radii (m,). Compiled for the analytic
    primitives (stops at the first colliding sphere), :func:`sphere_query` otherwise."""
    spec = sdf_spec(obj)
    if spec is not None:
        return primitive_kernel.spheres_collide(*spec, origin, local, back, np.ascontiguousarray(ts, dtype=np.float64),
                                                radii)
    pts = origin[:, None, None, :] + local[:, None, :, :] + ts[:, :, None, None] * back[:, None, None, :]
    d = sphere_query(obj, pts.reshape(-1, 3), np.broadcast_to(radii, pts.shape[:-1]).reshape(-1))[0]
    return np.any(d.reshape(ts.shape + (-1,)) < radii, axis=-1)
