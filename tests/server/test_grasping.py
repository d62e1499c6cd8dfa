"""The whole grasp on a standard set: no penetration, fingers touching, force closure."""

import numpy as np
import pytest

from server.grasping import grasp
from server.model import build_model
from server.objects import make_object
from server.sensors import PENETRATION_TOLERANCE


@pytest.fixture(scope="module")
def model():
    return build_model()


def at(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


HOLDING = [  # (shape, params, position) that our hand holds in force closure today
    ("cube", {"size": 0.02}, (0.4, -0.18, 1.0)),
    ("cube", {"size": 0.04}, (0.4, -0.18, 1.0)),
    ("sphere", {"radius": 0.005}, (0.4, -0.18, 1.0)),
    ("sphere", {"radius": 0.01}, (0.4, -0.18, 1.0)),
    ("sphere", {"radius": 0.02}, (0.4, -0.18, 1.0)),
    ("sphere", {"radius": 0.03}, (0.4, -0.18, 1.0)),
    ("cylinder", {"radius": 0.035, "height": 0.15}, (0.4, -0.18, 1.0)),
    ("cylinder", {"radius": 0.012, "height": 0.15}, (0.4, -0.18, 1.0)),
    ("frustum", {"bottom_radius": 0.04, "top_radius": 0.012, "height": 0.25}, (0.4, -0.18, 1.0)),
]


@pytest.mark.parametrize("shape,params,where", HOLDING)
def test_standard_grasps_hold_without_penetration(model, shape, params, where):
    obj = make_object(shape, params, at(*where))
    out = grasp(model, obj)
    assert out.reachable
    assert out.max_penetration() <= PENETRATION_TOLERANCE
    contacts = out.object_contacts()
    fingers = {c.finger for c in contacts}
    if out.decision.strategy == "pinch":
        assert len(contacts) >= 2 and {"thumb", "index"} <= fingers
    else:
        assert len(contacts) >= 3
    assert out.holds, out.reason
    if out.decision.strategy in ("tripod", "wrap", "disk"):
        assert out.quality.force_closure  # hard fingers too, at mu = 0.5


def test_strategy_override(model):
    obj = make_object("sphere", {"radius": 0.02}, at(0.4, -0.18, 1.0))
    out = grasp(model, obj, strategy="pinch")
    assert out.decision.strategy == "pinch" and "asked for" in out.decision.reason


def test_unreachable_object(model):
    obj = make_object("sphere", {"radius": 0.02}, at(3.0, 0.0, 1.0))
    out = grasp(model, obj)
    assert not out.reachable and not out.holds and out.reason == "unreachable"


def test_other_obstacles_are_respected(model):
    obj = make_object("cylinder", {"radius": 0.035, "height": 0.15}, at(0.4, -0.18, 1.0))
    wall = make_object("box", {"extents": [0.3, 0.3, 0.01]}, at(0.4, -0.18, 0.915))
    out = grasp(model, obj, obstacles=[wall], obstacle_names=["table"])
    assert out.max_penetration() <= PENETRATION_TOLERANCE
