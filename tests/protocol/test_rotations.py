import math

import pytest

from prehension.protocol.rotations import POSE_TOLERANCE, rigid_pose, rows_to_rpy, rpy_to_rows


def _apply(r, v):
    return [sum(r[i][k] * v[k] for k in range(3)) for i in range(3)]


def test_rpy_is_z_y_x():
    assert _apply(rpy_to_rows(0, 0, 90), [1, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-12)
    assert _apply(rpy_to_rows(0, 90, 0), [1, 0, 0]) == pytest.approx([0, 0, -1], abs=1e-12)
    assert _apply(rpy_to_rows(90, 0, 0), [0, 1, 0]) == pytest.approx([0, 0, 1], abs=1e-12)
    # R = Rz Ry Rx: roll first, then pitch, then yaw
    r = rpy_to_rows(90, 0, 90)
    assert _apply(r, [0, 1, 0]) == pytest.approx([0, 0, 1], abs=1e-12)


@pytest.mark.parametrize("rpy", [(0, 0, 0), (30, -10, 20), (-170, 80, 179), (90, 0, -90), (10, -89.9, 5)])
def test_rpy_round_trip(rpy):
    assert rows_to_rpy(rpy_to_rows(*rpy)) == pytest.approx(rpy, abs=1e-6)


def test_gimbal_lock_puts_the_rotation_in_yaw():
    roll, pitch, yaw = rows_to_rpy(rpy_to_rows(20, 90, 50))
    assert roll == 0 and pitch == pytest.approx(90)
    back = rpy_to_rows(roll, pitch, yaw)
    for row, want in zip(back, rpy_to_rows(20, 90, 50)):
        assert row == pytest.approx(want, abs=1e-9)


def test_rigid_pose_repairs_within_tolerance():
    c = 0.7071  # 4-decimal cos 45°
    pose = rigid_pose([[c, -c, 0, 1], [c, c, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]])
    r = [row[:3] for row in pose[:3]]
    for i in range(3):
        for j in range(3):
            assert sum(r[i][k] * r[j][k] for k in range(3)) == pytest.approx(float(i == j), abs=1e-12)
    assert [row[3] for row in pose] == [1, 2, 3, 1.0]
    exact = [[1.0, 0.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    assert rigid_pose(exact) == tuple(tuple(row) for row in exact)


@pytest.mark.parametrize("m,message", [
    ([[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]], "proper rotation"),
    ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], "proper rotation"),
    ([[1 + 2 * POSE_TOLERANCE, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "proper rotation"),
    ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "last row"),
    ([[1, 0, 0, math.nan], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "non-finite"),
    ([[math.nan, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "non-finite"),
])
def test_rigid_pose_refuses(m, message):
    with pytest.raises(ValueError, match=message):
        rigid_pose(m)
