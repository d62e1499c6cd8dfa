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


def test_default_thresholds_are_the_documented_values(m):
    """docs/planner.md's table for the default 1.75 m actor (hand length 18.9 cm),
    written out here, not read from the code: two finger breadths 3.6 cm, small 5.7 cm,
    lateral_max 6.2 cm, one hand 8.5 cm (to the documented rounding)."""
    assert m.hand_length == pytest.approx(0.189, abs=0.0005)
    assert m.two_finger_span == pytest.approx(0.036, abs=0.0006)
    assert m.small == pytest.approx(0.057, abs=0.0006)
    assert m.lateral_max == pytest.approx(0.062, abs=0.0006)
    assert m.one_hand_span == pytest.approx(0.085, abs=0.0006)
    # and as fractions of the hand length (0.19 L, 0.30 L, 0.33 L, 0.45 L)
    L = m.hand_length
    assert m.two_finger_span / L == pytest.approx(0.19, abs=0.006)
    assert (m.small / L, m.lateral_max / L, m.one_hand_span / L) == pytest.approx((0.30, 0.33, 0.45), abs=1e-9)


@pytest.mark.parametrize("shape,params,strategy", [
    ("sphere", {"radius": 0.0275}, "tripod"),  # 5.5 cm: small (<= 5.7 cm)
    ("sphere", {"radius": 0.030}, "wrap"),  # 6 cm: large
    ("cube", {"size": 0.055}, "pinch"),  # small cube
    ("cube", {"size": 0.060}, "lateral"),  # between 5.7 and 6.2 cm: fits between thumb and fingers
    ("cylinder", {"radius": 0.0275, "height": 0.15}, "pinch"),  # 5.5 cm diameter: thin
    ("cylinder", {"radius": 0.030, "height": 0.15}, "wrap"),
])
def test_documented_sizes_decide_for_the_default_hand(shape, params, strategy):
    """Objects a few millimetres either side of the documented 5.7 cm "small" threshold,
    sized in literal centimetres (the rows above use the code's thresholds)."""
    d = decide_primitive(shape, params, HandMeasures.from_model(build_model()))
    assert (d.strategy, d.hands) == (strategy, 1)


def test_too_small_for_three_looks_at_the_line_dimension_too(m):
    """The "too small for more than two fingers" rule needs both the grasp span and the
    length along which the fingers line up under two finger breadths (3.6 cm): a thin
    but long cylinder or a thin flat box is a plain small pinch, not too small."""
    rod = decide_primitive("cylinder", {"radius": 0.01, "height": 0.15}, m)  # 2 cm thick, 15 cm long
    assert (rod.strategy, rod.size_class, rod.threshold) == ("pinch", "small", "small")
    plate = decide_primitive("box", {"extents": [0.10, 0.02, 0.10]}, m)  # 2 cm thin, 10 cm wide
    assert (plate.strategy, plate.size_class, plate.threshold) == ("pinch", "small", "small")
    # a thin stick narrower than two fingers in both directions is too small
    stick = decide_primitive("box", {"extents": [0.02, 0.03, 0.15]}, m)
    assert stick.size_class == "too_small_for_three" and stick.value == pytest.approx(0.03)
    # and one just longer than two finger breadths along the line is not
    wider = decide_primitive("box", {"extents": [0.02, 0.04, 0.15]}, m)
    assert wider.size_class == "small"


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


def test_frustum_default_part(m):
    """docs/planner.md: with no part asked for, the thin part when it is small enough to
    pinch, else the thick one."""
    d = decide_primitive("frustum", {"bottom_radius": 0.04, "top_radius": 0.012, "height": 0.3}, m)
    assert (d.part, d.strategy) == ("thin", "pinch")
    d = decide_primitive("frustum", {"bottom_radius": 0.04, "top_radius": 0.035, "height": 0.3}, m)
    assert (d.part, d.strategy) == ("thick", "wrap")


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
