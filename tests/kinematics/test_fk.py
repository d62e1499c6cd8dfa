import numpy as np
import pytest

from prehension.kinematics import anthropometry as A
from prehension.kinematics.fk import forward_kinematics, hand_center_pose, sensor_spheres, volume_poses
from prehension.kinematics.model import ModelError, build_model

H = 1.75
M = np.diag([1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def model():
    return build_model(H)


def pos(model, q, joint):
    return forward_kinematics(model, q).positions[model.joint(joint)]


def posture(model, **dofs):
    return model.posture_from({k: v for k, v in dofs.items()})


GH = np.array([0.0, -A.GLENOHUMERAL[1] * H, A.GLENOHUMERAL[2] * H])
ARM = (A.UPPER_ARM + A.FOREARM) * H


def test_rest_arm_hangs_straight(model):
    q = model.rest_posture()
    np.testing.assert_allclose(pos(model, q, "r_shoulder_flexion"), GH, atol=1e-12)
    np.testing.assert_allclose(pos(model, q, "r_wrist_flexion"), GH - [0, 0, ARM], atol=1e-12)


def test_shoulder_flexion_90_points_arm_forward(model):
    q = posture(model, r_shoulder_flexion=90)
    np.testing.assert_allclose(pos(model, q, "r_wrist_flexion"), GH + [ARM, 0, 0], atol=1e-12)


def test_shoulder_abduction_90_points_arm_outward(model):
    q = posture(model, r_shoulder_abduct=90, l_shoulder_abduct=90)
    np.testing.assert_allclose(pos(model, q, "r_wrist_flexion"), GH + [0, -ARM, 0], atol=1e-12)
    np.testing.assert_allclose(pos(model, q, "l_wrist_flexion"), M @ GH + [0, ARM, 0], atol=1e-12)


def test_elbow_flexion_and_internal_rotation(model):
    elbow = GH - [0, 0, A.UPPER_ARM * H]
    q = posture(model, r_elbow_flexion=90)
    np.testing.assert_allclose(pos(model, q, "r_wrist_flexion"), elbow + [A.FOREARM * H, 0, 0], atol=1e-12)
    q = posture(model, r_elbow_flexion=90, r_shoulder_twisting=90)  # forearm turns toward the belly
    np.testing.assert_allclose(pos(model, q, "r_wrist_flexion"), elbow + [0, A.FOREARM * H, 0], atol=1e-12)


def test_hand_center_axes_at_rest(model):
    T = hand_center_pose(model, model.rest_posture(), "right")
    x, y, z = T[:3, :3].T
    np.testing.assert_allclose(x, [0, 0, -1], atol=1e-12)  # along the straight fingers
    np.testing.assert_allclose(z, [0, 1, 0], atol=1e-12)  # out of the right palm, toward the body
    np.testing.assert_allclose(np.cross(x, y), z, atol=1e-12)
    # the palm surface is on the +Z side of the palm box, the fingers on +X of the wrist
    f = forward_kinematics(model, model.rest_posture())
    wrist = f.positions[model.joint("r_wrist_pivot")]
    tip = f.positions[model.joint("r_middle_tip")]
    assert np.dot(tip - wrist, x) > 0.9 * model.hand_length
    assert abs(np.dot(T[:3, 3] - wrist, z) - A.PALM_THICKNESS * model.hand_length / 2) < 1e-12


def test_hand_center_is_rigid_with_the_palm(model):
    rng = np.random.default_rng(1)
    lo, hi = model.dof_limits.T
    for q in rng.uniform(lo, hi, size=(20, model.n_dofs)):
        f = forward_kinematics(model, q)
        T = f.pose(model.hand_center_joint("right"))
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # X is the palm frame's finger direction: rotate the rest X by the wrist rotation
        wrist_r = f.rotations[model.joint("r_wrist_pivot")]
        np.testing.assert_allclose(R[:, 0], wrist_r @ [0, 0, -1], atol=1e-12)


def test_wrist_flexion_turns_fingers_toward_palm(model):
    T = hand_center_pose(model, posture(model, r_wrist_flexion=90), "right")
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0], atol=1e-12)


def test_finger_flexion_negative_closes_toward_palm(model):
    q = posture(model, r_index_fl1=-90)
    mcp = pos(model, q, "r_index_fl1")
    tip = pos(model, q, "r_index_tip")
    d = (tip - mcp) / np.linalg.norm(tip - mcp)
    np.testing.assert_allclose(d, [0, 1, 0], atol=1e-12)  # toward +Y: the right palm's side


def test_mirror_symmetry(model):
    rng = np.random.default_rng(7)
    lo, hi = model.dof_limits.T
    n = model.n_dofs // 2
    for _ in range(10):
        half = rng.uniform(lo[:n], hi[:n])
        q = np.concatenate([half, half])  # same values on both sides
        f = forward_kinematics(model, q)
        for j, name in enumerate(model.joint_names):
            if name.startswith("r_"):
                k = model.joint("l_" + name[2:])
                np.testing.assert_allclose(f.positions[k], M @ f.positions[j], atol=1e-12)
                np.testing.assert_allclose(f.rotations[k], M @ f.rotations[j] @ M, atol=1e-12)


def test_batch_equals_single_and_base_pose(model):
    rng = np.random.default_rng(3)
    lo, hi = model.dof_limits.T
    Q = rng.uniform(lo, hi, size=(4, 3, model.n_dofs))
    batch = forward_kinematics(model, Q)
    for idx in np.ndindex(4, 3):
        one = forward_kinematics(model, Q[idx])
        np.testing.assert_allclose(batch.positions[idx], one.positions, atol=1e-12)
    base = np.eye(4)
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # yaw 90
    base[:3, 3] = [1, 2, 0]
    moved = forward_kinematics(model, Q[0, 0], base)
    np.testing.assert_allclose(moved.positions, batch.positions[0, 0] @ base[:3, :3].T + base[:3, 3], atol=1e-12)


def test_sensors_and_volumes_follow_joints(model):
    q = posture(model, r_index_fl1=-45, r_index_fl2=-60, r_elbow_flexion=90)
    f = forward_kinematics(model, q)
    spheres = sensor_spheres(model, f)
    tip = spheres[model.sensor("r_index_tip")]
    tip_site = f.positions[model.joint("r_index_tip")]
    assert np.linalg.norm(tip[:3] - tip_site) == pytest.approx(tip[3])
    poses = volume_poses(model, f)
    forearm = [i for i, v in enumerate(model.volumes) if v.name == "r_forearm"][0]
    elbow = f.positions[model.joint("r_elbow_flexion")]
    wrist = f.positions[model.joint("r_wrist_flexion")]
    np.testing.assert_allclose(poses[forearm, :3, 3], (elbow + wrist) / 2, atol=1e-12)
    np.testing.assert_allclose(poses[forearm, :3, 2], (elbow - wrist) / np.linalg.norm(elbow - wrist), atol=1e-12)


def test_bad_postures_raise(model):
    with pytest.raises(ModelError):
        forward_kinematics(model, np.zeros(5))
    q = model.rest_posture()
    q[3] = np.nan
    with pytest.raises(ModelError):
        forward_kinematics(model, q)
