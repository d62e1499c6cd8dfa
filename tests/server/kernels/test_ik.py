"""kernels/ik.py: no numpy twin is kept (the solver is defined by the kernel); its
answers are checked by the whole-actor numpy FK (prehension.kinematics.fk): the
reached hand-center pose within 1e-9, the errors it reports within 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.kinematics.fk import hand_center_pose
from prehension.kinematics.model import build_model
from prehension.kinematics.spatial import rotation_angle_deg
from prehension.server.ik import ArmIK
from tests.server.test_ik import random_targets


@pytest.mark.parametrize("side", ["right", "left"])
def test_solve_batch_reports_what_numpy_fk_reaches(side):
    model = build_model()
    ik = ArmIK(model, side)
    targets = random_targets(model, 6, seed=5, side=side)
    for target, r in zip(targets, ik.solve_batch(targets)):
        reached = hand_center_pose(model, r.posture, side)
        np.testing.assert_allclose(r.hand_center, reached, rtol=0, atol=1e-9)
        assert r.position_error == pytest.approx(np.linalg.norm(reached[:3, 3] - target[:3, 3]), abs=1e-9)
        assert r.orientation_error_deg == pytest.approx(rotation_angle_deg(reached[:3, :3], target[:3, :3]), abs=1e-6)
