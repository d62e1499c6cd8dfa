"""Analytic primitives with exact, vectorised signed distance: box/cube, sphere, cylinder,
frustum (cone when the top radius is 0).

All computations are in the local frame: the box is centred on the origin with its edges
along the local axes; the sphere is centred on the origin; cylinder and frustum stand on
local Z, centred on the origin (bottom cap at z = −height/2). The solids of revolution are
solved exactly in the 2-D (r, z) half-plane: the closest point of a surface of revolution
lies in the meridian half-plane of the query point, so the 3-D distance is the 2-D distance
to the profile (caps, side and rims; the axis itself is not surface).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import trimesh

from prehension.objects.base import (
    ZERO_LENGTH,
    ObjectError,
    SolidObject,
    check_keys,
    positive_length,
)

# Tessellation for viewers and exporters: fine enough that a viewer shows smooth
# surfaces (sphere max chord error ≈ 0.3 % of the radius; 64 sections ≈ 0.12 %).
SPHERE_SUBDIVISIONS = 3
REVOLVE_SECTIONS = 64


#: Shape codes of :meth:`Box.sdf_spec` and the others (prehension.server.kernels.primitives).
SDF_BOX, SDF_SPHERE, SDF_CYLINDER, SDF_FRUSTUM = 0, 1, 2, 3


def _sdf_params(*values: float) -> np.ndarray:
    """(4,) float: the shape's parameters padded with zeros (left writeable: the compiled
    kernels take one array type, and a read-only one would be another)."""
    p = np.zeros(4)
    p[:len(values)] = values
    return p


def _radial(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from local Z (n,) and the unit radial direction (n, 2) (+X on the axis)."""
    r = np.hypot(q[:, 0], q[:, 1])
    u = np.zeros((len(q), 2))
    on_axis = r <= ZERO_LENGTH
    u[on_axis, 0] = 1.0
    off = ~on_axis
    u[off] = q[off, :2] / r[off, None]
    return r, u


def _lift(c2: np.ndarray, n2: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r, z) closest points and normals (n, 2) back to 3-D along the radial directions u."""
    c = np.empty((len(u), 3))
    c[:, :2] = c2[:, :1] * u
    c[:, 2] = c2[:, 1]
    n = np.empty((len(u), 3))
    n[:, :2] = n2[:, :1] * u
    n[:, 2] = n2[:, 1]
    return c, n


class Box(SolidObject):
    """Rectangular box centred on the local origin, edges along local X, Y, Z.

    params: {extents: [x, y, z]} (metres, each > 0). Faces (for the planner) are indexed
    +X, −X, +Y, −Y, +Z, −Z.
    """

    shape = "box"
    FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")

    def __init__(self, extents: Any, pose: Any = None):
        """extents: 3 edge lengths (metres, > 0); raises ObjectError otherwise."""
        super().__init__(pose)
        e = extents
        if isinstance(e, (str, bytes, Mapping)) or not hasattr(e, "__len__") or len(e) != 3:
            raise ObjectError("box params: 'extents' must be a list of 3 lengths [x, y, z] in metres")
        values = {str(i): v for i, v in enumerate(e)}
        self._extents = np.array([positive_length(values, str(i), "box extents") for i in range(3)])
        self._half = 0.5 * self._extents
        self._sdf_params = _sdf_params(*self._half)


    def sdf_spec(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind, params (4,), pose (4, 4)) for the compiled signed distance
        (prehension.server.kernels.primitives): kind SDF_BOX, params the half extents x, y, z (metres). Both
        arrays are the object's own, not copies: read them, never write them."""
        return SDF_BOX, self._sdf_params, self._pose

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None) -> Box:
        check_keys(params, cls.shape, {"extents"})
        return cls(params["extents"], pose)

    def to_params(self) -> dict[str, Any]:
        return {"extents": self._extents.tolist()}

    @property
    def box_extents(self) -> np.ndarray:
        """(3,) edge lengths along local X, Y, Z, metres."""
        return self._extents.copy()

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self._half))

    def _local_bounds(self) -> np.ndarray:
        return np.stack([-self._half, self._half])

    def _query_local(self, q):
        h = self._half
        e = np.abs(q) - h
        s = np.where(q >= 0.0, 1.0, -1.0)
        # Outside: the clamp onto the box is the closest point (faces, edges, corners alike).
        c_out = np.clip(q, -h, h)
        diff = q - c_out
        d_out = np.linalg.norm(diff, axis=1)
        # Inside (or on the surface): the nearest face is the one with the largest e_i.
        axis = np.argmax(e, axis=1)
        rows = np.arange(len(q))
        d_in = e[rows, axis]
        c_in = q.copy()
        c_in[rows, axis] = s[rows, axis] * h[axis]
        n_in = np.zeros_like(q)
        n_in[rows, axis] = s[rows, axis]
        outside = d_out > ZERO_LENGTH
        safe = np.where(outside, d_out, 1.0)
        d = np.where(outside, d_out, d_in)
        c = np.where(outside[:, None], c_out, c_in)
        n = np.where(outside[:, None], diff / safe[:, None], n_in)
        return d, c, n, {}

    def _local_mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.box(extents=self._extents)

    def _local_faces(self):
        normals = np.repeat(np.eye(3), 2, axis=0) * np.tile([1.0, -1.0], 3)[:, None]
        centres = normals * self._half
        return centres, normals

    def face_extents(self) -> np.ndarray:
        """(6, 2) side lengths of each face (in FACE_NAMES order), metres, along the two
        local axes other than the face's normal axis, in increasing axis order."""
        out = np.empty((6, 2))
        for i in range(6):
            axis = i // 2
            others = [a for a in range(3) if a != axis]
            out[i] = self._extents[others]
        return out


class Cube(Box):
    """A box with equal edges. params: {size} (edge length, metres, > 0)."""

    shape = "cube"

    def __init__(self, size: float, pose: Any = None):
        size = positive_length({"size": size}, "size", self.shape)
        super().__init__([size] * 3, pose)
        self._size = size

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None) -> Cube:
        check_keys(params, cls.shape, {"size"})
        return cls(params["size"], pose)

    def to_params(self) -> dict[str, Any]:
        return {"size": self._size}

    @property
    def size(self) -> float:
        """Edge length, metres."""
        return self._size


class Sphere(SolidObject):
    """Sphere centred on the local origin. params: {radius} (metres, > 0)."""

    shape = "sphere"

    def __init__(self, radius: float, pose: Any = None):
        super().__init__(pose)
        self._radius = positive_length({"radius": radius}, "radius", self.shape)
        self._sdf_params = _sdf_params(self._radius)


    def sdf_spec(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind, params (4,), pose (4, 4)) for the compiled signed distance
        (prehension.server.kernels.primitives): kind SDF_SPHERE, params the radius (metres). Both
        arrays are the object's own, not copies: read them, never write them."""
        return SDF_SPHERE, self._sdf_params, self._pose

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None) -> Sphere:
        check_keys(params, cls.shape, {"radius"})
        return cls(params["radius"], pose)

    def to_params(self) -> dict[str, Any]:
        return {"radius": self._radius}

    @property
    def radius(self) -> float:
        return self._radius

    @property
    def bounding_radius(self) -> float:
        return self._radius

    def _local_bounds(self) -> np.ndarray:
        return np.array([[-self._radius] * 3, [self._radius] * 3])

    def _query_local(self, q):
        r = np.linalg.norm(q, axis=1)
        n = np.zeros_like(q)
        n[:, 2] = 1.0  # the centre has every direction; pick local +Z
        off = r > ZERO_LENGTH
        n[off] = q[off] / r[off, None]
        return r - self._radius, n * self._radius, n, {}

    def _local_mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=self._radius)


class Cylinder(SolidObject):
    """Solid cylinder on local Z, centred on the origin. params: {radius, height} (> 0)."""

    shape = "cylinder"

    def __init__(self, radius: float, height: float, pose: Any = None):
        super().__init__(pose)
        given = {"radius": radius, "height": height}
        self._radius = positive_length(given, "radius", self.shape)
        self._height = positive_length(given, "height", self.shape)
        self._sdf_params = _sdf_params(self._radius, 0.5 * self._height)


    def sdf_spec(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind, params (4,), pose (4, 4)) for the compiled signed distance
        (prehension.server.kernels.primitives): kind SDF_CYLINDER, params radius, half height (metres). Both
        arrays are the object's own, not copies: read them, never write them."""
        return SDF_CYLINDER, self._sdf_params, self._pose

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None) -> Cylinder:
        check_keys(params, cls.shape, {"radius", "height"})
        return cls(params["radius"], params["height"], pose)

    def to_params(self) -> dict[str, Any]:
        return {"radius": self._radius, "height": self._height}

    @property
    def radius(self) -> float:
        return self._radius

    @property
    def height(self) -> float:
        return self._height

    @property
    def bounding_radius(self) -> float:
        return float(np.hypot(self._radius, 0.5 * self._height))

    def _local_bounds(self) -> np.ndarray:
        R, hz = self._radius, 0.5 * self._height
        return np.array([[-R, -R, -hz], [R, R, hz]])

    def _query_local(self, q):
        R, hz = self._radius, 0.5 * self._height
        r, u = _radial(q)
        sz = np.where(q[:, 2] >= 0.0, 1.0, -1.0)
        az = np.abs(q[:, 2])  # mirror onto the upper half: the profile is symmetric in z
        dr, dz = r - R, az - hz
        # Outside: clamp (r, |z|) onto the rectangle [0, R] × [0, hz].
        c_out = np.stack([np.minimum(r, R), np.minimum(az, hz)], axis=1)
        diff = np.stack([r, az], axis=1) - c_out
        d_out = np.linalg.norm(diff, axis=1)
        outside = d_out > ZERO_LENGTH
        safe = np.where(outside, d_out, 1.0)
        # Inside: the nearer of side (r = R) and cap (|z| = hz).
        side = dr > dz
        c_in = np.where(side[:, None], np.stack([np.full_like(r, R), az], 1), np.stack([r, np.full_like(r, hz)], 1))
        n_in = np.where(side[:, None], [1.0, 0.0], [0.0, 1.0])
        d = np.where(outside, d_out, np.maximum(dr, dz))
        c2 = np.where(outside[:, None], c_out, c_in)
        n2 = np.where(outside[:, None], diff / safe[:, None], n_in)
        c2[:, 1] *= sz
        n2[:, 1] *= sz
        c, n = _lift(c2, n2, u)
        return d, c, n, {}

    def _local_mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.cylinder(radius=self._radius, height=self._height, sections=REVOLVE_SECTIONS)


class Frustum(SolidObject):
    """Truncated cone on local Z, centred on the origin, bottom cap (bottom_radius) at
    z = −height/2, top cap (top_radius) at +height/2. A radius of 0 makes a cone (apex).

    params: {bottom_radius, top_radius, height}: metres, height > 0, radii >= 0 and not
    both 0.
    """

    shape = "frustum"

    def __init__(self, bottom_radius: float, top_radius: float, height: float, pose: Any = None):
        super().__init__(pose)
        given = {"bottom_radius": bottom_radius, "top_radius": top_radius, "height": height}
        self._r0 = positive_length(given, "bottom_radius", self.shape, allow_zero=True)
        self._r1 = positive_length(given, "top_radius", self.shape, allow_zero=True)
        self._height = positive_length(given, "height", self.shape)
        if self._r0 == 0.0 and self._r1 == 0.0:
            raise ObjectError("frustum params: bottom_radius and top_radius cannot both be 0")
        self._sdf_params = _sdf_params(self._r0, self._r1, self._height)
        hz = 0.5 * self._height
        # Profile segments in the (r, z) half-plane: bottom cap, side, top cap (the axis
        # segment closing the polygon is not surface).
        self._seg_a = np.array([[0.0, -hz], [self._r0, -hz], [self._r1, hz]])
        self._seg_b = np.array([[self._r0, -hz], [self._r1, hz], [0.0, hz]])
        side = np.array([self._height, self._r0 - self._r1])
        self._seg_normal = np.array([[0.0, -1.0], side / np.linalg.norm(side), [0.0, 1.0]])


    def sdf_spec(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(kind, params (4,), pose (4, 4)) for the compiled signed distance
        (prehension.server.kernels.primitives): kind SDF_FRUSTUM, params bottom radius, top radius,
        height (metres). Both arrays are the object's own, not copies: read them, never write them."""
        return SDF_FRUSTUM, self._sdf_params, self._pose

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None) -> Frustum:
        check_keys(params, cls.shape, {"bottom_radius", "top_radius", "height"})
        return cls(params["bottom_radius"], params["top_radius"], params["height"], pose)

    def to_params(self) -> dict[str, Any]:
        return {"bottom_radius": self._r0, "top_radius": self._r1, "height": self._height}

    @property
    def bottom_radius(self) -> float:
        return self._r0

    @property
    def top_radius(self) -> float:
        return self._r1

    @property
    def height(self) -> float:
        return self._height

    def radius_at(self, z: Any) -> np.ndarray:
        """Radius of the frustum at local height z (metres, clipped to the caps)."""
        t = np.clip((np.asarray(z, dtype=np.float64) + 0.5 * self._height) / self._height, 0.0, 1.0)
        return self._r0 + (self._r1 - self._r0) * t

    @property
    def bounding_radius(self) -> float:
        return float(np.hypot(max(self._r0, self._r1), 0.5 * self._height))

    def _local_bounds(self) -> np.ndarray:
        R, hz = max(self._r0, self._r1), 0.5 * self._height
        return np.array([[-R, -R, -hz], [R, R, hz]])

    def _query_local(self, q):
        hz = 0.5 * self._height
        r, u = _radial(q)
        p2 = np.stack([r, q[:, 2]], axis=1)  # (n, 2)
        a, b = self._seg_a, self._seg_b  # (3, 2)
        ab = b - a
        len2 = np.einsum("ij,ij->i", ab, ab)
        ap = p2[:, None, :] - a[None]  # (n, 3, 2)
        # A cone's top cap has zero length; its t is irrelevant (every t gives the apex).
        t = np.clip(np.einsum("nij,ij->ni", ap, ab) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]  # (n, 3, 2)
        diff = p2[:, None, :] - closest
        dist = np.linalg.norm(diff, axis=2)  # (n, 3)
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(q))
        d = dist[rows, k]
        c2 = closest[rows, k]
        inside = (np.abs(q[:, 2]) <= hz) & (r <= self.radius_at(q[:, 2]))
        sign = np.where(inside, -1.0, 1.0)
        off = d > ZERO_LENGTH
        n2 = self._seg_normal[k].copy()
        n2[off] = sign[off, None] * diff[rows, k][off] / d[off, None]
        c, n = _lift(c2, n2, u)
        return sign * d, c, n, {}

    def _local_mesh(self) -> trimesh.Trimesh:
        hz = 0.5 * self._height
        profile = [[0.0, -hz]]
        if self._r0 > 0.0:
            profile.append([self._r0, -hz])
        if self._r1 > 0.0:
            profile.append([self._r1, hz])
        profile.append([0.0, hz])
        return trimesh.creation.revolve(np.array(profile), sections=REVOLVE_SECTIONS)
