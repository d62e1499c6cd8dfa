"""Object query speed: 40 sphere-sensor centres per call, as in one finger-closing step.

Prints, per shape, the median time of one ``query`` (signed distance + closest point +
normal) for 40 points near the surface; for a 10,000-face mesh the precomputation time and
the query time by distance from the surface; and, as a peer, trimesh.proximity
(closest_point + signed_distance, which use rtree) on the same points, with the ratio and
the peer's largest deviation from our exact distances.

    .venv/bin/python benchmarks/objects.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from prehension.objects import MeshObject, make_object  # noqa: E402

N_POINTS = 40


def median_time(fn, repeats: int) -> float:
    """Median wall time of fn() in seconds over `repeats` runs (after one warm-up)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def near_surface_points(obj, rng, spread: float) -> np.ndarray:
    """40 points scattered `spread` (metres, normal sd) around random surface points."""
    surface = obj.mesh().vertices
    base = surface[rng.integers(0, len(surface), N_POINTS)]
    return np.asarray(base + rng.normal(scale=spread, size=(N_POINTS, 3)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300, help="timed runs per figure (median)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    pose = trimesh.transformations.rotation_matrix(0.4, [1, 2, 3])
    pose[:3, 3] = [0.4, 0.1, 0.9]

    print(f"per-shape query, {N_POINTS} points within ~5 mm of the surface, posed object (median of {args.repeats})")
    shapes = [
        ("cube", {"size": 0.05}),
        ("box", {"extents": [0.04, 0.06, 0.1]}),
        ("sphere", {"radius": 0.04}),
        ("cylinder", {"radius": 0.03, "height": 0.12}),
        ("frustum", {"bottom_radius": 0.04, "top_radius": 0.02, "height": 0.1}),
        ("frustum (cone)", {"bottom_radius": 0.04, "top_radius": 0.0, "height": 0.1}),
        ("composite (sphere+cylinder)", {"parts": [
            {"shape": "sphere", "params": {"radius": 0.1},
             "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.25], [0, 0, 0, 1]]},
            {"shape": "cylinder", "params": {"radius": 0.05, "height": 0.2}}]}),
    ]
    for label, params in shapes:
        shape = label.split(" ")[0]
        obj = make_object(shape, params, pose)
        pts = near_surface_points(obj, rng, 0.005)
        t = median_time(lambda: obj.query(pts), args.repeats)
        print(f"  {label:30s} {t * 1e6:8.1f} us")

    # A 10,000-face closed, non-convex mesh (a torus: hole and saddle regions).
    mesh = trimesh.creation.torus(0.05, 0.015, major_sections=100, minor_sections=50)
    builds = []
    for _ in range(5):
        t0 = time.perf_counter()
        obj = MeshObject(mesh, pose)
        builds.append(time.perf_counter() - t0)
    print(f"\nmesh: torus, {obj.face_count} faces, {obj._proximity.sample_count} samples")
    print(f"  precomputation (MeshObject construction, median of 5) {statistics.median(builds) * 1e3:8.1f} ms")
    print(f"  {'points spread':>14s} {'ours us':>9s} {'peer us':>10s} {'peer/ours':>9s} {'peer max |err| m':>17s}")
    for spread in (0.0005, 0.003, 0.01, 0.05):
        pts = near_surface_points(obj, rng, spread)
        ours = median_time(lambda: obj.query(pts), args.repeats)
        local = obj.to_local(pts)  # the peer works on the untransformed trimesh

        def peer():
            trimesh.proximity.closest_point(mesh, local)
            return trimesh.proximity.signed_distance(mesh, local)

        peer_t = median_time(peer, max(5, args.repeats // 30))
        peer_err = np.abs(np.abs(peer()) - np.abs(obj.signed_distance(pts))).max()
        print(f"  {spread * 1e3:11.1f} mm {ours * 1e6:9.1f} {peer_t * 1e6:10.1f} {peer_t / ours:9.1f} {peer_err:17.2e}")

    viewpoint = obj.center + pose[:3, :3] @ np.array([0.5, 0.0, 0.1])
    back = median_time(lambda: obj.visible_faces(viewpoint), max(5, args.repeats // 10))
    occluded = median_time(lambda: obj.visible_faces(viewpoint, occlusion=True), 5)
    print(f"  visible_faces: back-face {back * 1e3:.2f} ms, with self-occlusion rays {occluded * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
