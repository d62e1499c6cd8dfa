"""kernels/primitives.py against its reference ``obj.query`` (numpy) on random points: 1e-12 m."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.kinematics.spatial import rpy_to_matrix
from prehension.objects import make_object
from prehension.server.kernels import primitives as pk
from prehension.server.sensors.proximity import sdf_spec

SHAPES = [("box", {"extents": [0.05, 0.02, 0.08]}), ("cube", {"size": 0.04}), ("sphere", {"radius": 0.03}),
          ("cylinder", {"radius": 0.02, "height": 0.1}),
          ("frustum", {"bottom_radius": 0.04, "top_radius": 0.01, "height": 0.12}),
          ("frustum", {"bottom_radius": 0.0, "top_radius": 0.03, "height": 0.05}),
          ("frustum", {"bottom_radius": 0.03, "top_radius": 0.0, "height": 0.05})]


def posed(shape, params, rng):
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
    T[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    return make_object(shape, params, T)


def special_points(obj):
    """Local points on axes, centres, faces, rims and edges (the fallback branches)."""
    e = obj.extents / 2
    local = [[0, 0, 0], [0, 0, e[2]], [0, 0, -e[2]], [e[0], 0, 0], [0, 0, 2 * e[2]], [e[0], e[1], e[2]],
             [e[0], 0, e[2]], [0.5 * e[0], 0, 0], [0, 0, 0.3 * e[2]], [2 * e[0], 0, 0]]
    return obj.to_world(np.array(local, float))


@pytest.mark.parametrize("i", range(len(SHAPES)))
def test_query_equals_numpy(i):
    rng = np.random.default_rng(i)
    shape, params = SHAPES[i]
    obj = posed(shape, params, rng)
    pts = np.concatenate([obj.center + rng.normal(0, 0.05, (2000, 3)), special_points(obj)])
    kind, prm, pose = obj.sdf_spec()
    d, c, n = pk.query(kind, prm, pose, pts)
    ref = obj.query(pts)
    np.testing.assert_allclose(d, ref.distance, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c, ref.closest, rtol=0, atol=1e-12)
    np.testing.assert_allclose(n, ref.normal, rtol=0, atol=1e-9)


def test_offer_keeps_the_smaller_gap():
    rng = np.random.default_rng(7)
    obj = posed("cylinder", {"radius": 0.02, "height": 0.1}, rng)
    centres = obj.center + rng.normal(0, 0.04, (3, 5, 3))
    radius = rng.uniform(0.005, 0.01, 5)
    gaps = np.full((3, 5), 0.01)
    best = np.full((3, 5), -1, dtype=np.int64)
    points, normals = np.zeros((3, 5, 3)), np.zeros((3, 5, 3))
    d, c, n = pk.query(*obj.sdf_spec(), centres.reshape(-1, 3))
    pk.offer(gaps, best, points, normals, d.reshape(3, 5) - radius, np.full((3, 5), 4, np.int64),
             c.reshape(3, 5, 3), n.reshape(3, 5, 3))
    ref = obj.query(centres.reshape(-1, 3))
    g = ref.distance.reshape(3, 5) - radius
    better = g < 0.01
    np.testing.assert_allclose(gaps, np.where(better, g, 0.01), atol=1e-12)
    assert (best == np.where(better, 4, -1)).all()
    np.testing.assert_allclose(points[better], ref.closest.reshape(3, 5, 3)[better], atol=1e-12)
    assert better.any() and not better.all()


def test_offer_primitive_is_query_then_offer():
    rng = np.random.default_rng(8)
    obj = posed("frustum", {"bottom_radius": 0.04, "top_radius": 0.01, "height": 0.12}, rng)
    centres = obj.center + rng.normal(0, 0.05, (4, 6, 3))
    radius = rng.uniform(0.005, 0.01, 6)
    fused = (np.full((4, 6), 0.01), np.full((4, 6), -1, np.int64), np.zeros((4, 6, 3)), np.zeros((4, 6, 3)))
    apart = tuple(a.copy() for a in fused)
    pk.offer_primitive(*obj.sdf_spec(), centres, radius, 2, *fused)
    d, c, n = pk.query(*obj.sdf_spec(), centres.reshape(-1, 3))
    pk.offer(*apart, d.reshape(4, 6) - radius, np.full((4, 6), 2, np.int64), c.reshape(4, 6, 3), n.reshape(4, 6, 3))
    for x, y in zip(fused, apart):
        np.testing.assert_array_equal(x, y)


def test_other_shapes_have_no_spec():
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=1, radius=0.02)
    assert sdf_spec(make_object("mesh", {"vertices": m.vertices.tolist(), "faces": m.faces.tolist()})) is None
