import numpy as np
import pytest

from prehension.kinematics.fk import hand_center_pose
from prehension.kinematics.spatial import rotation_angle_deg
from prehension.server.ik import ArmIK, IKError, arm_chain, pose_from


@pytest.fixture(scope="module")
def ik(model):
    return ArmIK(model, "right")


def random_targets(model, n, seed=0, side="right"):
    rng = np.random.default_rng(seed)
    arm = arm_chain(model, side).dofs
    lo, hi = model.dof_limits[arm].T
    Q = np.zeros((n, model.n_dofs))
    Q[:, arm] = rng.uniform(lo, hi, size=(n, len(arm)))
    return hand_center_pose(model, Q, side)


def check(model, result, target, side="right"):
    """Verify a result independently of its own fields: FK of its posture, limits."""
    reached = hand_center_pose(model, result.posture, side)
    assert model.within_limits(result.posture)
    err_p = np.linalg.norm(reached[:3, 3] - target[:3, 3])
    err_o = rotation_angle_deg(reached[:3, :3], target[:3, :3])
    np.testing.assert_allclose(reached, result.hand_center, atol=1e-9)
    assert err_p == pytest.approx(result.position_error, abs=1e-9)
    return err_p, err_o


def test_easy_target_from_natural_posture(model, ik):
    target = hand_center_pose(model, model.natural_posture(), "right")
    result = ik.solve(target)
    assert result.success and result.reason == "converged"
    err_p, err_o = check(model, result, target)
    assert err_p <= 1e-3 and err_o <= 1.0


def test_random_targets_converge_within_limits(model, ik):
    targets = random_targets(model, 60, seed=11)
    results = [ik.solve(T) for T in targets]
    for T, r in zip(targets, results):
        err_p, err_o = check(model, r, T)
        if r.success:
            assert err_p <= 1e-3 and err_o <= 1.0
    assert sum(r.success for r in results) >= 59


def test_only_the_sides_arm_moves(model, ik):
    start = model.natural_posture()
    start[model.dof("r_index_fl1")] = -30
    result = ik.solve(random_targets(model, 1, seed=3)[0], start)
    changed = np.flatnonzero(result.posture != start)
    assert set(changed) <= set(arm_chain(model, "right").dofs)


def test_unreachable_target_reports_closest_posture(model, ik):
    target = pose_from([3.0, -0.2, 1.4])
    result = ik.solve(target)
    assert not result.success and result.reason in ("unreachable", "iteration_limit")
    check(model, result, target)
    shoulder = np.array([0.0, -0.2135, 1.409])
    reach = np.linalg.norm(result.hand_center[:3, 3] - shoulder)
    # the closest posture stretches the arm toward the target
    assert result.position_error < np.linalg.norm(target[:3, 3] - shoulder) - 0.5
    assert reach > 0.55


def test_limits_never_violated_even_for_wild_targets(model, ik):
    rng = np.random.default_rng(5)
    for _ in range(20):
        R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        R *= np.sign(np.linalg.det(R))
        target = pose_from(rng.uniform([-1, -1.5, 0], [1.5, 1, 2.5]), R)
        assert model.within_limits(ik.solve(target).posture)


def test_warm_start_takes_fewer_iterations(model, ik):
    targets = random_targets(model, 10, seed=21)
    cold = [ik.solve(T) for T in targets]
    moved = targets.copy()
    moved[:, :3, 3] += [0.005, 0.0, -0.003]
    warm = [ik.solve(T, c.posture) for T, c in zip(moved, cold) if c.success]
    assert all(w.success for w in warm)
    assert np.median([w.iterations for w in warm]) < np.median([c.iterations for c in cold])
    assert np.median([w.iterations for w in warm]) <= 5


def test_batch_equals_one_by_one(model, ik):
    targets = random_targets(model, 12, seed=8)
    batch = ik.solve_batch(targets)
    for T, b in zip(targets, batch):
        one = ik.solve(T)
        np.testing.assert_array_equal(one.posture, b.posture)
        assert (one.success, one.reason, one.iterations) == (b.success, b.reason, b.iterations)


def test_position_only_mode(model):
    ik = ArmIK(model, "right", orientation_weight=0.0)
    target = pose_from([0.35, -0.3, 1.0])
    result = ik.solve(target)
    assert result.success
    assert np.linalg.norm(result.hand_center[:3, 3] - target[:3, 3]) <= 1e-3


def test_left_side_mirrors_right(model):
    M = np.diag([1.0, -1.0, 1.0, 1.0])
    target = random_targets(model, 1, seed=4)[0]
    right = ArmIK(model, "right").solve(target)
    left = ArmIK(model, "left").solve(M @ target @ M)
    assert right.success and left.success
    check(model, left, M @ target @ M, side="left")


@pytest.mark.parametrize("bad", [np.full((4, 4), np.nan), np.eye(3), np.zeros((2, 4, 4))])
def test_bad_targets_raise(ik, bad):
    with pytest.raises(IKError):
        ik.solve(bad)


def test_non_rotation_target_raises(ik):
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(IKError):
        ik.solve(T)


def test_bad_initial_posture_raises(ik):
    with pytest.raises(IKError):
        ik.solve(np.eye(4), np.zeros(5))
    with pytest.raises(IKError):
        ArmIK(ik.model, "right", orientation_weight=2.0)


def test_track_follows_a_moving_target_without_restarts(model, ik):
    """A glove's path: each frame warm-starts from the last; every frame converges, and
    the arm moves a little per frame (no jump to another configuration)."""
    q = model.natural_posture()
    start = hand_center_pose(model, q, "right")
    arm = arm_chain(model, "right").dofs
    for k in range(40):
        target = start.copy()
        target[:3, 3] += [0.004 * k, 0.002 * k, -0.001 * k]  # 16 cm over 40 frames
        r = ik.track(target, q)
        assert r.success, (k, r.reason, r.position_error)
        check(model, r, target)
        assert np.abs(r.posture[arm] - q[arm]).max() < 10.0  # degrees per frame
        q = r.posture


def test_track_of_an_unreachable_target_is_one_try(model, ik):
    q = model.natural_posture()
    far = pose_from([1.5, -0.2, 1.0])
    tracked = ik.track(far, q)
    solved = ik.solve(far, q)
    assert not tracked.success and not solved.success
    assert tracked.iterations <= ik.max_iterations  # one try; solve tried all restarts
    assert solved.iterations > ik.max_iterations
    assert model.within_limits(tracked.posture)


@pytest.mark.parametrize("bad", [np.full((4, 4), np.nan), np.zeros((3, 3)), np.diag([2.0, 1, 1, 1])])
def test_track_rejects_bad_targets(model, ik, bad):
    with pytest.raises(IKError):
        ik.track(bad, model.natural_posture())
    with pytest.raises(IKError):
        ik.track(np.eye(4), np.zeros(3))


def test_track_is_a_solve_without_restarts(model):
    no_restarts = ArmIK(model, "right", restarts=0)
    tracker = ArmIK(model, "right")
    q = model.natural_posture()
    for T in random_targets(model, 20, seed=5):
        a, b = tracker.track(T, q), no_restarts.solve(T, q)
        np.testing.assert_array_equal(a.posture, b.posture)
        assert (a.success, a.reason, a.iterations) == (b.success, b.reason, b.iterations)
        assert a.position_error == b.position_error
        assert a.orientation_error_deg == pytest.approx(b.orientation_error_deg)
        np.testing.assert_array_equal(a.hand_center, b.hand_center)
