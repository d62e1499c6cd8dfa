"""Triangle-mesh objects: exactness of the accelerated query against brute force, signs,
files in every supported format written by the test, bad meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from prehension.objects import Box, MeshObject, ObjectError, Sphere, make_object


def brute_force_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Unsigned distance by trimesh's own point–triangle routine over every triangle."""
    tri = mesh.triangles
    out = np.empty(len(points))
    for i, p in enumerate(points):
        c = trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), axis=0))
        out[i] = np.linalg.norm(c - p, axis=1).min()
    return out


def torus_sdf(points, major, minor):
    q = np.hypot(points[:, 0], points[:, 1]) - major
    return np.hypot(q, points[:, 2]) - minor


@pytest.fixture(scope="module")
def torus():
    mesh = trimesh.creation.torus(0.05, 0.015, major_sections=40, minor_sections=24)
    return mesh, make_object("mesh", {"vertices": mesh.vertices.tolist(), "faces": mesh.faces.tolist()})


def sample_points(mesh, rng, scales, per_scale=40):
    out = []
    for s in scales:
        v = mesh.vertices[rng.integers(0, len(mesh.vertices), per_scale)]
        out.append(v + rng.normal(scale=s, size=(per_scale, 3)))
    return np.concatenate(out)


def test_distance_exact_against_brute_force(torus):
    mesh, obj = torus
    rng = np.random.default_rng(11)
    pts = sample_points(mesh, rng, [0.0005, 0.003, 0.01, 0.05, 0.3])
    pts = np.concatenate([pts, [[0, 0, 0], [0.05, 0, 0], [3.0, -2.0, 1.0]]])  # hole centre, ring core, far
    q = obj.query(pts)
    np.testing.assert_allclose(np.abs(q.distance), brute_force_distance(mesh, pts), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - q.closest, axis=1), np.abs(q.distance), atol=1e-12)
    np.testing.assert_allclose(obj.query(q.closest).distance, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q.normal, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(q.closest + q.distance[:, None] * q.normal, pts, atol=1e-12)
    # The reported face holds the closest point.
    face_d = brute_force_distance(trimesh.Trimesh(mesh.triangles[q.face].reshape(-1, 3),
                                                  np.arange(3 * len(q.face)).reshape(-1, 3), process=False), q.closest)
    assert face_d.max() < 1e-12


def test_sign_inside_outside_closed_mesh(torus):
    mesh, obj = torus
    assert obj.is_closed
    rng = np.random.default_rng(2)
    pts = rng.uniform([-0.07, -0.07, -0.02], [0.07, 0.07, 0.02], size=(3000, 3))
    analytic = torus_sdf(pts, 0.05, 0.015)
    # The tessellation lies within ~0.6 mm of the analytic torus; judge points clear of it.
    clear = np.abs(analytic) > 1e-3
    q = obj.query(pts)
    np.testing.assert_array_equal(np.sign(q.distance[clear]), np.sign(analytic[clear]))
    assert (analytic[clear] < 0).sum() > 100  # the test sees many inside points
    np.testing.assert_allclose(q.distance, analytic, atol=1e-3)


def test_mixed_triangle_sizes_stay_exact():
    # A box whose top face is split into many small triangles beside 10 large ones: the
    # sampling must cover the big triangles finely enough for the proof to stay valid.
    box = trimesh.creation.box(extents=[0.3, 0.2, 0.1])
    top = np.flatnonzero(box.face_normals[:, 2] > 0.5)
    v, f = trimesh.remesh.subdivide(box.vertices, box.faces, face_index=top)
    for _ in range(4):
        top = np.flatnonzero(trimesh.Trimesh(v, f, process=False).face_normals[:, 2] > 0.5)
        v, f = trimesh.remesh.subdivide(v, f, face_index=top)
    mesh = trimesh.Trimesh(v, f, process=False)
    obj = MeshObject(mesh)
    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.3, 0.3, size=(300, 3))
    np.testing.assert_allclose(np.abs(obj.signed_distance(pts)), brute_force_distance(mesh, pts), atol=1e-12)


def test_box_mesh_matches_box_primitive():
    m = trimesh.creation.box(extents=[0.1, 0.2, 0.3])
    obj, ref = MeshObject(m), Box([0.1, 0.2, 0.3])
    pts = np.random.default_rng(0).normal(scale=0.2, size=(500, 3))
    a, b = obj.query(pts), ref.query(pts)
    np.testing.assert_allclose(a.distance, b.distance, atol=1e-12)
    np.testing.assert_allclose(a.closest, b.closest, atol=1e-12)
    off = np.abs(b.distance) > 1e-6
    np.testing.assert_allclose(a.normal[off], b.normal[off], atol=1e-9)


def test_sphere_mesh_matches_sphere_within_tessellation():
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    # Largest gap between the sphere and the polyhedron: radius minus the nearest face plane.
    gap = 0.1 - np.abs(np.einsum("ij,ij->i", m.face_normals, m.triangles_center)).min()
    obj, ref = MeshObject(m), Sphere(0.1)
    pts = np.random.default_rng(1).normal(scale=0.1, size=(1000, 3))
    a, b = obj.query(pts), ref.query(pts)
    assert np.abs(a.distance - b.distance).max() <= gap + 1e-12
    assert gap < 1e-3
    far = np.abs(b.distance) > 2 * gap
    np.testing.assert_array_equal(np.sign(a.distance[far]), np.sign(b.distance[far]))
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a.normal, b.normal)[far], -1, 1))).max() < 10


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb"])
def test_mesh_files_round_trip(tmp_path, suffix):
    src = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    src.apply_translation([0.01, 0.0, 0.02])
    path = tmp_path / f"ball{suffix}"
    src.export(path)
    obj = make_object("mesh", {"path": str(path)})
    assert obj.is_closed and obj.face_count == len(src.faces)
    ref = MeshObject(src)
    pts = np.random.default_rng(3).normal(scale=0.06, size=(200, 3))
    np.testing.assert_allclose(obj.signed_distance(pts), ref.signed_distance(pts), atol=1e-7)  # f4 in STL/GLB
    d = json.loads(json.dumps(obj.describe()))
    assert d["params"] == {"path": str(path)}
    np.testing.assert_allclose(make_object(**d).signed_distance(pts), obj.signed_distance(pts))


def test_inside_out_mesh_is_turned_outward():
    m = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    flipped = trimesh.Trimesh(m.vertices, m.faces[:, ::-1], process=False)
    assert flipped.volume < 0
    obj = MeshObject(flipped)
    np.testing.assert_allclose(obj.signed_distance([[0, 0, 0], [0.1, 0, 0]]), [-0.05, 0.05], atol=1e-12)


def test_open_mesh_sign_is_side_of_nearest_face():
    # A unit square in z = 0 wound counter-clockwise seen from +z: its normals face +z.
    square = {"vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], "faces": [[0, 1, 2], [0, 2, 3]]}
    obj = make_object("mesh", square)
    assert not obj.is_closed
    q = obj.query([[0.5, 0.5, 0.2], [0.5, 0.5, -0.2], [2, 0.5, 0]])
    np.testing.assert_allclose(q.distance, [0.2, -0.2, 1.0], atol=1e-12)
    np.testing.assert_allclose(q.normal[:2], [[0, 0, 1], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(q.closest[2], [1, 0.5, 0], atol=1e-12)


def test_tiny_mesh_tetrahedron():
    tet = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
           "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}
    obj = make_object("mesh", tet)
    assert obj.is_closed
    # Vertex region beyond the origin corner; the face x + y + z = 1 from outside; inside.
    q = obj.query([[-1, -1, -1], [1, 1, 1], [0.1, 0.1, 0.1]])
    np.testing.assert_allclose(q.distance, [np.sqrt(3), 2 / np.sqrt(3), -0.1], atol=1e-12)
    np.testing.assert_allclose(q.closest[:2], [[0, 0, 0], [1 / 3, 1 / 3, 1 / 3]], atol=1e-12)


def test_posed_mesh_and_cheap_moves(torus):
    mesh, _ = torus
    obj = MeshObject(mesh)
    pts = np.random.default_rng(9).normal(scale=0.05, size=(100, 3))
    local = obj.query(pts)
    m = trimesh.transformations.rotation_matrix(0.7, [1, 1, 0])
    m[:3, 3] = [0.3, -0.1, 0.9]
    acceleration = obj._proximity
    obj.pose = m
    assert obj._proximity is acceleration  # moving re-uses the precomputed structure
    world = obj.query(pts @ m[:3, :3].T + m[:3, 3])
    np.testing.assert_allclose(world.distance, local.distance, atol=1e-12)
    np.testing.assert_allclose(world.closest, local.closest @ m[:3, :3].T + m[:3, 3], atol=1e-12)
    np.testing.assert_allclose(world.normal, local.normal @ m[:3, :3].T, atol=1e-12)
    np.testing.assert_allclose(obj.mesh().vertices, trimesh.transform_points(obj.local_mesh().vertices, m))


def test_measures_and_oriented_bounds():
    m = trimesh.creation.box(extents=[0.1, 0.2, 0.4])
    r = trimesh.transformations.rotation_matrix(0.5, [0, 0, 1])
    m.apply_transform(r)  # the box is rotated inside the file's frame
    obj = MeshObject(m, trimesh.transformations.translation_matrix([1, 2, 3]))
    to_world, extents = obj.oriented_bounds()
    np.testing.assert_allclose(np.sort(extents), [0.1, 0.2, 0.4], atol=1e-9)
    np.testing.assert_allclose(to_world[:3, 3], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(obj.center, [1, 2, 3], atol=1e-12)
    assert obj.bounding_radius == pytest.approx(np.linalg.norm([0.05, 0.1, 0.2]))
    # The local AABB of the box turned by 0.5 rad about z: 0.1 cos + 0.2 sin, 0.1 sin + 0.2 cos.
    c, s = np.cos(0.5), np.sin(0.5)
    np.testing.assert_allclose(obj.extents, [0.1 * c + 0.2 * s, 0.1 * s + 0.2 * c, 0.4], atol=1e-12)


def test_mesh_visibility_is_back_face():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    obj = MeshObject(m)
    vis = obj.visible_faces([0, 0, 1])
    np.testing.assert_array_equal(vis, np.einsum("ij,ij->i", [0, 0, 1] - m.triangles_center, m.face_normals) > 0)
    assert 0.3 < vis.mean() < 0.6


def test_mesh_occlusion_by_itself():
    # Two cubes in one mesh on the x axis; seen from +x the far cube's +x face is
    # front-facing but hidden behind the near cube.
    far = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    near = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    near.apply_translation([0.3, 0, 0])
    both = trimesh.util.concatenate([far, near])
    obj = MeshObject(both)
    plus_x = both.face_normals[:, 0] > 0.9
    in_far = np.arange(len(both.faces)) < len(far.faces)
    viewpoint = [1.0, 0.01, 0.02]
    front = obj.visible_faces(viewpoint)
    np.testing.assert_array_equal(front, plus_x)
    seen = obj.visible_faces(viewpoint, occlusion=True)
    np.testing.assert_array_equal(seen, plus_x & ~in_far)
    # From high above the gap, the tops and the two faces facing each other across the
    # gap are front-facing, and nothing hides them.
    above = obj.visible_faces([0.15, 0, 2])
    inner = (plus_x & in_far) | ((both.face_normals[:, 0] < -0.9) & ~in_far)
    np.testing.assert_array_equal(above, (both.face_normals[:, 2] > 0.9) | inner)
    np.testing.assert_array_equal(obj.visible_faces([0.15, 0, 2], occlusion=True), above)
    # Posed: the same scene rotated and moved, viewpoint moved with it.
    m = trimesh.transformations.rotation_matrix(1.0, [0, 1, 1])
    m[:3, 3] = [2, 3, 4]
    obj.pose = m
    np.testing.assert_array_equal(obj.visible_faces(trimesh.transform_points([viewpoint], m)[0], occlusion=True),
                                  plus_x & ~in_far)


def test_torus_occlusion_subset_of_front(torus):
    mesh, obj = torus
    front = obj.visible_faces([1.0, 0, 0])
    seen = obj.visible_faces([1.0, 0, 0], occlusion=True)
    assert np.all(seen <= front) and 0 < seen.sum() < front.sum()  # the far ring is partly hidden
    np.testing.assert_array_equal(obj.visible_faces([0, 0, 1.0], occlusion=True), obj.visible_faces([0, 0, 1.0]))


def write(tmp_path, name, content: bytes):
    p = tmp_path / name
    p.write_bytes(content)
    return str(p)


@pytest.mark.parametrize("make_params,message", [
    (lambda tmp: {"path": str(tmp / "missing.obj")}, "not found"),
    (lambda tmp: {"path": str(tmp)}, "not found"),
    (lambda tmp: {"path": 42}, "file path"),
    (lambda tmp: {"path": write(tmp, "empty.obj", b"")}, "no|cannot"),
    (lambda tmp: {"path": write(tmp, "junk.stl", b"solid x\nthis is not an stl\n")}, "no|cannot"),
    (lambda tmp: {"path": write(tmp, "junk.ply", b"\x00\x01garbage" * 20)}, "no|cannot"),
    (lambda tmp: {"path": write(tmp, "junk.glb", b"glTF\x02\x00\x00\x00garbage")}, "no|cannot"),
    (lambda tmp: {"path": write(tmp, "flat.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")}, "degenerate|no"),
    (lambda tmp: {"path": "x.obj", "vertices": [[0, 0, 0]]}, "unknown key"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 3]]}, "out of range"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, -1]]}, "out of range"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 1.5]]}, "integer"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, float("nan")], [0, 1, 0]], "faces": [[0, 1, 2]]}, "non-finite"),
    (lambda tmp: {"vertices": [[0, 0], [1, 0], [0, 1]], "faces": [[0, 1, 2]]}, "shape"),
    (lambda tmp: {"vertices": [], "faces": []}, "shape"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": "abc"}, "faces"),
    (lambda tmp: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}, "missing"),
])
def test_bad_meshes(tmp_path, make_params, message):
    with pytest.raises(ObjectError, match=message):
        make_object("mesh", make_params(tmp_path))
