"""The multi-sensor closing: the blocking rule, sensor-sensor contacts, limits, determinism."""

from types import MappingProxyType

import numpy as np
import pytest

from prehension.kinematics.fk import forward_kinematics, sensor_spheres
from prehension.kinematics.model import build_model
from prehension.objects import make_object
from prehension.server.grasp.strategies import STRATEGIES, Strategy, get_strategy, preshape, side_posture
from prehension.server.sensors.closing import PENETRATION_TOLERANCE, ClosingHand, close_hands


@pytest.fixture(scope="module")
def model():
    return build_model()


def index_only(rates):
    return Strategy("test", ("index",), MappingProxyType({}), MappingProxyType(rates))


def sphere_at(point, radius):
    T = np.eye(4)
    T[:3, 3] = point
    return make_object("sphere", {"radius": radius}, T)


def test_middle_phalanx_contact_blocks_fl1_and_fl2_while_fl3_closes(model):
    st = index_only({"index_fl1": 1.0, "index_fl2": 1.0, "index_fl3": 1.0})
    q0 = model.rest_posture()
    # an obstacle just beyond where the middle phalanx passes when fl1 = fl2 = -40
    probe = side_posture(model, "right", {"index_fl1": -40, "index_fl2": -40}, q0)
    spheres = sensor_spheres(model, forward_kinematics(model, probe))
    s = spheres[model.sensor("r_index_middle_mid")]
    obstacle = sphere_at(s[:3] + np.array([0.0, 0.004, 0.0]), 0.003)
    res = close_hands([ClosingHand(model, "right", st, q0, label="r")], [obstacle], ["peg"]).hands[0]
    assert res.stopped["r_index_fl1"] == res.stopped["r_index_fl2"]
    blocker = res.stopped["r_index_fl1"].split(":")[1]
    assert blocker.startswith("r_index_middle") or blocker == "r_index_dip"
    # fl3 kept closing past the contact: it ends flexed further than fl2's share
    fl3 = res.posture[model.dof("r_index_fl3")]
    assert res.stopped["r_index_fl3"] != res.stopped["r_index_fl1"]
    assert fl3 < res.posture[model.dof("r_index_fl2")] * 0.5
    assert res.max_penetration <= PENETRATION_TOLERANCE


def test_joints_end_at_limits_when_nothing_is_touched(model):
    st = index_only({"index_fl3": 1.0, "index_fl2": 0.2})
    res = close_hands([ClosingHand(model, "right", st, model.rest_posture())]).hands[0]
    assert res.stopped == {"r_index_fl3": "limit", "r_index_fl2": "limit"}
    assert res.posture[model.dof("r_index_fl3")] == pytest.approx(-90)
    assert res.posture[model.dof("r_index_fl2")] == pytest.approx(-110)
    assert not res.contacts


def test_sensor_sensor_contact_between_two_hands_of_one_actor(model):
    # the hands' palms face each other in front of the chest, fingers forward
    q = model.rest_posture()
    for side in ("right", "left"):
        q = side_posture(model, side, {}, q)
        p = "r_" if side == "right" else "l_"
        q[model.dof(p + "shoulder_flexion")] = 60
        q[model.dof(p + "elbow_flexion")] = 30
        q[model.dof(p + "shoulder_abduct")] = -10
    st = get_strategy("wrap")
    hands = [ClosingHand(model, s, st, preshape(model, s, st, q), label=s) for s in ("right", "left")]
    res = close_hands(hands)
    targets = [c.target for h in res.hands for c in h.contacts]
    assert any(t.startswith("sensor:left/") for t in targets) or any(t.startswith("sensor:right/") for t in targets)


def test_sensor_sensor_contact_between_two_actors(model):
    # actor B stands facing A; B's fingertip spheres sit in A's index path (static sensors)
    st = index_only({"index_fl1": 1.0, "index_fl2": 1.0, "index_fl3": 1.0})
    q0 = model.rest_posture()
    probe = side_posture(model, "right", {"index_fl1": -50}, q0)
    tip = sensor_spheres(model, forward_kinematics(model, probe))[model.sensor("r_index_tip")]
    other = np.array([[*tip[:3], 0.006]])  # on the fingertip's path
    res = close_hands([ClosingHand(model, "right", st, q0, label="alice")], static_spheres=other,
                      static_names=["bob/r_thumb_tip"]).hands[0]
    assert any(c.target == "sensor:bob/r_thumb_tip" for c in res.contacts)
    assert res.max_penetration <= PENETRATION_TOLERANCE


@pytest.mark.parametrize("strategy", sorted(STRATEGIES))
def test_every_strategy_is_data(strategy):
    st = STRATEGIES[strategy]
    assert st.fingers and st.rates
    assert all(r > 0 for r in st.rates.values())


def test_closing_is_deterministic(model):
    obj = sphere_at([0.4, -0.18, 1.0], 0.03)
    from prehension.server.grasp.pipeline import grasp

    a, b = grasp(model, obj), grasp(model, obj)
    np.testing.assert_array_equal(a.posture, b.posture)
    assert [c.sensor for c in a.object_contacts()] == [c.sensor for c in b.object_contacts()]
