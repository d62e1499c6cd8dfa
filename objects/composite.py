"""Composites: a union of part objects (bounding volumes), each with a pose relative to the
composite's local frame, e.g. a head bounded by a sphere and its neck by a cylinder."""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np
import trimesh

from prehension.objects.base import ObjectError, SolidObject, SurfaceQuery, check_keys, check_points, check_pose

# Nesting composites is allowed but bounded, so a self-similar description cannot recurse
# without end.
MAX_DEPTH = 8


class Composite(SolidObject):
    """Union of parts. params: {parts: [{shape, params, pose}, ...]} with each part's pose
    (4×4, optional, identity by default) relative to the composite's local frame.

    Queries answer for the union: distance = min over parts, closest point and normal from
    the winning part (``SurfaceQuery.part`` gives its index). The sign is exact and outside
    distances are exact; inside a region where parts overlap the depth is that of the
    deepest single part, a lower bound of the true depth of the union.

    ``parts`` are ordinary objects whose world poses the composite keeps in step with its
    own; treat them as read-only (move the composite, not a part).
    """

    shape = "composite"

    def __init__(self, parts: list[SolidObject], local_poses: list[np.ndarray], pose: Any = None):
        if not parts:
            raise ObjectError("composite params: 'parts' must not be empty")
        if not all(isinstance(p, SolidObject) for p in parts) or len(local_poses) != len(parts):
            raise ObjectError("composite needs one SolidObject and one local pose per part")
        super().__init__(pose)
        self._parts = list(parts)
        self._local_poses = [check_pose(p, f"composite part {i} pose") for i, p in enumerate(local_poses)]
        self._sync()

    @classmethod
    def from_params(cls, params: Mapping[str, Any], pose: Any = None, *,
                    make: Callable[..., SolidObject], depth: int = 0) -> Composite:
        check_keys(params, cls.shape, {"parts"})
        raw = params["parts"]
        if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, (list, tuple)) or not raw:
            raise ObjectError("composite params: 'parts' must be a non-empty list of {shape, params, pose}")
        if depth >= MAX_DEPTH:
            raise ObjectError(f"composite nested deeper than {MAX_DEPTH} levels")
        parts, poses = [], []
        for i, spec in enumerate(raw):
            if not isinstance(spec, Mapping) or "shape" not in spec:
                raise ObjectError(f"composite part {i} must be a mapping with 'shape', 'params' and optional 'pose'")
            unknown = set(spec) - {"shape", "params", "pose"}
            if unknown:
                raise ObjectError(f"composite part {i}: unknown key(s) {sorted(map(str, unknown))}")
            try:
                parts.append(make(spec["shape"], spec.get("params", {}), None, _depth=depth + 1))
            except ObjectError as exc:
                raise ObjectError(f"composite part {i}: {exc}") from None
            poses.append(check_pose(spec.get("pose"), f"composite part {i} pose"))
        return cls(parts, poses, pose)

    def _sync(self) -> None:
        for part, local in zip(self._parts, self._local_poses):
            part.pose = self._pose @ local

    @SolidObject.pose.setter
    def pose(self, value: Any) -> None:
        self._pose = check_pose(value)
        self._sync()

    @property
    def parts(self) -> list[SolidObject]:
        """The part objects, posed in the world frame."""
        return list(self._parts)

    @property
    def part_local_poses(self) -> list[np.ndarray]:
        """Each part's 4×4 pose relative to the composite's local frame."""
        return [p.copy() for p in self._local_poses]

    def to_params(self) -> dict[str, Any]:
        return {"parts": [{"shape": p.shape, "params": p.to_params(), "pose": lp.tolist()}
                          for p, lp in zip(self._parts, self._local_poses)]}

    def query(self, points: Any) -> SurfaceQuery:
        p = check_points(points)
        answers = [part.query(p) for part in self._parts]
        dist = np.stack([a.distance for a in answers])  # (P, n)
        k = np.argmin(dist, axis=0) if len(p) else np.zeros(0, dtype=int)
        cols = np.arange(len(p))
        closest = np.stack([a.closest for a in answers])[k, cols]
        normal = np.stack([a.normal for a in answers])[k, cols]
        return SurfaceQuery(dist[k, cols], closest, normal, part=k)

    def _local_bounds(self) -> np.ndarray:
        corners = []
        for part, local in zip(self._parts, self._local_poses):
            b = part._local_bounds()
            box = np.array([[b[i][0], b[j][1], b[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
            corners.append(box @ local[:3, :3].T + local[:3, 3])
        pts = np.concatenate(corners)
        return np.stack([pts.min(axis=0), pts.max(axis=0)])

    @property
    def bounding_radius(self) -> float:
        c = self.center
        return float(max(np.linalg.norm(p.center - c) + p.bounding_radius for p in self._parts))

    def _local_mesh(self) -> trimesh.Trimesh:
        meshes = []
        for part, local in zip(self._parts, self._local_poses):
            m = part.local_mesh().copy()
            m.apply_transform(local)
            meshes.append(m)
        return trimesh.util.concatenate(meshes)

    def _local_faces(self):
        centres, normals = [], []
        for part, local in zip(self._parts, self._local_poses):
            c, n = part._local_faces()
            centres.append(c @ local[:3, :3].T + local[:3, 3])
            normals.append(n @ local[:3, :3].T)
        return np.concatenate(centres), np.concatenate(normals)

    def visible_faces(self, viewpoint: Any, occlusion: bool = False) -> np.ndarray:
        """The parts' visible_faces concatenated (face_parts() tells whose). ``occlusion``
        is passed to each part (a mesh part hides its own faces); one part hiding another's
        faces is not tested."""
        return np.concatenate([p.visible_faces(viewpoint, occlusion) for p in self._parts])

    def face_parts(self) -> np.ndarray:
        """(m,) index of the part each face (of face_centers / visible_faces) belongs to."""
        return np.concatenate([np.full(len(p._local_faces()[0]), i) for i, p in enumerate(self._parts)])
