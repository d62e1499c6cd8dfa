"""What every graspable object shares: a world pose, batched surface queries, faces, wire form.

Frames: every object has a *local* frame (the shape is defined there, e.g. a cylinder
stands on local Z centred on the origin) and a world ``pose`` (4×4 homogeneous, metres,
rotation orthonormal with det +1) that maps local coordinates to world coordinates.
Queries take and return world coordinates; subclasses implement them in the local frame,
so moving an object only swaps the 4×4 and never touches precomputed data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Any, Mapping

import numpy as np
import trimesh

from prehension.kinematics.spatial import rigid_matrix
from prehension.objects.errors import ObjectError

# Tolerances, gathered in one place (metres unless said otherwise).
# Below this length a difference vector has no usable direction, so normals fall back to
# the face/feature normal of the closest point instead of (p - c) / |p - c|.
ZERO_LENGTH = 1e-12
# Back-face test margin: a face whose plane passes within this distance of the viewpoint
# is seen edge-on and counts as not visible.
VISIBILITY_EPS = 1e-9

_IDENTITY = np.eye(4)
_IDENTITY.flags.writeable = False


@dataclass(frozen=True)
class SurfaceQuery:
    """Answer of :meth:`SolidObject.query` for n points, all in the world frame.

    distance : (n,) float, metres, signed: negative inside the solid, 0 on its surface.
    closest  : (n, 3) float, metres, the closest point on the surface.
    normal   : (n, 3) float, unit, the outward surface normal at ``closest`` (for a point
               off the surface it is the SDF gradient, ±(p − closest)/|p − closest|).
    part     : (n,) int, for composites the index of the part that gave the answer, else
               None.
    face     : (n,) int, for meshes the index of the triangle holding ``closest``, else
               None.
    """

    distance: np.ndarray
    closest: np.ndarray
    normal: np.ndarray
    part: np.ndarray | None = None
    face: np.ndarray | None = None


def check_pose(pose: Any, what: str = "pose") -> np.ndarray:
    """A 4×4 rigid transform (nested lists or array, metres) as a float64 copy; None is
    the identity.

    Raises ObjectError unless it is 4×4, finite, last row [0, 0, 0, 1] and its rotation
    block orthonormal with det +1 (no scale, no shear, no mirror), within the system's
    one pose tolerance; the result is re-orthonormalised
    (:func:`prehension.kinematics.spatial.rigid_matrix`).
    """
    if pose is None:
        return _IDENTITY.copy()
    try:
        return rigid_matrix(pose)
    except ValueError as exc:
        raise ObjectError(f"{what} {exc}") from None


def check_points(points: Any, what: str = "points") -> np.ndarray:
    """(n, 3) float64 array of finite numbers, or ObjectError. n may be 0."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ObjectError(f"{what} must be an (n, 3) array of numbers ({exc})") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise ObjectError(f"{what} must have shape (n, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ObjectError(f"{what} has non-finite entries")
    return p


def check_point(point: Any, what: str = "point") -> np.ndarray:
    """(3,) float64 array of finite numbers, or ObjectError."""
    try:
        p = np.asarray(point, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ObjectError(f"{what} must be 3 numbers ({exc})") from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ObjectError(f"{what} must be 3 finite numbers, got {np.shape(p)}")
    return p


def positive_length(params: Mapping[str, Any], key: str, shape: str, *, allow_zero: bool = False) -> float:
    """params[key] as a float that is finite and > 0 (or >= 0), else ObjectError."""
    if key not in params:
        raise ObjectError(f"{shape} params: missing '{key}'")
    value = params[key]
    # bool is an int subclass; True as a size is almost surely a mistake.
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ObjectError(f"{shape} params: '{key}' must be a number in metres, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ObjectError(f"{shape} params: '{key}' must be finite, got {value}")
    if value < 0.0 or (value == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ObjectError(f"{shape} params: '{key}' must be {bound}, got {value}")
    return value


def check_keys(params: Any, shape: str, required: set[str], optional: set[str] = frozenset()) -> Mapping[str, Any]:
    """params must be a mapping whose keys are all known; an unknown key is almost always a
    typo (``radius`` for a cube), so it is an error rather than silently ignored."""
    if not isinstance(params, Mapping):
        raise ObjectError(f"{shape} params must be a mapping, got {type(params).__name__}")
    unknown = set(params) - required - optional
    if unknown:
        expected = ", ".join(sorted(required | optional))
        raise ObjectError(f"{shape} params: unknown key(s) {sorted(map(str, unknown))} (expected: {expected})")
    missing = required - set(params)
    if missing:
        raise ObjectError(f"{shape} params: missing key(s) {sorted(missing)}")
    return params


class SolidObject:
    """Base of all objects. Subclasses set ``shape`` and implement ``_query_local``,
    ``_local_mesh``, ``_local_bounds`` and ``to_params``.

    Public attributes and methods (world frame, metres):
      pose (4×4, settable), query(points) -> SurfaceQuery, signed_distance(points),
      contacts(centres, radii), mesh(), center, bounding_radius, extents, face_centers(),
      face_normals(), visible_faces(viewpoint), to_params(), describe().
    """

    shape: str = ""

    def __init__(self, pose: Any = None):
        self._pose = check_pose(pose)
        self._mesh_cache: trimesh.Trimesh | None = None

    # -- pose ---------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray:
        """4×4 local→world transform (a copy; assign to move the object, which is O(1))."""
        return self._pose.copy()

    @pose.setter
    def pose(self, value: Any) -> None:
        self._pose = check_pose(value)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) → local frame."""
        return (points - self._pose[:3, 3]) @ self._pose[:3, :3]

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Local points (n, 3) → world frame."""
        return points @ self._pose[:3, :3].T + self._pose[:3, 3]

    def _rotate(self, vectors: np.ndarray) -> np.ndarray:
        return vectors @ self._pose[:3, :3].T

    # -- surface queries -----------------------------------------------------------------
    def query(self, points: Any) -> SurfaceQuery:
        """Signed distance, closest surface point and outward unit normal for each point.

        points : (n, 3) float, metres, world frame (sphere-sensor centres).
        A sphere sensor of radius r touches the object when ``distance < r``.
        Raises ObjectError for a wrong shape or non-finite points.
        """
        p = check_points(points)
        d, c, n, extra = self._query_local(self.to_local(p))
        return SurfaceQuery(d, self.to_world(c), self._rotate(n), **extra)

    def signed_distance(self, points: Any) -> np.ndarray:
        """(n,) signed distances in metres (negative inside); see :meth:`query`."""
        return self.query(points).distance

    def contacts(self, centres: Any, radii: Any) -> np.ndarray:
        """(n,) bool: sphere i (centre (n, 3) world, radius scalar or (n,) metres) touches
        or penetrates the object, i.e. signed distance of its centre < its radius."""
        q = self.query(centres)
        try:
            r = np.broadcast_to(np.asarray(radii, dtype=np.float64), q.distance.shape)
        except (TypeError, ValueError) as exc:
            raise ObjectError(f"radii must be a number or one per centre ({exc})") from None
        return q.distance < r

    def _query_local(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        raise NotImplementedError

    # -- geometry for viewers and the planner --------------------------------------------
    def _local_mesh(self) -> trimesh.Trimesh:
        raise NotImplementedError

    def local_mesh(self) -> trimesh.Trimesh:
        """Triangle mesh in the local frame (cached; do not modify the returned mesh)."""
        if self._mesh_cache is None:
            self._mesh_cache = self._local_mesh()
        return self._mesh_cache

    def mesh(self) -> trimesh.Trimesh:
        """A new trimesh.Trimesh of the surface in the world frame (primitives tessellated)."""
        m = self.local_mesh().copy()
        m.apply_transform(self._pose)
        return m

    def _local_bounds(self) -> np.ndarray:
        """(2, 3) local axis-aligned bounds [min, max]."""
        raise NotImplementedError

    @property
    def extents(self) -> np.ndarray:
        """(3,) size of the local-frame axis-aligned bounding box, metres (box: its extents;
        cylinder: 2r, 2r, h)."""
        b = self._local_bounds()
        return b[1] - b[0]

    @property
    def local_center(self) -> np.ndarray:
        """(3,) centre of the local bounding box, local frame (the origin for primitives).
        Read-only; computed once (an object's shape never changes after creation)."""
        c = self.__dict__.get("_local_center")
        if c is None:
            b = self._local_bounds()
            c = self._local_center = 0.5 * (b[0] + b[1])
            c.flags.writeable = False
        return c

    @property
    def center(self) -> np.ndarray:
        """(3,) world position of the object's centre (local bounding-box centre)."""
        p = self._pose  # R c + t: a (3,) point needs no (1, 3) batch (every glove frame asks)
        return p[:3, :3] @ self.local_center + p[:3, 3]

    @property
    def bounding_radius(self) -> float:
        """Radius (metres) of a sphere about ``center`` that encloses the object."""
        raise NotImplementedError

    # -- faces and visibility -------------------------------------------------------------
    def _local_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """(m, 3) face centres and (m, 3) unit outward normals, local frame. Default: the
        triangles of the local mesh; a box overrides this with its 6 faces."""
        m = self.local_mesh()
        return m.triangles_center, m.face_normals

    def face_centers(self) -> np.ndarray:
        """(m, 3) world centres of the faces that :meth:`visible_faces` indexes."""
        return self.to_world(self._local_faces()[0])

    def face_normals(self) -> np.ndarray:
        """(m, 3) world unit outward normals of the faces that :meth:`visible_faces` indexes."""
        return self._rotate(self._local_faces()[1])

    def visible_faces(self, viewpoint: Any, occlusion: bool = False) -> np.ndarray:
        """(m,) bool: face i is front-facing from ``viewpoint`` ((3,) world, metres).

        Back-face test (the face's outward normal points toward the viewpoint), exact for
        convex shapes (every primitive), so ``occlusion`` changes nothing here; a mesh
        additionally casts rays when ``occlusion`` is true (MeshObject.visible_faces).
        """
        v = check_point(viewpoint, "viewpoint")
        centres, normals = self._local_faces()
        v_local = self.to_local(v[None])[0]
        return np.einsum("ij,ij->i", v_local - centres, normals) > VISIBILITY_EPS

    # -- wire form ------------------------------------------------------------------------
    def to_params(self) -> dict[str, Any]:
        """The shape's params as plain JSON/msgpack-able values (the ``scene`` message, docs/protocol.md)."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """{"shape", "params", "pose" (4×4 list of rows)}: ``make_object(**obj.describe())``
        rebuilds an equal object."""
        return {"shape": self.shape, "params": self.to_params(), "pose": self._pose.tolist()}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_params()!r})"
