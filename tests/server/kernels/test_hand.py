"""kernels/hand.py against its reference, the whole-actor numpy FK
(prehension.kinematics.fk) and a numpy all-pairs gap: within 1e-12 m."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.kinematics.fk import forward_kinematics, sensor_spheres
from prehension.kinematics.model import build_model
from prehension.server.kernels import hand as hand_kernel
from prehension.server.sensors.hand import hand_kinematics, hand_sensor_centres


@pytest.mark.parametrize("side", ["right", "left"])
def test_sensor_centres_and_pair_gaps_equal_numpy(side):
    model = build_model()
    rng = np.random.default_rng(3)
    lo, hi = model.dof_limits.T
    q = lo + rng.uniform(0, 1, (5, model.n_dofs)) * (hi - lo)
    hk = hand_kinematics(model, side)
    want = []
    for row in q:
        f = forward_kinematics(model, row)
        want.append(sensor_spheres(model, f)[hk.sensors, :3])
        got = hand_sensor_centres(hk, row[None], f.rotations[hk.wrist], f.positions[hk.wrist])[0]
        np.testing.assert_allclose(got, want[-1], rtol=0, atol=1e-12)
    # pair gaps: the other hand's sensors at the same postures
    other = hand_kinematics(model, "left" if side == "right" else "right")
    cb = np.array([sensor_spheres(model, forward_kinematics(model, row))[other.sensors, :3] for row in q])
    ca = np.array(want)
    mask = rng.uniform(size=(len(hk.sensors), len(other.sensors))) < 0.5
    ga, pa, gb, pb = hand_kernel.pair_gaps(ca, hk.sensor_radius, cb, other.sensor_radius, mask)
    d = np.linalg.norm(ca[:, :, None] - cb[:, None], axis=-1) - hk.sensor_radius[:, None] - other.sensor_radius[None]
    d = np.where(mask[None], d, np.inf)
    np.testing.assert_allclose(ga, d.min(axis=2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(gb, d.min(axis=1), rtol=0, atol=1e-12)
    assert (pa == np.where(np.isfinite(d.min(axis=2)), d.argmin(axis=2), -1)).all()
