import numpy as np
import pytest

from prehension.kinematics.spatial import (
    matrix_to_quat,
    matrix_to_rpy,
    quat_to_matrix,
    rigid_matrix,
    rotation_angle_deg,
    rpy_to_matrix,
)


def test_rpy_is_z_y_x():
    np.testing.assert_allclose(rpy_to_matrix(0, 0, 90) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(rpy_to_matrix(0, 90, 0) @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(rpy_to_matrix(90, 0, 0) @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def test_quaternion_and_rpy_agree():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform([-180, -89, -180], [180, 89, 180], size=(50, 3)):
        R = rpy_to_matrix(*rpy)
        q = matrix_to_quat(R)
        np.testing.assert_allclose(quat_to_matrix(*q), R, atol=1e-12)
        np.testing.assert_allclose(matrix_to_rpy(R), rpy, atol=1e-9)
    # a known pair: 90 degrees about Z
    np.testing.assert_allclose(quat_to_matrix(np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)), rpy_to_matrix(0, 0, 90),
                               atol=1e-12)


def test_zero_quaternion_raises():
    with pytest.raises(ValueError):
        quat_to_matrix(0, 0, 0, 0)


def test_rotation_angle():
    assert rotation_angle_deg(np.eye(3), rpy_to_matrix(0, 0, 30)) == pytest.approx(30)


def test_gimbal_lock():
    roll, pitch, yaw = matrix_to_rpy(rpy_to_matrix(20, -90, 50))
    assert roll == 0 and pitch == pytest.approx(-90)
    np.testing.assert_allclose(rpy_to_matrix(roll, pitch, yaw), rpy_to_matrix(20, -90, 50), atol=1e-9)


def test_rigid_matrix():
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(10, 20, 30)
    T[:3, 3] = [1, 2, 3]
    out = rigid_matrix(T.tolist())
    assert out.dtype == np.float64 and out is not T
    np.testing.assert_allclose(out, T, atol=1e-15)
    sloppy = np.round(T, 4)  # hand-written: repaired, not refused
    R = rigid_matrix(sloppy)[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    for bad, message in (([[1, 0], [0, 1]], "4x4"), ("eye", "4x4"), (np.diag([1, 1, -1, 1]), "proper rotation")):
        with pytest.raises(ValueError, match=message):
            rigid_matrix(bad)
