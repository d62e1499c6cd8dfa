"""kinematics.wire: an ActorModel through the ``model/<actor>`` message and back."""

from __future__ import annotations

import numpy as np
import pytest

from prehension import protocol
from prehension.kinematics.fk import forward_kinematics, sensor_spheres, volume_poses
from prehension.kinematics.model import ModelError, build_model
from prehension.kinematics.wire import actor_model, model_message


@pytest.fixture(scope="module")
def model():
    return build_model(1.8, 0.21)  # not the default hand proportion: it must travel


def _base():
    base = np.eye(4)
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    base[:3, 3] = [1.0, -2.0, 0.0]
    return base


def test_the_message_carries_the_tree(model):
    msg = model_message("ann", model, _base())
    assert msg.has_tree
    assert msg.joint_offsets.shape == (len(model.joint_names), 3)
    assert msg.joint_rotations.shape == (len(model.joint_names), 3, 3)
    assert msg.joint_dof == tuple(int(d) for d in model.joint_dof)
    assert len(msg.volumes) == len(model.volumes) and msg.hand_length == pytest.approx(0.21)
    assert [v.name for v in msg.volumes] == [v.name for v in model.volumes]


def test_the_tree_survives_the_wire_and_gives_the_same_kinematics(model):
    base = _base()
    back = protocol.decode(protocol.encode(model_message("ann", model, base)))
    tree = actor_model(back)
    assert tree.joint_names == model.joint_names and tree.dof_names == model.dof_names
    assert tree.sensor_names == model.sensor_names and tree.hand_length == pytest.approx(0.21)
    assert np.array_equal(tree.dof_joint, model.dof_joint)
    assert np.array_equal(tree.joint_parent, model.joint_parent)
    for a in (tree.joint_offset, tree.joint_axis, tree.sensor_radius, tree.dof_limits):
        assert a.dtype == np.float64 and not a.flags.writeable
    rng = np.random.default_rng(3)
    q = rng.uniform(model.dof_limits[:, 0], model.dof_limits[:, 1], (20, model.n_dofs))
    want, got = forward_kinematics(model, q, base), forward_kinematics(tree, q, base)
    assert np.abs(want.positions - got.positions).max() < 1e-6  # float32 offsets: ~1e-7 m
    assert np.abs(want.rotations - got.rotations).max() < 1e-6
    assert np.abs(sensor_spheres(model, want) - sensor_spheres(tree, got)).max() < 1e-6
    assert np.abs(volume_poses(model, want, base) - volume_poses(tree, got, base)).max() < 1e-6
    # params travel as msgpack float64: exact
    assert [(v.shape, v.params, v.joint) for v in tree.volumes] == [(v.shape, v.params, v.joint)
                                                                    for v in model.volumes]
    # what the ActorModel helpers need comes along: named sides, couplings, clamping
    assert tree.hand_center_joint("right") == model.hand_center_joint("right")
    assert np.array_equal(tree.arm_dofs("left"), model.arm_dofs("left"))
    assert np.allclose(tree.apply_couplings(q[0]), model.apply_couplings(q[0]), atol=1e-4)


def test_a_message_without_the_tree_has_no_actor_model(model):
    m = model
    old = protocol.Model("ann", m.dof_names, m.dof_limits, m.joint_names, [int(p) for p in m.joint_parent],
                         m.sensor_names, [int(j) for j in m.sensor_joint], m.height, np.eye(4))
    assert not old.has_tree
    with pytest.raises(ModelError, match="no kinematic tree"):
        actor_model(old)


def test_the_tree_is_built_once_per_model(model):
    a, b = model_message("ann", model, np.eye(4)), model_message("bob", model, _base())
    assert a.joint_offsets is b.joint_offsets and a.volumes[0] is b.volumes[0]
