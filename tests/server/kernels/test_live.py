"""kernels/live.py against its numpy reference (server/live/fingers.py, and the
finger-by-finger oracle in tests/support/reference/fingers.py): the same postures and
touching sensors exactly."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.protocol.commands import parse_command
from prehension.server.kernels import live as live_kernel
from prehension.server.live import fingers as live
from prehension.server.scene import Scene
from prehension.server.sensors.hand import hand_kinematics
from prehension.server.sensors.proximity import sdf_spec
from tests.server.live.test_fingers import blocking_case
from tests.support.reference.fingers import reference_blocked_fingers


@pytest.mark.parametrize("seed", range(12))
def test_block_groups_equals_the_finger_by_finger_reference(seed):
    a, q_goal, obstacles, spheres = blocking_case(seed)
    expected = reference_blocked_fingers(a, "right", q_goal, obstacles, spheres)
    hk = hand_kinematics(a.model, "right")
    specs = [sdf_spec(o) for o in obstacles]
    q, _ = live_kernel.block_groups(
        hk.tables, a.frames.rotations[hk.wrist], a.frames.positions[hk.wrist], a.q.copy(), q_goal,
        live.group_tables(a.model, "right"), np.array([k for k, _, _ in specs], np.int64),
        np.array([p for _, p, _ in specs]), np.array([pose for _, _, pose in specs]),
        np.ascontiguousarray(spheres, float).reshape(-1, 4), live.BLOCK_TOLERANCE, live._FRACTIONS)
    np.testing.assert_array_equal(q, expected)


@pytest.mark.parametrize("seed", range(6))
def test_compiled_touching_equals_the_numpy_gaps(seed):
    rng = np.random.default_rng(200 + seed)
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    a = s.actors["alice"]
    hc = a.hand_center("right")
    centre = hc[:3, 3] + hc[:3, 2] * rng.uniform(0.0, 0.03)
    s.apply(parse_command("add_object", {"name": "thing", "shape": "sphere", "params": {"radius": 0.03},
                                         "position": centre.tolist()}))
    obstacles = [s.get_object("thing")]
    spheres = rng.uniform(-0.05, 0.05, (4, 4)) + np.append(centre, 0.03)
    idx = live.side_sensor_index(a.model, "right")
    idx = idx[a.contact_mask[idx]]
    sp = a.spheres[idx]
    gap = np.minimum(obstacles[0].query(sp[:, :3]).distance - sp[:, 3],
                     (np.linalg.norm(sp[:, None, :3] - spheres[None, :, :3], axis=-1)
                      - sp[:, None, 3] - spheres[None, :, 3]).min(axis=1))
    expected = idx[gap <= 0.5e-3]  # docs/server.md: a sensor within 0.5 mm of something is active
    kind, prm, pose = sdf_spec(obstacles[0])
    gaps = live_kernel.sensor_gaps(np.ascontiguousarray(sp[:, :3]), np.ascontiguousarray(sp[:, 3]),
                                   np.array([kind]), prm[None], pose[None], spheres)
    np.testing.assert_array_equal(idx[gaps <= 0.5e-3], expected)
    np.testing.assert_array_equal(live.touching(a, "right", obstacles, spheres), expected)
