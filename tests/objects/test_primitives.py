"""Primitives, composites, the factory and its errors (meshes: test_objects_mesh.py).

Expected values are worked out by hand in each test's comments; the random checks use
properties any signed distance must have (p = closest + d·normal, |d(closest)| = 0,
|d(p)| ≤ |p − s| for every surface point s, sign = independent inside test).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prehension.objects import (
    Box,
    Composite,
    Cube,
    Cylinder,
    Frustum,
    ObjectError,
    Sphere,
    make_object,
)

SQ5 = math.sqrt(5.0)


def rotation(axis, angle_deg):
    axis = np.asarray(axis, dtype=float)
    axis /= np.linalg.norm(axis)
    a = math.radians(angle_deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def pose(axis=(0, 0, 1), angle=0.0, t=(0, 0, 0)):
    m = np.eye(4)
    m[:3, :3] = rotation(axis, angle)
    m[:3, 3] = t
    return m


def check(obj, points, distance, closest=None, normal=None):
    q = obj.query(np.array(points, dtype=float))
    np.testing.assert_allclose(q.distance, distance, atol=1e-12)
    if closest is not None:
        np.testing.assert_allclose(q.closest, closest, atol=1e-12)
    if normal is not None:
        np.testing.assert_allclose(q.normal, normal, atol=1e-12)
    return q


ALL_PRIMITIVES = [
    ("cube", {"size": 0.2}),
    ("box", {"extents": [0.2, 0.4, 0.6]}),
    ("sphere", {"radius": 0.1}),
    ("cylinder", {"radius": 0.1, "height": 0.4}),
    ("frustum", {"bottom_radius": 0.2, "top_radius": 0.1, "height": 0.2}),
    ("frustum", {"bottom_radius": 0.1, "top_radius": 0.0, "height": 0.2}),
    ("frustum", {"bottom_radius": 0.0, "top_radius": 0.08, "height": 0.1}),
]


def inside_reference(shape, params, p):
    """Independent inside test (local frame) for the primitives above."""
    if shape == "cube":
        return np.all(np.abs(p) < params["size"] / 2, axis=1)
    if shape == "box":
        return np.all(np.abs(p) < np.array(params["extents"]) / 2, axis=1)
    if shape == "sphere":
        return np.linalg.norm(p, axis=1) < params["radius"]
    r = np.hypot(p[:, 0], p[:, 1])
    if shape == "cylinder":
        return (r < params["radius"]) & (np.abs(p[:, 2]) < params["height"] / 2)
    h, r0, r1 = params["height"], params["bottom_radius"], params["top_radius"]
    t = (p[:, 2] + h / 2) / h
    return (t > 0) & (t < 1) & (r < r0 + (r1 - r0) * t)


# -- exact values by hand -------------------------------------------------------------------


def test_sphere_outside_inside_centre():
    s = Sphere(0.1)
    check(s, [[0.3, 0, 0], [0, -0.05, 0], [0, 0, 0.1]], [0.2, -0.05, 0.0],
          [[0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1]], [[1, 0, 0], [0, -1, 0], [0, 0, 1]])
    q = s.query([[0, 0, 0]])  # the centre: every direction is closest; any unit normal
    assert q.distance[0] == pytest.approx(-0.1)
    assert np.linalg.norm(q.normal[0]) == pytest.approx(1.0)
    np.testing.assert_allclose(q.closest[0], 0.1 * q.normal[0])


def test_box_faces_edges_corners_inside():
    b = Box([0.2, 0.4, 0.6])  # half extents 0.1, 0.2, 0.3
    # Face: straight out along +x.
    check(b, [[0.5, 0, 0]], [0.4], [[0.1, 0, 0]], [[1, 0, 0]])
    # Edge (x, y both past): offset (0.3, 0.4) → 0.5, normal (0.6, 0.8, 0).
    check(b, [[0.4, 0.6, 0.1]], [0.5], [[0.1, 0.2, 0.1]], [[0.6, 0.8, 0]])
    # Corner: offset (0.3, 0.4, 0.4) → sqrt(0.41).
    d = math.sqrt(0.41)
    check(b, [[-0.4, -0.6, 0.7]], [d], [[-0.1, -0.2, 0.3]], [[-0.3 / d, -0.4 / d, 0.4 / d]])
    # Inside: nearest face is x (0.05 away) for the first, z (0.05) for the second.
    check(b, [[0.05, 0, 0], [0, 0.1, -0.25]], [-0.05, -0.05], [[0.1, 0, 0], [0, 0.1, -0.3]],
          [[1, 0, 0], [0, 0, -1]])
    # Centre: the nearest faces are ±x at 0.1.
    q = check(b, [[0, 0, 0]], [-0.1])
    assert abs(q.normal[0, 0]) == pytest.approx(1.0)
    # On the surface and on an edge: distance 0.
    check(b, [[0.1, 0.05, 0.0], [0.1, 0.2, 0.0]], [0.0, 0.0])
    check(b, [[0.02, -0.2, 0.1], [0.0, 0.1, 0.3]], [0, 0], None, [[0, -1, 0], [0, 0, 1]])


def test_cube_equals_box():
    c, b = Cube(0.2), Box([0.2, 0.2, 0.2])
    pts = np.random.default_rng(1).normal(scale=0.2, size=(200, 3))
    qc, qb = c.query(pts), b.query(pts)
    np.testing.assert_allclose(qc.distance, qb.distance)
    np.testing.assert_allclose(qc.normal, qb.normal)
    assert c.to_params() == {"size": 0.2} and c.shape == "cube"


def test_cylinder_side_caps_rims_axis():
    c = Cylinder(0.1, 0.4)  # z in [-0.2, 0.2]
    check(c, [[0.3, 0, 0]], [0.2], [[0.1, 0, 0]], [[1, 0, 0]])
    # Side, off the x axis: r = 0.5 → 0.4, radial normal (0.6, 0.8, 0).
    check(c, [[0.3, 0.4, 0.1]], [0.4], [[0.06, 0.08, 0.1]], [[0.6, 0.8, 0]])
    # Above the top cap on the axis, below the bottom cap.
    check(c, [[0, 0, 0.5], [0.02, 0, -0.3]], [0.3, 0.1], [[0, 0, 0.2], [0.02, 0, -0.2]],
          [[0, 0, 1], [0, 0, -1]])
    # Beyond the top rim: offset (0.3, 0.4) in (r, z) → 0.5, normal (0.6, 0, 0.8).
    check(c, [[0.4, 0, 0.6]], [0.5], [[0.1, 0, 0.2]], [[0.6, 0, 0.8]])
    # Inside: on the axis at z = 0 the side is 0.1 away (cap 0.2); near the cap 0.05.
    q = check(c, [[0, 0, 0], [0, 0.01, 0.15]], [-0.1, -0.05])
    assert q.normal[0, 2] == 0 and np.linalg.norm(q.normal[0]) == pytest.approx(1.0)
    np.testing.assert_allclose(q.normal[1], [0, 0, 1])
    np.testing.assert_allclose(q.closest[1], [0, 0.01, 0.2])
    # On the rim itself; on the side and the cap the normal is the surface's.
    check(c, [[0, 0.1, -0.2]], [0.0], [[0, 0.1, -0.2]])
    check(c, [[0, -0.1, 0.05], [0.03, 0.04, 0.2]], [0, 0], None, [[0, -1, 0], [0, 0, 1]])


def test_frustum_side_caps_rims():
    f = Frustum(0.2, 0.1, 0.2)  # z in [-0.1, 0.1], r(z) = 0.15 − 0.5 z
    n_side = np.array([2.0, 1.0]) / SQ5  # outward normal of the side line in (r, z)
    # 0.05 out from the side's midpoint (r, z) = (0.15, 0).
    p = np.array([0.15, 0.0]) + 0.05 * n_side
    check(f, [[0, p[0], p[1]]], [0.05], [[0, 0.15, 0]], [[0, n_side[0], n_side[1]]])
    # Caps on the axis.
    check(f, [[0, 0, -0.3], [0, 0, 0.3]], [0.2, 0.2], [[0, 0, -0.1], [0, 0, 0.1]], [[0, 0, -1], [0, 0, 1]])
    # Bottom rim: direction (0.6, −0.8) lies between the cap normal and the side normal.
    check(f, [[0.23, 0, -0.14]], [0.05], [[0.2, 0, -0.1]], [[0.6, 0, -0.8]])
    # Top rim: direction (0.6, 0.8) lies between the side normal (26.6°) and +z.
    check(f, [[-0.13, 0, 0.14]], [0.05], [[-0.1, 0, 0.1]], [[-0.6, 0, 0.8]])
    # Inside near the top cap; inside near the side (0.02 in from the midpoint).
    check(f, [[0, 0, 0.05]], [-0.05], [[0, 0, 0.1]], [[0, 0, 1]])
    p = np.array([0.15, 0.0]) - 0.02 * n_side
    check(f, [[p[0], 0, p[1]]], [-0.02], [[0.15, 0, 0]], [[n_side[0], 0, n_side[1]]])
    assert f.radius_at(0.0) == pytest.approx(0.15)
    # Exactly on the surface the normal is the profile's: side, bottom cap, top cap.
    check(f, [[0, -0.15, 0], [0.1, 0, -0.1], [0, 0.05, 0.1]], [0, 0, 0], None,
          [[0, -n_side[0], n_side[1]], [0, 0, -1], [0, 0, 1]])


def test_cone_apex():
    c = Frustum(0.1, 0.0, 0.2)  # apex at z = 0.1
    check(c, [[0, 0, 0.3], [0, 0, -0.2]], [0.2, 0.1], [[0, 0, 0.1], [0, 0, -0.1]], [[0, 0, 1], [0, 0, -1]])
    # Side of the cone: normal (h, r0) / |.| = (2, 1)/√5 in (r, z); point 0.03 out from
    # the side's midpoint (0.05, 0).
    n = np.array([2.0, 1.0]) / SQ5
    p = np.array([0.05, 0.0]) + 0.03 * n
    check(c, [[p[0], 0, p[1]]], [0.03], [[0.05, 0, 0]], [[n[0], 0, n[1]]])
    assert c.local_mesh().is_watertight
    check(c, [[0.05, 0, 0]], [0.0], [[0.05, 0, 0]], [[n[0], 0, n[1]]])


# -- properties on random points ------------------------------------------------------------


@pytest.mark.parametrize("shape,params", ALL_PRIMITIVES)
def test_random_points_properties(shape, params):
    obj = make_object(shape, params)
    rng = np.random.default_rng(7)
    scale = obj.bounding_radius
    pts = np.concatenate([rng.normal(scale=scale, size=(400, 3)), rng.uniform(-scale, scale, size=(400, 3))])
    q = obj.query(pts)
    # Unit, and p = closest + d · normal (the normal is the SDF gradient).
    np.testing.assert_allclose(np.linalg.norm(q.normal, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(q.closest + q.distance[:, None] * q.normal, pts, atol=1e-12)
    # Closest points lie on the surface.
    np.testing.assert_allclose(obj.query(q.closest).distance, 0.0, atol=1e-12)
    # Sign agrees with an independent inside test (skip points within 1e-9 of the surface).
    clear = np.abs(q.distance) > 1e-9
    np.testing.assert_array_equal((q.distance < 0)[clear], inside_reference(shape, params, pts)[clear])
    # No surface point is nearer than |d|: the tessellation's vertices lie on the surface.
    surface = obj.local_mesh().vertices
    nearest = np.min(np.linalg.norm(pts[:, None, :] - surface[None], axis=2), axis=1)
    assert np.all(np.abs(q.distance) <= nearest + 1e-12)


@pytest.mark.parametrize("shape,params", ALL_PRIMITIVES)
def test_posed_object_agrees_with_local_frame(shape, params):
    local = make_object(shape, params)
    m = pose((1, 2, 3), 37.0, (0.5, -0.2, 1.1))
    posed = make_object(shape, params, m)
    pts = np.random.default_rng(3).normal(scale=0.2, size=(100, 3))
    world = pts @ m[:3, :3].T + m[:3, 3]
    a, b = local.query(pts), posed.query(world)
    np.testing.assert_allclose(b.distance, a.distance, atol=1e-12)
    np.testing.assert_allclose(b.closest, a.closest @ m[:3, :3].T + m[:3, 3], atol=1e-12)
    np.testing.assert_allclose(b.normal, a.normal @ m[:3, :3].T, atol=1e-12)
    np.testing.assert_allclose(posed.center, m[:3, 3])
    # Moving the object again changes the answer accordingly.
    posed.pose = np.eye(4)
    np.testing.assert_allclose(posed.query(pts).distance, a.distance, atol=1e-12)


@pytest.mark.parametrize("shape,params", ALL_PRIMITIVES)
def test_tessellation_is_closed_and_close_to_the_shape(shape, params):
    obj = make_object(shape, params, pose((0, 1, 0), 30, (1, 2, 3)))
    m = obj.mesh()
    assert m.is_watertight
    # Mesh vertices lie on the analytic surface (world frame, pose applied).
    np.testing.assert_allclose(obj.signed_distance(m.vertices), 0.0, atol=1e-12)
    assert np.all(np.linalg.norm(m.vertices - obj.center, axis=1) <= obj.bounding_radius + 1e-12)


def test_measures():
    assert np.allclose(Box([0.1, 0.2, 0.3]).extents, [0.1, 0.2, 0.3])
    c = Cylinder(0.05, 0.3)
    assert np.allclose(c.extents, [0.1, 0.1, 0.3]) and c.radius == 0.05 and c.height == 0.3
    assert c.bounding_radius == pytest.approx(math.hypot(0.05, 0.15))
    f = Frustum(0.03, 0.05, 0.1)
    assert np.allclose(f.extents, [0.1, 0.1, 0.1]) and f.bounding_radius == pytest.approx(math.hypot(0.05, 0.05))
    assert Sphere(0.2).bounding_radius == 0.2


def test_contacts_is_distance_below_radius():
    s = Sphere(0.1)
    centres = [[0.105, 0, 0], [0.12, 0, 0], [0, 0, 0]]
    np.testing.assert_array_equal(s.contacts(centres, 0.01), [True, False, True])
    np.testing.assert_array_equal(s.contacts(centres, [0.001, 0.03, 0.0]), [False, True, True])
    with pytest.raises(ObjectError, match="radii"):
        s.contacts(centres, [0.01, 0.02])


def test_empty_batch():
    square = {"vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0]], "faces": [[0, 1, 2]]}
    for shape, params in ALL_PRIMITIVES + [("composite", HEAD), ("mesh", square)]:
        q = make_object(shape, params).query(np.zeros((0, 3)))
        assert q.distance.shape == (0,) and q.closest.shape == (0, 3) and q.normal.shape == (0, 3)


# -- composite ------------------------------------------------------------------------------

HEAD = {
    "parts": [
        {"shape": "sphere", "params": {"radius": 0.1}, "pose": pose(t=(0, 0, 0.25)).tolist()},
        {"shape": "cylinder", "params": {"radius": 0.05, "height": 0.2}},
    ]
}


def test_composite_union_head_and_neck():
    head = make_object("composite", HEAD)
    # Above the head: sphere part, 0.1 out; beside the neck: cylinder part, 0.15 out;
    # inside the head's centre: −0.1 (sphere), inside the neck: −0.05 (cylinder side).
    q = check(head, [[0, 0, 0.45], [0.2, 0, -0.05], [0, 0, 0.25], [0, 0, 0]], [0.1, 0.15, -0.1, -0.05])
    np.testing.assert_array_equal(q.part, [0, 1, 0, 1])
    np.testing.assert_allclose(q.closest[:2], [[0, 0, 0.35], [0.05, 0, -0.05]], atol=1e-12)
    # Union: min over parts for random points; part picks the argmin.
    pts = np.random.default_rng(5).normal(scale=0.2, size=(300, 3))
    parts = head.parts
    dists = np.stack([p.query(pts).distance for p in parts])
    q = head.query(pts)
    np.testing.assert_allclose(q.distance, dists.min(axis=0))
    np.testing.assert_array_equal(q.part, dists.argmin(axis=0))
    assert np.allclose(head.extents, [0.2, 0.2, 0.45]) and np.allclose(head.center, [0, 0, 0.125])
    assert np.all(np.linalg.norm(head.mesh().vertices - head.center, axis=1) <= head.bounding_radius + 1e-12)


def test_composite_pose_moves_parts():
    m = pose((1, 0, 0), 90, (1, 0, 0))
    head = make_object("composite", HEAD, m)
    # The head's centre (local (0, 0, 0.25)) is now at (1, −0.25, 0).
    np.testing.assert_allclose(head.parts[0].center, [1, -0.25, 0], atol=1e-12)
    check(head, [[1, -0.45, 0]], [0.1], [[1, -0.35, 0]], [[0, -1, 0]])
    head.pose = np.eye(4)
    np.testing.assert_allclose(head.parts[0].center, [0, 0, 0.25], atol=1e-12)
    np.testing.assert_allclose(head.part_local_poses[0], pose(t=(0, 0, 0.25)))


def test_composite_faces_and_visibility():
    head = make_object("composite", {"parts": [
        {"shape": "box", "params": {"extents": [0.1, 0.1, 0.1]}},
        {"shape": "sphere", "params": {"radius": 0.05}, "pose": pose(t=(0.3, 0, 0)).tolist()}]})
    parts = head.face_parts()
    assert (parts == 0).sum() == 6 and len(parts) == len(head.face_centers()) == len(head.face_normals())
    vis = head.visible_faces([0, 0, 5])
    np.testing.assert_array_equal(vis[:6], [False, False, False, False, True, False])
    assert 0.3 < vis[6:].mean() < 0.6  # about half a sphere faces a far viewpoint


# -- visibility ----------------------------------------------------------------------------


def test_box_faces_and_visibility():
    b = Box([0.2, 0.4, 0.6])
    np.testing.assert_allclose(b.face_centers(), [[0.1, 0, 0], [-0.1, 0, 0], [0, 0.2, 0], [0, -0.2, 0],
                                                  [0, 0, 0.3], [0, 0, -0.3]])
    np.testing.assert_allclose(b.face_normals(), np.repeat(np.eye(3), 2, axis=0) * [[1], [-1], [1], [-1], [1], [-1]])
    np.testing.assert_array_equal(b.visible_faces([1, 0, 0]), [True, False, False, False, False, False])
    np.testing.assert_array_equal(b.visible_faces([1, -1, 1]), [True, False, False, True, True, False])
    assert not b.visible_faces([0, 0, 0]).any()  # from inside a convex solid nothing faces you
    # Edge-on: the viewpoint in the plane of the +y face sees +x only.
    np.testing.assert_array_equal(b.visible_faces([1, 0.2, 0]), [True, False, False, False, False, False])
    np.testing.assert_allclose(b.face_extents()[0], [0.4, 0.6])
    # Rotated 90° about z: local +x now faces world +y.
    r = Box([0.2, 0.4, 0.6], pose((0, 0, 1), 90, (1, 1, 0)))
    np.testing.assert_array_equal(r.visible_faces([1, 5, 0]), [True, False, False, False, False, False])
    np.testing.assert_allclose(r.face_centers()[0], [1, 1.1, 0], atol=1e-12)
    np.testing.assert_allclose(r.face_normals()[0], [0, 1, 0], atol=1e-12)


@pytest.mark.parametrize("shape,params", ALL_PRIMITIVES[2:])
def test_round_shapes_visibility_is_back_face(shape, params):
    obj = make_object(shape, params, pose(t=(0.2, 0, 0)))
    v = np.array([0.2, 0, 3.0])
    vis = obj.visible_faces(v)
    expected = np.einsum("ij,ij->i", v - obj.face_centers(), obj.face_normals()) > 0
    np.testing.assert_array_equal(vis, expected)
    assert vis.any() and not vis.all()
    assert not obj.visible_faces(obj.center).any()


# -- wire form -------------------------------------------------------------------------------


@pytest.mark.parametrize("shape,params", ALL_PRIMITIVES + [("composite", HEAD)])
def test_describe_round_trip(shape, params):
    obj = make_object(shape, params, pose((0, 1, 1), 20, (0.1, 0.2, 0.3)))
    d = json.loads(json.dumps(obj.describe()))  # plain JSON-able values
    assert d["shape"] == shape and d["params"] == obj.to_params()
    again = make_object(**d)
    pts = np.random.default_rng(0).normal(scale=0.3, size=(50, 3))
    np.testing.assert_allclose(again.query(pts).distance, obj.query(pts).distance, atol=1e-12)


# -- bad input -------------------------------------------------------------------------------

BAD = [
    ("teapot", {"size": 1}, "unknown shape"),
    (3, {"size": 1}, "shape must be a string"),
    ("cube", [0.1], "must be a mapping"),
    ("cube", {}, "missing"),
    ("cube", {"size": 0.1, "radius": 2}, "unknown key"),
    ("cube", {"size": -0.1}, "> 0"),
    ("cube", {"size": 0}, "> 0"),
    ("cube", {"size": float("nan")}, "finite"),
    ("cube", {"size": float("inf")}, "finite"),
    ("cube", {"size": "0.1"}, "must be a number"),
    ("cube", {"size": True}, "must be a number"),
    ("box", {"extents": [0.1, 0.2]}, "list of 3"),
    ("box", {"extents": "abc"}, "list of 3"),
    ("box", {"extents": [0.1, -0.2, 0.3]}, "> 0"),
    ("box", {"extents": [0.1, None, 0.3]}, "must be a number"),
    ("sphere", {"radius": -1}, "> 0"),
    ("cylinder", {"radius": 0.1}, "missing"),
    ("cylinder", {"radius": 0.1, "height": float("nan")}, "finite"),
    ("frustum", {"bottom_radius": 0, "top_radius": 0, "height": 0.1}, "both be 0"),
    ("frustum", {"bottom_radius": -0.1, "top_radius": 0.1, "height": 0.1}, ">= 0"),
    ("frustum", {"bottom_radius": 0.1, "top_radius": 0.1, "height": 0}, "> 0"),
    ("composite", {"parts": []}, "non-empty"),
    ("composite", {"parts": [{"shape": "sphere", "params": {"radius": -1}}]}, "part 0"),
    ("composite", {"parts": [{"params": {"radius": 1}}]}, "part 0"),
    ("composite", {"parts": [{"shape": "sphere", "params": {"radius": 1}, "pose": [[1, 0], [0, 1]]}]}, "4x4"),
    ("composite", {"parts": [{"shape": "sphere", "params": {"radius": 1}, "colour": "red"}]}, "unknown key"),
]


@pytest.mark.parametrize("shape,params,message", BAD)
def test_bad_params_raise_object_error(shape, params, message):
    with pytest.raises(ObjectError, match=message) as info:
        make_object(shape, params)
    assert type(info.value) is ObjectError  # the objects package's one root


@pytest.mark.parametrize("bad_pose,message", [
    ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], "4x4"),
    (np.diag([2.0, 2.0, 2.0, 1.0]), "proper rotation"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "proper rotation"),
    ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "last row"),
    ([[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "non-finite"),
    ("identity", "4x4"),
])
def test_bad_pose(bad_pose, message):
    with pytest.raises(ObjectError, match=message):
        make_object("sphere", {"radius": 0.1}, bad_pose)
    s = Sphere(0.1)
    with pytest.raises(ObjectError):
        s.pose = bad_pose
    np.testing.assert_allclose(s.pose, np.eye(4))  # unchanged after a refused move


@pytest.mark.parametrize("points", [[1, 2, 3], [[1, 2]], [[1, 2, float("nan")]], "abc", [[1, 2, None]]])
def test_bad_points(points):
    for shape, params in ALL_PRIMITIVES[:1] + [("composite", HEAD)]:
        with pytest.raises(ObjectError):
            make_object(shape, params).query(points)
    with pytest.raises(ObjectError):
        Box([1, 1, 1]).visible_faces([0, float("inf"), 0])


def test_constructors_validate_too():
    for build in (lambda: Sphere(-1), lambda: Cube(float("nan")), lambda: Box([1, 2]), lambda: Cylinder(0.1, 0),
                  lambda: Frustum(0, 0, 1), lambda: Sphere(0.1, np.diag([1, 1, 2, 1]))):
        with pytest.raises(ObjectError):
            build()


def test_classes_are_what_make_object_returns():
    assert type(make_object("cube", {"size": 1})) is Cube
    assert type(make_object("composite", HEAD)) is Composite


# -- random shapes (hypothesis): thin discs, needles, cones, flat boxes ----------------------

lengths = st.floats(min_value=1e-3, max_value=0.5)


@st.composite
def primitive_specs(draw):
    kind = draw(st.sampled_from(["box", "sphere", "cylinder", "frustum"]))
    if kind == "box":
        return kind, {"extents": [draw(lengths), draw(lengths), draw(lengths)]}
    if kind == "sphere":
        return kind, {"radius": draw(lengths)}
    if kind == "cylinder":
        return kind, {"radius": draw(lengths), "height": draw(lengths)}
    r0 = draw(st.one_of(st.just(0.0), lengths))
    r1 = draw(lengths) if r0 == 0.0 else draw(st.one_of(st.just(0.0), lengths))
    return kind, {"bottom_radius": r0, "top_radius": r1, "height": draw(lengths)}


@settings(max_examples=60, deadline=None)
@given(primitive_specs(), st.integers(0, 2**32 - 1))
def test_random_shapes_sdf_properties(spec, seed):
    shape, params = spec
    obj = make_object(shape, params)
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=obj.bounding_radius, size=(64, 3))
    q = obj.query(pts)
    np.testing.assert_allclose(np.linalg.norm(q.normal, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(q.closest + q.distance[:, None] * q.normal, pts, atol=1e-12)
    np.testing.assert_allclose(obj.query(q.closest).distance, 0.0, atol=1e-12)
    clear = np.abs(q.distance) > 1e-9
    np.testing.assert_array_equal((q.distance < 0)[clear], inside_reference(shape, params, pts)[clear])
    surface = obj.local_mesh().vertices
    nearest = np.min(np.linalg.norm(pts[:, None, :] - surface[None], axis=2), axis=1)
    assert np.all(np.abs(q.distance) <= nearest + 1e-12)
