"""objects/bounds.py: a mesh's bounding primitive contains it and follows its pose."""

from __future__ import annotations

import numpy as np
import trimesh

from prehension.kinematics.spatial import rpy_to_matrix
from prehension.objects import make_object
from prehension.objects.bounds import bounding_object, bounding_primitive


def _mesh(pose=None):
    m = trimesh.creation.box(extents=[0.1, 0.04, 0.02])
    return make_object("mesh", {"vertices": m.vertices.tolist(), "faces": m.faces.tolist()}, pose)


def test_the_bounding_primitive_contains_the_mesh_and_follows_its_pose():
    pose = np.eye(4)
    pose[:3, :3] = rpy_to_matrix(20, -30, 40)
    pose[:3, 3] = [0.3, -0.1, 0.9]
    mesh = _mesh(pose)
    shape, _, _ = bounding_primitive(mesh)
    assert shape == "box"
    solid = bounding_object(mesh)
    corners = mesh.to_world(np.asarray(mesh.local_mesh().vertices))
    assert (solid.query(corners).distance <= 1e-9).all()
    moved = pose.copy()
    moved[:3, 3] += [0.5, 0.0, 0.0]
    mesh.pose = moved
    again = bounding_object(mesh)
    assert again is solid  # built once per mesh
    np.testing.assert_allclose(again.pose[:3, 3] - [0.5, 0.0, 0.0], bounding_object(_mesh(pose)).pose[:3, 3],
                               atol=1e-12)


def test_primitives_give_their_sdf_spec_and_meshes_have_none():
    from prehension.objects.primitives import SDF_SPHERE

    ball = make_object("sphere", {"radius": 0.03}, np.eye(4))
    kind, params, pose = ball.sdf_spec()
    assert kind == SDF_SPHERE and params.tolist() == [0.03, 0, 0, 0] and pose.shape == (4, 4)
    assert not hasattr(_mesh(), "sdf_spec")
