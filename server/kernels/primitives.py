"""Compiled signed distance of the analytic primitives for many points (closing loop).

Mirrors ``prehension.objects.primitives`` operation for operation (box/cube, sphere,
cylinder, frustum: same branches, same tie-breaking, same ZERO_LENGTH fallbacks), so
distances, closest points and normals equal ``obj.query`` up to the rounding of the
world↔local transform (numpy does that with BLAS matrix products, here it is three
explicit dot products): agreement within 1e-12 m, tested on random points. Why
compiled: the closing evaluates ~100–300 points per call, 15–30 calls per grasp, and
the numpy version pays ~40 array operations of dispatch per call.

Shapes come as the primitives' ``sdf_spec()`` (kind, params, pose): ``params`` (4,)
float holds box: half extents x, y, z; sphere: radius; cylinder: radius, half height;
frustum: bottom radius, top radius, height. Reference: ``obj.query``
(prehension.objects.primitives), tolerance 1e-12 m (tests/server/kernels/test_primitives.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from prehension.objects.base import ZERO_LENGTH
from prehension.objects.primitives import SDF_BOX as BOX
from prehension.objects.primitives import SDF_CYLINDER as CYLINDER
from prehension.objects.primitives import SDF_SPHERE as SPHERE
from prehension.server.kernels._blocks import to_local


@njit(cache=True)
def _local(kind, prm, x, y, z, out):
    """Local-frame query of one point: out[0] distance, out[1:4] closest, out[4:7] normal."""
    if kind == BOX:
        hx, hy, hz = prm[0], prm[1], prm[2]
        q = (x, y, z)
        h = (hx, hy, hz)
        ex, ey, ez = abs(x) - hx, abs(y) - hy, abs(z) - hz
        cx, cy, cz = min(max(x, -hx), hx), min(max(y, -hy), hy), min(max(z, -hz), hz)
        dx, dy, dz = x - cx, y - cy, z - cz
        d_out = np.sqrt(dx * dx + dy * dy + dz * dz)
        if d_out > ZERO_LENGTH:
            out[0] = d_out
            out[1], out[2], out[3] = cx, cy, cz
            out[4], out[5], out[6] = dx / d_out, dy / d_out, dz / d_out
            return
        axis = 0
        best = ex
        if ey > best:
            axis, best = 1, ey
        if ez > best:
            axis, best = 2, ez
        s = 1.0 if q[axis] >= 0.0 else -1.0
        out[0] = best
        out[1], out[2], out[3] = x, y, z
        out[1 + axis] = s * h[axis]
        out[4], out[5], out[6] = 0.0, 0.0, 0.0
        out[4 + axis] = s
        return
    if kind == SPHERE:
        R = prm[0]
        r = np.sqrt(x * x + y * y + z * z)
        if r > ZERO_LENGTH:
            nx, ny, nz = x / r, y / r, z / r
        else:
            nx, ny, nz = 0.0, 0.0, 1.0
        out[0] = r - R
        out[1], out[2], out[3] = nx * R, ny * R, nz * R
        out[4], out[5], out[6] = nx, ny, nz
        return
    r = np.hypot(x, y)
    if r <= ZERO_LENGTH:
        ux, uy = 1.0, 0.0
    else:
        ux, uy = x / r, y / r
    if kind == CYLINDER:
        R, hz = prm[0], prm[1]
        sz = 1.0 if z >= 0.0 else -1.0
        az = abs(z)
        dr, dz = r - R, az - hz
        c0, c1 = min(r, R), min(az, hz)
        f0, f1 = r - c0, az - c1
        d_out = np.sqrt(f0 * f0 + f1 * f1)
        if d_out > ZERO_LENGTH:
            d, c20, c21, n20, n21 = d_out, c0, c1, f0 / d_out, f1 / d_out
        elif dr > dz:
            d, c20, c21, n20, n21 = max(dr, dz), R, az, 1.0, 0.0
        else:
            d, c20, c21, n20, n21 = max(dr, dz), r, hz, 0.0, 1.0
        c21 *= sz
        n21 *= sz
    else:  # FRUSTUM: closest of the bottom cap, side and top cap segments in (r, z)
        r0, r1, height = prm[0], prm[1], prm[2]
        hz = 0.5 * height
        side0, side1 = height, r0 - r1
        ls = np.sqrt(side0 * side0 + side1 * side1)
        d = np.inf
        c20 = c21 = f0 = f1 = 0.0
        k = 0
        for i in range(3):
            if i == 0:
                a0, a1, b0, b1 = 0.0, -hz, r0, -hz
            elif i == 1:
                a0, a1, b0, b1 = r0, -hz, r1, hz
            else:
                a0, a1, b0, b1 = r1, hz, 0.0, hz
            ab0, ab1 = b0 - a0, b1 - a1
            len2 = ab0 * ab0 + ab1 * ab1
            t = ((r - a0) * ab0 + (z - a1) * ab1) / (len2 if len2 > 0.0 else 1.0)
            t = min(max(t, 0.0), 1.0)
            p0, p1 = a0 + t * ab0, a1 + t * ab1
            e0, e1 = r - p0, z - p1
            dist = np.sqrt(e0 * e0 + e1 * e1)
            if dist < d:
                d, c20, c21, f0, f1, k = dist, p0, p1, e0, e1, i
        tz = min(max((z + 0.5 * height) / height, 0.0), 1.0)
        inside = abs(z) <= hz and r <= r0 + (r1 - r0) * tz
        sign = -1.0 if inside else 1.0
        if d > ZERO_LENGTH:
            n20, n21 = sign * f0 / d, sign * f1 / d
        elif k == 0:
            n20, n21 = 0.0, -1.0
        elif k == 1:
            n20, n21 = side0 / ls, side1 / ls
        else:
            n20, n21 = 0.0, 1.0
        d = sign * d
    out[0] = d
    out[1], out[2], out[3] = c20 * ux, c20 * uy, c21
    out[4], out[5], out[6] = n20 * ux, n20 * uy, n21


@njit(cache=True)
def query(kind, prm, pose, points):
    """World-frame query of points (n, 3): (distance (n,), closest (n, 3), normal (n, 3))."""
    n = points.shape[0]
    dist = np.empty(n)
    closest = np.empty((n, 3))
    normal = np.empty((n, 3))
    out = np.empty(7)
    for i in range(n):
        x, y, z = to_local(pose, points[i, 0], points[i, 1], points[i, 2])
        _local(kind, prm, x, y, z, out)
        dist[i] = out[0]
        for r in range(3):
            closest[i, r] = pose[r, 0] * out[1] + pose[r, 1] * out[2] + pose[r, 2] * out[3] + pose[r, 3]
            normal[i, r] = pose[r, 0] * out[4] + pose[r, 1] * out[5] + pose[r, 2] * out[6]
    return dist, closest, normal


@njit(cache=True)
def offer_primitive(kind, prm, pose, centres, radius, code, gaps, best, points, normals):
    """Offer a primitive to every sensor: centres (k, m, 3) world, radius (m,). Where
    distance − radius < gaps[t, s], store that gap, ``code`` in best and the closest
    point and normal in points / normals (k, m, 3), in place (:func:`query` and
    :func:`offer` fused: no (k·m, 3) temporaries, half the time in the closing)."""
    k, m = centres.shape[0], centres.shape[1]
    out = np.empty(7)
    for t in range(k):
        for s in range(m):
            x, y, z = to_local(pose, centres[t, s, 0], centres[t, s, 1], centres[t, s, 2])
            _local(kind, prm, x, y, z, out)
            g = out[0] - radius[s]
            if g < gaps[t, s]:
                gaps[t, s] = g
                best[t, s] = code
                for r in range(3):
                    points[t, s, r] = pose[r, 0] * out[1] + pose[r, 1] * out[2] + pose[r, 2] * out[3] + pose[r, 3]
                    normals[t, s, r] = pose[r, 0] * out[4] + pose[r, 1] * out[5] + pose[r, 2] * out[6]


@njit(cache=True)
def offer(gaps, best, points, normals, g, code, pt, nrm):
    """Keep, per (t, s), the smaller of gaps and g (k, m) with its code (k, m) int,
    point and normal (k, m, 3); in place."""
    k, m = gaps.shape
    for t in range(k):
        for s in range(m):
            if g[t, s] < gaps[t, s]:
                gaps[t, s] = g[t, s]
                best[t, s] = code[t, s]
                for r in range(3):
                    points[t, s, r] = pt[t, s, r]
                    normals[t, s, r] = nrm[t, s, r]


@njit(cache=True)
def offer_partners(c_side, c_other, r_other, g, partner, code_base, gaps, best, points, normals):
    """Offer each sensor its closest partner sensor (from ``kernels.hand.pair_gaps``):
    gap g (k, m), partner (k, m) index into c_other (k, mo, 3) or -1; the contact is the
    partner's surface point toward us and the normal points from the partner to us."""
    k, m = gaps.shape
    for t in range(k):
        for s in range(m):
            if not g[t, s] < gaps[t, s]:
                continue
            j = max(partner[t, s], 0)
            dx = c_side[t, s, 0] - c_other[t, j, 0]
            dy = c_side[t, s, 1] - c_other[t, j, 1]
            dz = c_side[t, s, 2] - c_other[t, j, 2]
            nrm = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            ux, uy, uz = dx / nrm, dy / nrm, dz / nrm
            gaps[t, s] = g[t, s]
            best[t, s] = code_base + j
            points[t, s, 0] = c_other[t, j, 0] + ux * r_other[j]
            points[t, s, 1] = c_other[t, j, 1] + uy * r_other[j]
            points[t, s, 2] = c_other[t, j, 2] + uz * r_other[j]
            normals[t, s, 0], normals[t, s, 1], normals[t, s, 2] = ux, uy, uz


@njit(cache=True)
def spheres_collide(kind, prm, pose, origin, local, back, ts, radii):
    """(k, s) bool: does any sphere of candidate c, at offset ``ts[c, j]`` along
    ``back[c]``, have its centre nearer than its radius to (or inside) the primitive?

    Sphere centres are ``origin[c] + local[c, i] + ts[c, j] * back[c]`` (k, 3), (k, m, 3),
    (k, 3) world, radii (m,); the grasp planner's retreat test. Stops at the first
    colliding sphere of each (c, j)."""
    k, s_count, m = ts.shape[0], ts.shape[1], local.shape[1]
    out = np.zeros((k, s_count), np.bool_)
    res = np.empty(7)
    for c in range(k):
        for j in range(s_count):
            t = ts[c, j]
            for i in range(m):
                wx = origin[c, 0] + local[c, i, 0] + t * back[c, 0]
                wy = origin[c, 1] + local[c, i, 1] + t * back[c, 1]
                wz = origin[c, 2] + local[c, i, 2] + t * back[c, 2]
                x, y, z = to_local(pose, wx, wy, wz)
                _local(kind, prm, x, y, z, res)
                if res[0] < radii[i]:
                    out[c, j] = True
                    break
    return out
