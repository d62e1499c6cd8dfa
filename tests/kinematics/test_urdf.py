"""The exported URDF describes the same chain: checked by an independent URDF reader."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from prehension.kinematics.fk import forward_kinematics
from prehension.kinematics.model import build_model
from prehension.kinematics.urdf import chain_joints, to_urdf


def rot(axis, angle):
    axis = np.asarray(axis, float)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def rpy_matrix(r, p, y):
    return rot([0, 0, 1], y) @ rot([0, 1, 0], p) @ rot([1, 0, 0], r)


def urdf_fk(text, q_by_name):
    """Minimal URDF forward kinematics, written from the URDF spec only."""
    root = ET.fromstring(text)
    frames = {"body": np.eye(4)}
    joints = root.findall("joint")
    order = []
    for j in joints:
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        o = j.find("origin")
        xyz = np.array([float(v) for v in o.get("xyz").split()])
        rpy = [float(v) for v in o.get("rpy").split()]
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(*rpy)
        T[:3, 3] = xyz
        if j.get("type") == "revolute":
            axis = [float(v) for v in j.find("axis").get("xyz").split()]
            M = np.eye(4)
            M[:3, :3] = rot(axis, q_by_name.get(j.get("name"), 0.0))
            T = T @ M
        frames[child] = frames[parent] @ T
        order.append(j.get("name"))
    return frames, order, root


@pytest.mark.parametrize("side", ["right", "left"])
def test_urdf_matches_model(side):
    model = build_model(1.8)
    text = to_urdf(model, side)
    rng = np.random.default_rng(0)
    lo, hi = model.dof_limits.T
    q = rng.uniform(lo, hi)
    f = forward_kinematics(model, q)
    frames, order, root = urdf_fk(text, {n: np.radians(q[i]) for i, n in enumerate(model.dof_names)})
    js = chain_joints(model, side)
    assert order == [model.joint_names[j] for j in js]  # same joint order
    for j in js:
        T = frames[model.joint_names[j] + "_link"]
        np.testing.assert_allclose(T[:3, 3], f.positions[j], atol=1e-7)
        np.testing.assert_allclose(T[:3, :3], f.rotations[j], atol=1e-7)
    for j in root.findall("joint"):
        if j.get("type") == "revolute":
            d = model.dof(j.get("name"))
            lim = j.find("limit")
            np.testing.assert_allclose([float(lim.get("lower")), float(lim.get("upper"))],
                                       np.radians(model.dof_limits[d]), atol=1e-8)
    revolute = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    assert len(revolute) == 34
    hc = [j for j in root.findall("joint") if j.get("name").endswith("hand_center")]
    assert len(hc) == 1 and hc[0].get("type") == "fixed"
