"""The model message's optional kinematic tree: all keys or none, one rejection per rule."""

from __future__ import annotations

import numpy as np
import pytest

from prehension import protocol
from prehension.protocol.codec import pack_map
from prehension.protocol.model import TREE_KEYS
from tests.support import samples


def tree_model(**overrides) -> protocol.Model:
    """samples.model() (3 DOFs, 3 joints in a chain, 2 sensors on the last) with a
    kinematic tree: the third DOF turns the first joint."""
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, -0.1]
    rot = np.stack([np.eye(3)] * 3)
    rot[2] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    fields = dict(joint_offsets=[[0, -0.2, 1.4], [0, 0, -0.3], [0, 0, -0.25]],
                  joint_axes=[[0, -1, 0], [1, 0, 0], [0, -1, 0]], joint_rotations=rot,
                  joint_dof=[2, 0, 1],
                  sensor_offsets=[[0, 0, -0.05], [0.01, 0, -0.08]], sensor_radii=[0.01, 0.02],
                  volumes=[protocol.BodyVolume("forearm", "cylinder", {"radius": 0.03, "height": 0.25}, 1, pose),
                           protocol.BodyVolume("torso", "box", {"extents": [0.3, 0.2, 0.5]}, -1, np.eye(4))],
                  hand_length=0.19)
    fields.update(overrides)
    return samples.model(**fields)


def redecode(msg, **changes):
    wire = msg.to_wire()
    for key, value in changes.items():
        if value is None:
            del wire[key]
        else:
            wire[key] = value
    return protocol.decode([msg.topic.encode(), pack_map(wire)])


def test_round_trip_with_the_tree():
    m = tree_model()
    frames = protocol.encode(m)
    back = protocol.decode(frames)
    assert back == m and back.has_tree and protocol.encode(back) == frames
    assert back.joint_rotations.shape == (3, 3, 3) and back.joint_rotations.dtype == np.float32
    assert not back.joint_offsets.flags.writeable and not back.volumes[0].pose.flags.writeable
    assert back.joint_dof == (2, 0, 1) and back.hand_length == 0.19
    assert back.volumes[0].params == {"radius": 0.03, "height": 0.25} and back.volumes[1].joint == -1
    with pytest.raises(TypeError):
        back.volumes[0].params["radius"] = 1.0


def test_without_the_tree_nothing_is_added():
    m = samples.model()
    assert not m.has_tree and all(getattr(m, k) is None for k in TREE_KEYS)
    assert not set(TREE_KEYS) & set(m.to_wire())
    assert list(tree_model().to_wire())[:11] == list(m.to_wire())  # the tree keys come after
    assert redecode(tree_model(), **{k: None for k in TREE_KEYS}) == m


@pytest.mark.parametrize("key", TREE_KEYS)
def test_the_tree_keys_come_together(key):
    with pytest.raises(protocol.ValidationError) as info:
        redecode(tree_model(), **{key: None})
    assert info.value.field == key and info.value.reason == "missing_key"


def _f4(a) -> bytes:
    return np.asarray(a, "<f4").tobytes()


@pytest.mark.parametrize("changes,field", [
    (dict(joint_offsets=_f4(np.zeros((2, 3)))), "joint_offsets"),  # k = 3
    (dict(joint_offsets=_f4([[0, 0, np.nan]] * 3)), "joint_offsets"),
    (dict(joint_axes=_f4([[0, 0, 1]] * 2)), "joint_axes"),
    (dict(joint_axes=_f4([[0, 0, 2], [1, 0, 0], [0, 1, 0]])), "joint_axes"),  # not unit
    (dict(joint_rotations=_f4(np.zeros((3, 3, 3)))), "joint_rotations"),  # not rotations
    (dict(joint_rotations=_f4(np.stack([np.diag([1, 1, -1])] * 3))), "joint_rotations"),  # a mirror
    (dict(joint_rotations=_f4(np.eye(3))), "joint_rotations"),  # one matrix for 3 joints
    (dict(joint_dof=[0, 1]), "joint_dof"),
    (dict(joint_dof=[0, 1, 3]), "joint_dof[2]"),  # n = 3
    (dict(joint_dof=[0, 0, 1]), "joint_dof"),  # DOF 2 turns nothing, DOF 0 two joints
    (dict(joint_dof=[0, 1, 2.0]), "joint_dof[2]"),
    (dict(joint_parents=[1, -1, 1]), "joint_parents"),  # a parent after its child
    (dict(sensor_offsets=_f4(np.zeros((3, 3)))), "sensor_offsets"),  # m = 2
    (dict(sensor_radii=_f4([0.01, -0.01])), "sensor_radii"),
    (dict(sensor_radii=_f4([0.01, np.inf])), "sensor_radii"),
    (dict(volumes={"a": 1}), "volumes"),
    (dict(volumes=[7]), "volumes[0]"),
    (dict(volumes=[{"name": "v", "shape": "sphere", "params": {"radius": 0.1}, "joint": 3,
                    "pose": _f4(np.eye(4))}]), "volumes[0].joint"),  # k = 3
    (dict(volumes=[{"name": "v", "shape": "sphere", "params": {"radius": 0.1}, "joint": -2,
                    "pose": _f4(np.eye(4))}]), "volumes[0].joint"),
    (dict(volumes=[{"name": "v", "shape": "sphere", "params": {"radius": 0.1}, "joint": 0}]),
     "volumes[0].pose"),
    (dict(volumes=[{"name": "v", "shape": "sphere", "params": {"radius": float("nan")}, "joint": 0,
                    "pose": _f4(np.eye(4))}]), "volumes[0].params.radius"),
    (dict(volumes=[{"name": "v", "shape": "sphere", "params": [], "joint": 0,
                    "pose": _f4(np.eye(4))}]), "volumes[0].params"),
    (dict(hand_length=0.0), "hand_length"),
    (dict(hand_length="0.2"), "hand_length"),
])
def test_tree_rejections(changes, field):
    with pytest.raises(protocol.ValidationError) as info:
        redecode(tree_model(), **changes)
    assert info.value.field == field


def test_a_site_without_dof_may_have_any_axis():
    m = tree_model(joint_dof=[-1, 0, 1], dof_names=["a", "b"], dof_limits=[[0, 1], [0, 1]],
                   joint_axes=[[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert protocol.decode(protocol.encode(m)).joint_dof == (-1, 0, 1)


def test_the_tree_as_lists_is_accepted():
    m = tree_model()
    wire_lists = {k: np.asarray(getattr(m, k)).tolist() for k in ("joint_offsets", "joint_axes",
                                                                   "joint_rotations", "sensor_radii")}
    assert redecode(m, **wire_lists) == m
