from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from prehension.server.errors import ServerError
from prehension.server.grasp.quality import (
    DEFAULT_PATCH_RADIUS,
    MODELS,
    GraspQuality,
    GraspQualityError,
    contact_wrenches,
    friction_cone_edges,
    grasp_quality,
    hull_quality,
    linf_epsilon,
    tangent_frames,
)

R = 0.04          # sphere radius, metres
A = 0.03          # cube half-size, metres
ORIGIN = np.zeros(3)


def sphere_contacts(directions, radius=R, center=ORIGIN):
    """Points and outward normals on a sphere, one per direction (normalised)."""
    d = np.asarray(directions, float)
    d = d / np.linalg.norm(d, axis=1)[:, None]
    return center + radius * d, d


def equator(n=3, phase_deg=0.0):
    a = np.radians(phase_deg + 360.0 * np.arange(n) / n)
    return np.c_[np.cos(a), np.sin(a), np.zeros(n)]


def cube_contacts(half=A):
    """One contact at the centre of each face of an axis-aligned cube centred at 0."""
    normals = np.vstack([np.eye(3), -np.eye(3)])
    return half * normals, normals


def rotation(axis, angle_deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    t = math.radians(angle_deg)
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


# --- independent checks by linear programming (no Qhull involved) -----------------


def ray_extent(points, u):
    """(t, y): max t with t·u ∈ conv(points) by LP, and the LP's dual for the equalities.

    points (n, D), u (D,). The dual ``y`` of ``Σλ p − t u = 0`` is (up to sign) the normal
    of a hyperplane supporting conv(points) at the boundary point t·u.
    """
    n, dim = points.shape
    # variables: λ (n) ≥ 0, t free; maximise t subject to Σλ p − t u = 0, Σλ = 1
    c = np.r_[np.zeros(n), -1.0]
    a_eq = np.zeros((dim + 1, n + 1))
    a_eq[:dim, :n] = points.T
    a_eq[:dim, n] = -u
    a_eq[dim, :n] = 1.0
    b_eq = np.r_[np.zeros(dim), 1.0]
    res = linprog(c, A_eq=a_eq, b_eq=b_eq, bounds=[(0, None)] * n + [(None, None)], method="highs")
    assert res.status == 0, res.message
    return -res.fun, res.eqlin.marginals[:dim]


def support(points, u):
    return float((points @ u).max())


def reachable_by_positive_combination(points, target):
    """Is target in the cone spanned by points (λ ≥ 0)? LP feasibility."""
    n = points.shape[0]
    res = linprog(np.zeros(n), A_eq=points.T, b_eq=target, bounds=[(0, None)] * n, method="highs")
    return res.status == 0


def check_epsilon_independently(wrenches, epsilon, starts=25, seed=7):
    """ε is the in-radius of conv(wrenches), checked by LP alone (no Qhull).

    Lower bound: along every probed direction the hull reaches at least ε (LP ray
    extent). Upper bound: from each start direction, walk to the supporting hyperplane
    that the ray LP's dual gives at the boundary point, then along that hyperplane's
    normal, and so on; every such hyperplane's distance to the origin (its support
    value) bounds the in-radius from above, and the smallest one found must be ε.
    """
    rng = np.random.default_rng(seed)
    dirs = np.vstack([np.eye(6), -np.eye(6), rng.normal(size=(starts, 6))])
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    lower = np.inf
    upper = np.inf
    for u in dirs:
        for _ in range(12):
            t, y = ray_extent(wrenches, u)
            lower = min(lower, t)
            a = y if y @ u > 0 else -y
            a = a / np.linalg.norm(a)
            upper = min(upper, support(wrenches, a))
            if np.allclose(a, u, atol=1e-10):
                break
            u = a
    assert lower >= epsilon - 1e-8
    assert upper == pytest.approx(epsilon, rel=1e-7)


# --- friction cones -----------------------------------------------------------------


@pytest.mark.parametrize("mu", [0.0, 0.3, 0.5, 1.2])
@pytest.mark.parametrize("edges", [3, 8, 13])
def test_friction_cone_edges_lie_on_the_cone(mu, edges):
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(5, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    f = friction_cone_edges(normals, mu=mu, edges=edges)
    assert f.shape == (5, edges, 3)
    push = -normals[:, None, :]
    along = np.einsum("kej,kej->ke", f, np.broadcast_to(push, f.shape))
    np.testing.assert_allclose(along, 1.0, atol=1e-12)       # unit normal component
    angle = np.arccos(along / np.linalg.norm(f, axis=2))
    np.testing.assert_allclose(angle, math.atan(mu), atol=1e-7)
    if mu > 0:
        # tangential parts evenly spaced: consecutive ones differ by 2π/edges
        tang = f - push
        cosines = np.einsum("kej,kej->ke", tang, np.roll(tang, -1, axis=1)) / mu**2
        np.testing.assert_allclose(cosines, math.cos(2 * math.pi / edges), atol=1e-12)


def test_tangents_fix_the_phase_of_the_cone():
    normals = np.array([[0.0, 0.0, 1.0]])
    f = friction_cone_edges(normals, mu=0.5, edges=4, tangents=np.array([[1.0, 0.0, 0.3]]))
    np.testing.assert_allclose(f[0, 0], [0.5, 0.0, -1.0], atol=1e-12)


def test_wrench_rows_are_force_and_scaled_torque():
    points = np.array([[0.1, 0.2, 0.3], [0.0, -0.1, 0.05]])
    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    center = np.array([0.01, 0.02, -0.03])
    w = contact_wrenches(points, normals, center, 0.2, mu=0.4, edges=6)
    f = friction_cone_edges(normals, mu=0.4, edges=6)
    np.testing.assert_allclose(w[..., :3], f)
    for i in range(2):
        for j in range(6):
            np.testing.assert_allclose(w[i, j, 3:], np.cross(points[i] - center, f[i, j]) / 0.2, atol=1e-14)


def test_soft_primitives_carry_the_torsion_about_the_normal():
    points, normals = sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    w = contact_wrenches(points, normals, ORIGIN, R, mu=0.5, model="soft", torsion=0.004)
    assert w.shape == (2, 10, 6)
    # contact 0 pushes along −x; its torsion primitives are (−x, ±0.004·(−x)/R)
    np.testing.assert_allclose(w[0, 8], [-1, 0, 0, -0.004 / R, 0, 0], atol=1e-14)
    np.testing.assert_allclose(w[0, 9], [-1, 0, 0, 0.004 / R, 0, 0], atol=1e-14)
    default = contact_wrenches(points, normals, ORIGIN, R, mu=0.5, model="soft")
    np.testing.assert_allclose(default[0, 9, 3], DEFAULT_PATCH_RADIUS * 0.5 / R)


# --- the hull measure on polytopes known in closed form ----------------------------


def test_hull_quality_of_the_hypercube_and_cross_polytope():
    cube = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    eps, vol, reason = hull_quality(cube)
    assert eps == pytest.approx(1.0) and vol == pytest.approx(64.0) and reason == "force closure"
    cross = np.vstack([np.eye(6), -np.eye(6)])
    eps, vol, _ = hull_quality(cross)
    assert eps == pytest.approx(1 / math.sqrt(6))
    assert vol == pytest.approx(2**6 / math.factorial(6))
    eps, vol, reason = hull_quality(cube + 1.5)          # origin outside
    assert eps == 0.0 and vol == pytest.approx(64.0) and reason.startswith("not force closure")
    eps, vol, reason = hull_quality(cube + 1.0)          # origin on a vertex: not strictly inside
    assert eps == 0.0 and "not force closure" in reason


def test_hull_quality_of_a_flat_set_is_a_result():
    flat = np.random.default_rng(3).normal(size=(40, 6))
    flat[:, 5] = 0.0
    eps, vol, reason = hull_quality(flat)
    assert (eps, vol) == (0.0, 0.0) and "spans 5 of 6" in reason


# --- grasps worked out by hand -------------------------------------------------------


def test_two_opposing_hard_contacts_cannot_resist_torsion():
    """Torque about the contact line needs torsional friction: hard fingers have none."""
    points, normals = sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    q = grasp_quality(points, normals, ORIGIN, R)
    assert q == GraspQuality(0.0, 0.0, False, 2, "hard", 0.5, q.reason)
    assert "flat" in q.reason
    w = contact_wrenches(points, normals, ORIGIN, R).reshape(-1, 6)
    assert not reachable_by_positive_combination(w, np.array([0, 0, 0, 1.0, 0, 0]))
    assert reachable_by_positive_combination(w, np.array([0, 0, 0, 0, 1.0, 0]))


def test_two_opposing_soft_contacts_are_force_closure():
    points, normals = sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    q = grasp_quality(points, normals, ORIGIN, R, model="soft")
    assert q.force_closure and q.epsilon > 0 and q.volume > 0 and q.reason == "force closure"
    w = contact_wrenches(points, normals, ORIGIN, R, model="soft").reshape(-1, 6)
    check_epsilon_independently(w, q.epsilon)
    # the weakest direction is torsion about the line: ε can be no more than its support
    assert q.epsilon <= support(w, np.array([0, 0, 0, 1.0, 0, 0])) + 1e-9
    # without torsional friction the soft model degenerates to the hard one
    q0 = grasp_quality(points, normals, ORIGIN, R, model="soft", torsion=0.0)
    assert not q0.force_closure and q0.epsilon == 0.0


def test_more_torsional_friction_gives_a_larger_epsilon():
    points, normals = sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    eps = [grasp_quality(points, normals, ORIGIN, R, model="soft", torsion=g).epsilon
           for g in (0.001, 0.002, 0.005, 0.01)]
    assert all(b > a for a, b in zip(eps, eps[1:]))


def test_three_hard_contacts_on_the_equator_are_force_closure():
    """Worked out: the normals all meet at the centre, so every torque comes from
    friction. Equatorial tangential forces give torque about z in both senses,
    vertical friction forces give any torque about x and y with zero net force, and
    the equal squeeze (net force 0) lies strictly inside every cone: force closure
    at any μ > 0 — the vertical axis IS resisted."""
    points, normals = sphere_contacts(equator(3))
    q = grasp_quality(points, normals, ORIGIN, R, mu=0.5)
    assert q.force_closure and q.epsilon > 0
    w = contact_wrenches(points, normals, ORIGIN, R, mu=0.5).reshape(-1, 6)
    for axis in np.vstack([np.eye(6), -np.eye(6)]):
        assert reachable_by_positive_combination(w, axis)
    check_epsilon_independently(w, q.epsilon)
    # a fourth contact at the top adds wrenches to the union: ε cannot decrease
    points4, normals4 = sphere_contacts(np.vstack([equator(3), [[0, 0, 1]]]))
    q4 = grasp_quality(points4, normals4, ORIGIN, R, mu=0.5)
    assert q4.force_closure and q4.epsilon >= q.epsilon - 1e-9 and q4.volume > q.volume


def test_frictionless_contacts_on_a_sphere_are_never_closure():
    points, normals = sphere_contacts(np.vstack([equator(3), [[0, 0, 1]], [[0, 0, -1]]]))
    q = grasp_quality(points, normals, ORIGIN, R, mu=0.0)
    assert not q.force_closure and q.volume == 0.0 and "flat" in q.reason


@pytest.mark.parametrize("mu", [0.2, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("rho_over_a", [1.0, math.sqrt(3)])
def test_six_face_contacts_on_a_cube(mu, rho_over_a):
    """Analytic: the weakest wrench is a pure torque along (1, 1, 1)/√3. Each face
    contact resists it only by friction, with the torque component perpendicular to
    its own normal, |T⊥| = √(2/3); the cone edges (at 45° steps from the axes) contain
    that direction, so h(u) = μ (a/ρ) √(2/3) and the hull agrees."""
    points, normals = cube_contacts()
    rho = A * rho_over_a
    q = grasp_quality(points, normals, ORIGIN, rho, mu=mu)
    expected = mu / rho_over_a * math.sqrt(2.0 / 3.0)
    assert q.force_closure
    assert q.epsilon == pytest.approx(expected, rel=1e-9)
    w = contact_wrenches(points, normals, ORIGIN, rho, mu=mu).reshape(-1, 6)
    u = np.array([0, 0, 0, 1, 1, 1]) / math.sqrt(3)
    assert support(w, u) == pytest.approx(expected, rel=1e-9)
    assert ray_extent(w, u)[0] == pytest.approx(expected, rel=1e-7)
    check_epsilon_independently(w, q.epsilon)


def test_cube_soft_contacts_score_at_least_the_hard_ones():
    points, normals = cube_contacts()
    hard = grasp_quality(points, normals, ORIGIN, A * math.sqrt(3))
    soft = grasp_quality(points, normals, ORIGIN, A * math.sqrt(3), model="soft")
    assert soft.epsilon >= hard.epsilon - 1e-9 and soft.volume > hard.volume


# --- invariances -----------------------------------------------------------------


def random_grasp(k, seed):
    rng = np.random.default_rng(seed)
    points, normals = sphere_contacts(rng.normal(size=(k, 3)))
    return points, normals, rng


@pytest.mark.parametrize("model", MODELS)
def test_epsilon_is_invariant_to_moving_the_whole_grasp(model):
    points, normals, rng = random_grasp(5, seed=11)
    tangents = np.cross(normals, rng.normal(size=(5, 3)))
    base = grasp_quality(points, normals, ORIGIN, R, model=model, tangents=tangents)
    assert base.force_closure
    for trial in range(3):
        rot = rotation(rng.normal(size=3), rng.uniform(10, 170))
        shift = rng.normal(size=3)
        moved = grasp_quality(points @ rot.T + shift, normals @ rot.T, rot @ ORIGIN + shift, R,
                              model=model, tangents=tangents @ rot.T)
        assert moved.epsilon == pytest.approx(base.epsilon, rel=1e-9, abs=1e-12)
        assert moved.volume == pytest.approx(base.volume, rel=1e-9)
    # a pure translation keeps even the default tangent frames, so no tangents needed
    plain = grasp_quality(points, normals, ORIGIN, R, model=model)
    shifted = grasp_quality(points + [0.3, -1.0, 2.0], normals, np.array([0.3, -1.0, 2.0]), R, model=model)
    assert shifted.epsilon == pytest.approx(plain.epsilon, rel=1e-9)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("k, seed", [(3, 21), (5, 11), (8, 4)])
def test_random_grasps_agree_with_the_linear_programs(model, k, seed):
    points, normals, _ = random_grasp(k, seed)
    q = grasp_quality(points, normals, ORIGIN, R, mu=0.6, model=model)
    w = contact_wrenches(points, normals, ORIGIN, R, mu=0.6, model=model).reshape(-1, 6)
    assert q.force_closure           # these seeds are; the LP programs confirm the radius
    check_epsilon_independently(w, q.epsilon, starts=10)


def test_epsilon_does_not_depend_on_contact_order():
    points, normals, _ = random_grasp(6, seed=5)
    q = grasp_quality(points, normals, ORIGIN, R)
    perm = np.array([3, 0, 5, 1, 4, 2])
    qp = grasp_quality(points[perm], normals[perm], ORIGIN, R)
    assert qp.epsilon == pytest.approx(q.epsilon, rel=1e-9) and qp.volume == pytest.approx(q.volume, rel=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_a_repeated_contact_changes_nothing(model):
    """The L1 hull is of the union of primitives: a duplicate adds no new point."""
    points, normals, _ = random_grasp(4, seed=17)
    q = grasp_quality(points, normals, ORIGIN, R, model=model)
    qd = grasp_quality(np.vstack([points, points[1:2]]), np.vstack([normals, normals[1:2]]), ORIGIN, R, model=model)
    assert qd.contacts == 5
    assert qd.epsilon == pytest.approx(q.epsilon, rel=1e-8) and qd.volume == pytest.approx(q.volume, rel=1e-8)


@pytest.mark.parametrize("model", MODELS)
def test_more_friction_never_lowers_epsilon(model):
    """With an even number of edges every edge at μ is a convex combination of two
    opposite edges at μ' > μ (same contact, torque linear in force), so the hull
    only grows with μ."""
    for seed in (2, 9):
        points, normals, _ = random_grasp(4, seed)
        eps = [grasp_quality(points, normals, ORIGIN, R, mu=mu, model=model).epsilon
               for mu in (0.1, 0.3, 0.5, 0.8, 1.5)]
        assert all(b >= a - 1e-9 for a, b in zip(eps, eps[1:])), eps
        assert eps[-1] > eps[0]


def test_torque_scale_changes_the_measure_as_documented():
    """Torques are divided by ρ: doubling ρ halves every torque coordinate, so the
    torque-limited cube grasp's ε halves."""
    points, normals = cube_contacts()
    q1 = grasp_quality(points, normals, ORIGIN, A)
    q2 = grasp_quality(points, normals, ORIGIN, 2 * A)
    assert q2.epsilon == pytest.approx(q1.epsilon / 2, rel=1e-9)
    assert q2.volume == pytest.approx(q1.volume / 8, rel=1e-9)   # three torque axes halve


# --- L∞ --------------------------------------------------------------------------


def test_linf_epsilon_contains_the_l1_set():
    points, normals = sphere_contacts([[1, 0, 0], [-1, 0.2, 0.1]])
    q = grasp_quality(points, normals, ORIGIN, R, model="soft", linf=True)
    assert q.force_closure and q.epsilon_linf is not None and q.epsilon_linf >= q.epsilon
    # independent: the L∞ set's support is Σ_i max(0, max_j u·w_ij) ≥ ε∞ for every u
    w = contact_wrenches(points, normals, ORIGIN, R, model="soft")
    rng = np.random.default_rng(4)
    u = rng.normal(size=(400, 6))
    u /= np.linalg.norm(u, axis=1)[:, None]
    h = np.clip(np.einsum("kmd,nd->nkm", w, u).max(axis=2), 0, None).sum(axis=1)
    assert h.min() >= q.epsilon_linf - 1e-9
    # the L∞ set holds 0 and every sum of one primitive per contact; along the pure
    # torsion axis the two torsion primitives add up: ε∞ ≤ Σ_i max(0, γ/ρ · |d_i,x|)
    axis = np.array([0, 0, 0, 1.0, 0, 0])
    assert q.epsilon_linf <= np.clip((w @ axis).max(axis=1), 0, None).sum() + 1e-9
    assert grasp_quality(points, normals, ORIGIN, R).epsilon_linf is None


def test_linf_is_given_up_when_too_large_and_zero_without_closure():
    points, normals = sphere_contacts(equator(3))    # 9³ = 729 candidates > LINF_MAX_POINTS
    q = grasp_quality(points, normals, ORIGIN, R, linf=True)
    assert q.force_closure and q.epsilon_linf is None
    points, normals = cube_contacts()
    w = contact_wrenches(points, normals, ORIGIN, A)
    assert linf_epsilon(w[:2], max_points=10) is None
    pinch, pn = sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    assert grasp_quality(pinch, pn, ORIGIN, R, linf=True).epsilon_linf == 0.0


# --- degenerate inputs and broken contracts ---------------------------------------


def test_fewer_than_two_contacts_is_a_result():
    for k in (0, 1):
        points, normals = sphere_contacts(np.eye(3)[:k]) if k else (np.zeros((0, 3)), np.zeros((0, 3)))
        q = grasp_quality(points, normals, ORIGIN, R)
        assert (q.epsilon, q.volume, q.force_closure, q.contacts) == (0.0, 0.0, False, k)
        assert "at least 2" in q.reason


def test_contacts_at_one_point_or_on_a_line_are_flat():
    # all contacts at the same point: torques are a linear image of the forces
    normals = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    q = grasp_quality(np.zeros((4, 3)) + 0.02, normals, ORIGIN, R, mu=0.5)
    assert not q.force_closure and q.volume == 0.0 and "flat" in q.reason
    # colinear contacts pushing along their common line, frictionless
    points = np.array([[0.0, 0, 0.01], [0, 0, -0.01], [0, 0, 0.03]])
    normals = np.array([[0.0, 0, 1], [0, 0, -1], [0, 0, 1]])
    q = grasp_quality(points, normals, ORIGIN, R, mu=0.0)
    assert not q.force_closure and "spans" in q.reason


def test_origin_outside_a_full_dimensional_hull_reports_the_volume():
    # three contacts all pushing downward-ish from the top half: full-dimensional, no closure
    points, normals = sphere_contacts([[1, 0, 1], [-1, 1, 1], [-1, -1, 1]])
    q = grasp_quality(points, normals, ORIGIN, R, mu=0.3)
    assert not q.force_closure and q.epsilon == 0.0 and q.volume > 0
    assert q.reason.startswith("not force closure")
    # every edge pushes down (push z ≤ −1/√3 + 0.3·√(2/3) < 0): no lift is possible
    w = contact_wrenches(points, normals, ORIGIN, R, mu=0.3).reshape(-1, 6)
    assert not reachable_by_positive_combination(w, np.array([0, 0, 1.0, 0, 0, 0]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(points=np.zeros((2, 2))), "shape"),
    (dict(points=np.zeros(3)), "shape"),
    (dict(normals=np.ones((3, 3))), "rows"),
    (dict(normals=np.array([[1, 0, 0], [0, 0, 0.0]])), "zero length"),
    (dict(points=np.array([[0, 0, np.nan], [1, 0, 0]])), "NaN"),
    (dict(normals=np.array([[np.inf, 0, 0], [1, 0, 0]])), "NaN"),
    (dict(center=np.zeros(2)), "center"),
    (dict(center=np.array([0, np.nan, 0])), "center"),
    (dict(center="origin"), "numeric"),
    (dict(torque_scale=0.0), "torque_scale"),
    (dict(torque_scale=float("nan")), "torque_scale"),
    (dict(mu=-0.1), "mu"),
    (dict(mu=True), "mu"),
    (dict(edges=2), "edges"),
    (dict(edges=8.0), "edges"),
    (dict(model="sticky"), "model"),
    (dict(model="soft", torsion=-0.01), "torsion"),
    (dict(tangents=np.array([[-1.0, 0, 0], [0, 1, 0]])), "parallel"),
    (dict(tangents=np.zeros((1, 3))), "rows"),
])
def test_broken_contracts_raise_the_package_error(kwargs, match):
    args = dict(points=np.array([[R, 0, 0], [-R, 0, 0]]), normals=np.array([[1.0, 0, 0], [-1, 0, 0]]),
                center=ORIGIN, torque_scale=R)
    args.update(kwargs)
    with pytest.raises(GraspQualityError, match=match) as info:
        grasp_quality(args.pop("points"), args.pop("normals"), args.pop("center"), args.pop("torque_scale"), **args)
    assert isinstance(info.value, ServerError)


# --- result object -----------------------------------------------------------------


def test_result_is_frozen_deterministic_and_serialisable():
    points, normals = sphere_contacts(equator(3))
    a = grasp_quality(points, normals, ORIGIN, R, model="soft")
    b = grasp_quality(points.copy(), normals.copy(), ORIGIN.copy(), R, model="soft")
    assert a == b
    with pytest.raises(AttributeError):
        a.epsilon = 1.0  # type: ignore[misc]
    d = a.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert set(d) == {"epsilon", "volume", "force_closure", "contacts", "model", "mu", "reason", "epsilon_linf"}
    assert type(d["epsilon"]) is float and type(d["force_closure"]) is bool and type(d["contacts"]) is int


# --- properties over random grasps ---------------------------------------------------

def lp_force_closure(wrenches):
    """Force closure ⇔ the primitives' non-negative combinations reach ±e_i for all i
    (then the cone holds every wrench): 12 LPs, no Qhull."""
    return all(reachable_by_positive_combination(wrenches, e) for e in np.vstack([np.eye(6), -np.eye(6)]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    k=st.integers(2, 6),
    seed=st.integers(0, 2**32 - 1),
    mu=st.floats(0.05, 1.2),
    model=st.sampled_from(MODELS),
)
def test_force_closure_agrees_with_the_lp_test(k, seed, mu, model):
    rng = np.random.default_rng(seed)
    # contacts on the faces of a random box: normals need not pass through the centre
    half = rng.uniform(0.01, 0.05, size=3)
    axis = rng.integers(0, 3, size=k)
    sign = rng.choice([-1.0, 1.0], size=k)
    normals = np.zeros((k, 3))
    normals[np.arange(k), axis] = sign
    points = rng.uniform(-1, 1, size=(k, 3)) * half
    points[np.arange(k), axis] = sign * half[axis]
    rho = float(np.linalg.norm(half))
    q = grasp_quality(points, normals, ORIGIN, rho, mu=mu, model=model)
    assert 0.0 <= q.epsilon and q.volume >= 0.0 and q.force_closure == (q.epsilon > 0)
    # leave out grasps within numerical reach of the boundary, where either answer is right
    assume(q.epsilon == 0.0 or q.epsilon > 1e-6)
    w = contact_wrenches(points, normals, ORIGIN, rho, mu=mu, model=model).reshape(-1, 6)
    assert q.force_closure == lp_force_closure(w)


def test_epsilon_is_invariant_to_scaling_the_whole_grasp():
    """Forces have unit normal part and torques are over ρ: metres cancel."""
    points, normals, _ = random_grasp(5, seed=13)
    q = grasp_quality(points, normals, ORIGIN, R, model="soft", torsion=0.004)
    for s in (0.1, 7.0):
        qs = grasp_quality(s * points, normals, ORIGIN, s * R, model="soft", torsion=0.004 * s)
        assert qs.epsilon == pytest.approx(q.epsilon, rel=1e-9)
        assert qs.volume == pytest.approx(q.volume, rel=1e-9)


def test_default_tangent_frames_are_right_handed_and_orthonormal():
    d = np.random.default_rng(8).normal(size=(50, 3))
    d = np.vstack([d / np.linalg.norm(d, axis=1)[:, None], np.eye(3), -np.eye(3)])
    t1, t2 = tangent_frames(d)
    for a, b in ((t1, d), (t2, d), (t1, t2)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, b), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t1, axis=1), 1.0)
    np.testing.assert_allclose(np.cross(t1, t2), d, atol=1e-12)
