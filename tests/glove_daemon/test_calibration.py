"""Calibration: raw to degrees, tracker units and transform, TOML files, captures."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.glove_daemon import CalibrationError, profiles
from prehension.glove_daemon.calibration import (
    Calibration,
    PalmSample,
    angles_from_rotation,
    calibration_from_captures,
    default_calibration,
    format_calibration,
    load_calibration,
    rotation_from_angles,
    rotation_from_quaternion,
)
from prehension.glove_daemon.device_bytes import angles_to_quaternion
from prehension.kinematics.spatial import rpy_to_matrix


def test_default_maps_full_raw_scale_to_0_90():
    cal = default_calibration(profiles.FIVEDT16)
    raw = np.zeros(16)
    raw[[0, 1, 3, 4, 6, 7, 9, 10, 12, 13]] = [0, 4095, 2047.5, 1023.75, 0, 0, 0, 0, 0, 4095]
    raw[2] = 4095  # an abduction channel: not a flex value
    flex = cal.flexion(raw)
    assert flex.tolist() == pytest.approx([0, 90, 45, 22.5, 0, 0, 0, 0, 0, 90])


def test_open_closed_linear_clamped_and_inverted():
    cal = Calibration(channels=tuple(range(10)), open=[100] * 5 + [900] * 5, closed=[300] * 5 + [500] * 5)
    raw = np.array([100, 200, 300, 50, 1000, 900, 700, 500, 1000, 0], dtype=float)
    assert cal.flexion(raw).tolist() == pytest.approx([0, 45, 90, 0, 90, 0, 45, 90, 0, 90])


def test_5dt5_one_sensor_feeds_both_flex_values():
    cal = default_calibration(profiles.FIVEDT5)
    flex = cal.flexion(np.array([255, 0, 51, 102, 204, 90, 90]))
    assert flex.tolist() == pytest.approx([90, 90, 0, 0, 18, 18, 36, 36, 72, 72])


def test_frame_without_tracker_uses_fixed_pose():
    cal = Calibration(channels=tuple(range(10)), open=[0] * 10, closed=[1] * 10,
                      fixed_position=[0.1, 0.2, 0.3], fixed_angles=[10, 20, 30])
    values, tracked = cal.frame(np.full(10, 0.5), None)
    assert values.dtype == np.float32 and values.shape == (16,)
    assert tracked is False
    assert values.tolist() == pytest.approx([45] * 10 + [0.1, 0.2, 0.3, 10, 20, 30], rel=1e-6)


def test_rotations_round_trip():
    for angles in ([0, 0, 0], [30, -10, 20], [-170, 80, 179], [90, 0, -90]):
        rot = rotation_from_angles(*angles)
        assert np.allclose(rot @ rot.T, np.eye(3))
        assert angles_from_rotation(rot) == pytest.approx(angles, abs=1e-6)
        q = angles_to_quaternion(*angles)
        assert np.allclose(rotation_from_quaternion(*q), rot)


def test_angles_follow_the_system_convention():
    # the glove's (azimuth, elevation, roll) are the system's (yaw, pitch, roll)
    for angles in ([30, -10, 20], [-170, 80, 179]):
        assert np.array_equal(rotation_from_angles(*angles), rpy_to_matrix(angles[2], angles[1], angles[0]))
    # gimbal lock: roll 0, azimuth carries the rotation about Z
    rot = rotation_from_angles(50, 90, 20)
    azimuth, elevation, roll = angles_from_rotation(rot)
    assert roll == 0 and elevation == pytest.approx(90)
    assert np.allclose(rotation_from_angles(azimuth, elevation, roll), rot)


def test_zero_quaternion_is_the_identity():
    assert np.array_equal(rotation_from_quaternion(0, 0, 0, 0), np.eye(3))
    assert np.allclose(rotation_from_quaternion(2, 0, 0, 0), np.eye(3))  # normalised first


def test_tracker_inches_and_transform():
    # Tracker frame rotated 90 degrees about Z and offset 1 m along actor X.
    t = np.eye(4)
    t[:3, :3] = rotation_from_angles(90, 0, 0)
    t[:3, 3] = [1.0, 0.0, 0.0]
    cal = replace_unit(default_calibration(profiles.SIM, profiles.FASTRAK), t)
    palm = cal.palm(PalmSample(np.array([10.0, 0.0, 5.0]), rotation_from_angles(10, 20, 30)))
    assert palm[:3] == pytest.approx([1.0, 0.254, 0.127])
    assert palm[3:] == pytest.approx([100, 20, 30])


def replace_unit(cal, transform):
    from dataclasses import replace
    assert cal.tracker_unit == "inch"
    return replace(cal, tracker_to_actor=transform)


def test_toml_round_trip(tmp_path):
    t = np.eye(4)
    t[:3, :3] = rotation_from_angles(0, 0, 90)
    t[:3, 3] = [0.5, -0.25, 1.125]
    cal = Calibration(channels=(1, 2, 4, 5, 6, 7, 9, 10, 12, 13), open=np.arange(10) + 0.5, closed=np.arange(10) + 200,
                      tracker_unit="cm", tracker_to_actor=t, fixed_position=[0.3, -0.2, 1.0], fixed_angles=[5, 0, -5])
    path = tmp_path / "cal.toml"
    path.write_text(format_calibration(cal, "cyberglove:/dev/x"))
    back = load_calibration(path, profiles.CYBERGLOVE18)
    assert back.channels == cal.channels and back.tracker_unit == "cm"
    for name in ("open", "closed", "tracker_to_actor", "fixed_position", "fixed_angles"):
        assert np.array_equal(getattr(back, name), getattr(cal, name)), name


def test_partial_file_keeps_defaults(tmp_path):
    path = tmp_path / "cal.toml"
    path.write_text("[fixed_pose]\nposition = [0.1, 0.2, 0.3]\n")
    cal = load_calibration(path, profiles.FIVEDT16, profiles.FASTRAK)
    assert cal.tracker_unit == "inch" and cal.open.tolist() == [0] * 10 and cal.closed.tolist() == [4095] * 10
    assert cal.fixed_position.tolist() == [0.1, 0.2, 0.3]


@pytest.mark.parametrize("text, fragment", [
    ("[glove\n", "not valid TOML"),
    ("glove = 3\n", "must be a table"),
    ("[glove]\nopen = [1, 2]\n", "shape"),
    ("[glove]\nopen = ['a']\n", "list of numbers"),
    ("[glove]\nopen = [5, 5, 5, 5, 5, 5, 5, 5, 5, 5]\nclosed = [5, 6, 6, 6, 6, 6, 6, 6, 6, 6]\n", "equal"),
    ("[glove]\nchannels = [0, 1, 2, 3, 4, 5, 6, 7, 8, 99]\n", "channels"),
    ("[tracker]\nunit = 'furlong'\n", "tracker.unit"),
    ("[tracker]\ntransform = [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n", "rigid"),
    ("[fixed_pose]\nangles = [nan, 0, 0]\n", "finite"),
])
def test_bad_files_are_one_clear_error(tmp_path, text, fragment):
    path = tmp_path / "cal.toml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=fragment):
        load_calibration(path, profiles.FIVEDT16)


def test_missing_file():
    with pytest.raises(CalibrationError, match="cannot read"):
        load_calibration("/nonexistent/cal.toml", profiles.FIVEDT16)


def test_from_captures_uses_medians():
    base = default_calibration(profiles.FIVEDT16)
    rng = np.random.default_rng(0)
    open_raw = np.full((21, 16), 300.0) + rng.normal(0, 3, (21, 16))
    closed_raw = np.full((21, 16), 3500.0) + rng.normal(0, 3, (21, 16))
    open_raw[0] = 4000  # one outlier does not move a median
    cal = calibration_from_captures(base, open_raw, closed_raw)
    assert cal.open == pytest.approx([300] * 10, abs=3)
    assert cal.closed == pytest.approx([3500] * 10, abs=3)
    with pytest.raises(CalibrationError, match="no readings"):
        calibration_from_captures(base, np.empty((0, 16)), closed_raw)
    with pytest.raises(CalibrationError, match="equal"):
        calibration_from_captures(base, open_raw[:1] * 0 + 7, open_raw[:1] * 0 + 7)
