import numpy as np
import pytest

from prehension.kinematics import anthropometry as A
from prehension.kinematics.model import ARM_DOFS, HAND_DOFS, LIMITS_DEG, ModelError, build_model, dof_names_for


def test_dof_names_and_counts(model):
    assert len(ARM_DOFS) == 11 and len(HAND_DOFS) == 23
    assert list(model.dof_names) == dof_names_for()
    assert model.n_dofs == 68
    assert "r_index_fl1" in model.dof_names and "l_thumb_twist" in model.dof_names


def test_table3_finger_limits(model):
    for side in "rl":
        for finger in ("index", "middle", "ring", "pinky"):
            assert tuple(model.dof_limits[model.dof(f"{side}_{finger}_fl1")]) == (-110, 30)
            assert tuple(model.dof_limits[model.dof(f"{side}_{finger}_fl2")]) == (-110, 0)
            assert tuple(model.dof_limits[model.dof(f"{side}_{finger}_fl3")]) == (-90, 0)
        assert tuple(model.dof_limits[model.dof(f"{side}_thumb_fl1")]) == (-35, 10)
        assert tuple(model.dof_limits[model.dof(f"{side}_thumb_fl2")]) == (-60, 0)
        assert tuple(model.dof_limits[model.dof(f"{side}_thumb_fl3")]) == (-90, 0)


def test_every_dof_has_a_range_containing_rest(model):
    assert set(LIMITS_DEG) == set(ARM_DOFS) | set(HAND_DOFS)
    lo, hi = model.dof_limits.T
    assert np.all(lo < hi)
    assert model.within_limits(model.rest_posture())
    assert model.within_limits(model.natural_posture())


def test_clamp_and_within_limits(model):
    q = model.rest_posture()
    q[model.dof("r_elbow_flexion")] = 500
    assert not model.within_limits(q)
    clamped = model.clamp(q)
    assert clamped[model.dof("r_elbow_flexion")] == 145
    assert model.within_limits(clamped)


def test_segments_scale_with_height():
    small, tall = build_model(1.5), build_model(2.0)
    assert tall.hand_length == pytest.approx(2.0 * A.HAND_LENGTH_PER_HEIGHT)
    np.testing.assert_allclose(tall.joint_offset * 1.5, small.joint_offset * 2.0, atol=1e-12)
    np.testing.assert_allclose(tall.sensor_radius * 1.5, small.sensor_radius * 2.0)


def test_hand_length_scales_only_the_hand():
    a, b = build_model(1.75, 0.18), build_model(1.75, 0.20)
    ja, jb = a.joint("r_elbow_flexion"), a.joint("r_index_fl2")
    np.testing.assert_allclose(a.joint_offset[ja], b.joint_offset[ja])
    np.testing.assert_allclose(a.joint_offset[jb] / 0.18, b.joint_offset[jb] / 0.20)


@pytest.mark.parametrize("height,hand", [(-1, None), (0, None), (float("nan"), None), (9, None), (1.75, 0.01),
                                         (1.75, float("inf"))])
def test_bad_sizes_raise(height, hand):
    with pytest.raises(ModelError):
        build_model(height, hand)


def test_unknown_names_raise(model):
    with pytest.raises(ModelError):
        model.dof("r_index_fl9")
    with pytest.raises(ModelError):
        model.arm_dofs("middle")


def test_sensors_on_every_finger_segment(model):
    for side in "rl":
        for finger in ("index", "middle", "ring", "pinky", "thumb"):
            names = [s for s in model.sensor_names if s.startswith(f"{side}_{finger}_")]
            assert len(names) == 6, names
        assert f"{side}_hand_center" in model.sensor_names
        assert sum(s.startswith(f"{side}_palm_") for s in model.sensor_names) == 6
    assert np.all(model.sensor_radius > 0.004) and np.all(model.sensor_radius < 0.015)


def test_sensor_blocking_chain(model):
    # A middle-phalanx sensor is moved by fl2, pivot and fl1 (and the arm), not fl3.
    s = model.sensor("r_index_middle_mid")
    moved_by = {model.dof_names[d] for d in model.dof_ancestors(model.sensor_joint[s])}
    assert {"r_index_fl2", "r_index_pivot", "r_index_fl1"} <= moved_by
    assert "r_index_fl3" not in moved_by


def test_thumb_twist_coupling(model):
    q = model.rest_posture()
    q[model.dof("r_thumb_pivot")] = -60
    coupled = model.apply_couplings(q)
    assert coupled[model.dof("r_thumb_twist")] == pytest.approx(-30)
    assert q[model.dof("r_thumb_twist")] == 0  # input untouched


def test_volumes_cover_body_parts(model):
    names = {v.name for v in model.volumes}
    assert {"torso", "head", "neck", "r_upper_arm", "l_upper_arm", "r_forearm", "l_forearm", "r_palm",
            "l_palm"} <= names
