"""Every row of Table 1 and both rules, at sizes on each side of each threshold."""

import numpy as np
import pytest
import trimesh

from prehension.kinematics.model import build_model
from prehension.objects import make_object
from prehension.server.grasp.decision import DecisionError, HandMeasures, decide, decide_primitive


@pytest.fixture(scope="module")
def m():
    return HandMeasures.from_model(build_model())


def test_thresholds_derive_from_the_hand(m):
    big = HandMeasures.from_model(build_model(1.75, 0.22))
    assert big.small > m.small and big.one_hand_span > m.one_hand_span
    assert m.two_finger_span < m.small < m.lateral_max < m.one_hand_span


def around(value):
    return value * 0.97, value * 1.03


def test_cube_rows(m):
    below, above = around(m.small)
    assert decide_primitive("cube", {"size": below}, m).strategy == "pinch"  # small -> pinch
    assert decide_primitive("cube", {"size": above}, m).strategy == "lateral"  # fits between thumb and fingers
    below, above = around(m.lateral_max)  # fits between thumb and fingers, or not
    assert decide_primitive("cube", {"size": below}, m).strategy == "lateral"
    two = decide_primitive("cube", {"size": above}, m)
    assert two.hands == 2 and two.size_class == "too_large" and two.threshold == "lateral_max"


def test_sphere_rows(m):
    below, above = around(m.small)
    assert decide_primitive("sphere", {"radius": below / 2}, m).strategy == "tripod"
    assert decide_primitive("sphere", {"radius": above / 2}, m).strategy == "wrap"
    below, above = around(m.one_hand_span)
    assert decide_primitive("sphere", {"radius": below / 2}, m).hands == 1
    assert decide_primitive("sphere", {"radius": above / 2}, m).hands == 2


def test_cylinder_rows(m):
    below, above = around(m.small)
    assert decide_primitive("cylinder", {"radius": below / 2, "height": 0.15}, m).strategy == "pinch"
    assert decide_primitive("cylinder", {"radius": above / 2, "height": 0.15}, m).strategy == "wrap"
    disc = decide_primitive("cylinder", {"radius": 0.04, "height": 0.02}, m)
    assert disc.strategy == "disk" and disc.size_class == "disc"
    # just taller than a disc: wrap
    assert decide_primitive("cylinder", {"radius": 0.04, "height": 0.035}, m).strategy == "wrap"
    assert decide_primitive("cylinder", {"radius": 0.3, "height": 0.5}, m).hands == 2


def test_frustum_rows(m):
    params = {"bottom_radius": 0.04, "top_radius": 0.012, "height": 0.3}
    thin = decide_primitive("frustum", params, m, "thin")
    thick = decide_primitive("frustum", params, m, "thick")
    assert (thin.strategy, thin.part) == ("pinch", "thin")
    assert (thick.strategy, thick.part) == ("wrap", "thick")
    assert decide_primitive("frustum", {**params, "bottom_radius": 0.2}, m, "thick").hands == 2
    with pytest.raises(DecisionError):
        decide_primitive("frustum", params, m, "middle")


def test_rule_too_small_for_more_than_two_fingers(m):
    below, above = around(m.two_finger_span)
    # a sphere that would be a tripod becomes a pinch below two finger breadths
    d = decide_primitive("sphere", {"radius": below / 2}, m)
    assert d.strategy == "pinch" and d.size_class == "too_small_for_three"
    assert decide_primitive("sphere", {"radius": above / 2}, m).strategy == "tripod"
    assert decide_primitive("cylinder", {"radius": below / 2, "height": below}, m).size_class == "too_small_for_three"


def test_rule_two_hands_for_every_shape(m):
    big = m.one_hand_span * 1.5
    for shape, params in [("cube", {"size": big}), ("box", {"extents": [big, big * 2, big]}),
                          ("sphere", {"radius": big / 2}), ("cylinder", {"radius": big / 2, "height": big}),
                          ("frustum", {"bottom_radius": big / 2, "top_radius": big / 2.5, "height": big})]:
        d = decide_primitive(shape, params, m)
        assert d.hands == 2, shape
        assert d.threshold == "one_hand_span" and d.value > d.threshold_value


def test_decision_is_data_with_its_reason(m):
    d = decide_primitive("sphere", {"radius": 0.02}, m)
    data = d.to_dict()
    assert data["measure"] == "diameter" and data["value"] == pytest.approx(0.04)
    assert data["threshold"] == "small" and "tripod" in data["reason"]


def test_mesh_decides_by_its_bounding_volume(m, tmp_path):
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=3, radius=0.02).export(path)
    d = decide(make_object("mesh", {"path": str(path)}), m)
    assert d.shape == "mesh" and d.bounding == "bounding sphere" and d.strategy == "tripod"
    path = tmp_path / "rod.obj"
    trimesh.creation.cylinder(radius=0.01, height=0.2, sections=32).export(path)
    d = decide(make_object("mesh", {"path": str(path)}), m)
    assert d.bounding == "bounding cylinder" and d.strategy == "pinch"


def test_composite_decides_by_its_part(m):
    head = {"parts": [{"shape": "sphere", "params": {"radius": 0.11}, "pose": np.eye(4).tolist()},
                      {"shape": "cylinder", "params": {"radius": 0.04, "height": 0.1},
                       "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.15], [0, 0, 0, 1]]}]}
    obj = make_object("composite", head)
    assert decide(obj, m, 0).hands == 2  # the head: too large for one hand
    neck = decide(obj, m, 1)
    assert neck.part == 1 and neck.strategy == "wrap" and neck.hands == 1
    with pytest.raises(DecisionError):
        decide(obj, m, 5)
