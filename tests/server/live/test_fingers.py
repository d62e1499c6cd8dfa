"""The batched live finger blocking gives exactly the postures of the finger-by-finger
bisection it replaced (tests/support/reference/fingers.py), and the compiled glove
frame the step-by-step path's (the kernel's own equivalence: tests/server/kernels/test_live.py)."""

from __future__ import annotations

import numpy as np
import pytest

from prehension.protocol.commands import parse_command
from prehension.server.live import fingers as live
from prehension.server.scene import Scene
from prehension.server.sensors.hand import hand_kinematics
from prehension.server.sensors.proximity import sdf_spec
from tests.support.reference.fingers import reference_blocked_fingers


def _random_hand_goal(a, rng):
    """The actor's posture with the right hand's DOFs at random within their limits."""
    dofs = a.model.hand_dofs("right")
    lo, hi = a.model.dof_limits[dofs, 0], a.model.dof_limits[dofs, 1]
    q_goal = a.q.copy()
    q_goal[dofs] = lo + rng.uniform(0.0, 1.0, len(dofs)) * (hi - lo)
    return a.model.clamp(a.model.apply_couplings(q_goal))


def blocking_case(seed):
    """A scene with a primitive (and static spheres every third seed) where the right
    hand closes, and a random hand goal: (actor, q_goal, obstacles, spheres)."""
    rng = np.random.default_rng(seed)
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    a = s.actors["alice"]
    hc = a.hand_center("right")
    centre = hc[:3, 3] + hc[:3, 2] * rng.uniform(0.02, 0.07) + hc[:3, 0] * rng.uniform(-0.02, 0.06)
    shape = ["sphere", "box", "cylinder", "frustum"][seed % 4]
    params = {"sphere": {"radius": 0.04}, "box": {"extents": [0.2, 0.03, 0.2]},
              "cylinder": {"radius": 0.03, "height": 0.2},
              "frustum": {"bottom_radius": 0.04, "top_radius": 0.02, "height": 0.15}}[shape]
    s.apply(parse_command("add_object", {"name": "thing", "shape": shape, "params": params,
                                         "position": centre.tolist()}))
    q_goal = _random_hand_goal(a, rng)
    obstacles = [s.get_object("thing")]
    spheres = rng.uniform(-0.02, 0.02, (3, 4)) + np.append(centre, 0.03) if seed % 3 == 0 else np.zeros((0, 4))
    return a, q_goal, obstacles, spheres


@pytest.mark.parametrize("seed", range(12))
def test_batched_blocking_equals_finger_by_finger(seed):
    a, q_goal, obstacles, spheres = blocking_case(seed)
    expected = reference_blocked_fingers(a, "right", q_goal, obstacles, spheres)
    live.blocked_fingers(a, "right", q_goal, obstacles, spheres)
    np.testing.assert_array_equal(a.q, expected)


def test_finger_groups_cover_the_hand_dofs_and_sensors_once():
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    m = s.actors["alice"].model
    groups = live.finger_groups(m, "right")
    dofs = np.concatenate([d for d, _ in groups])
    own = np.concatenate([o for _, o in groups])
    assert len(set(dofs.tolist())) == len(dofs)
    assert sorted(own.tolist()) == list(range(len(hand_kinematics(m, "right").sensors)))


@pytest.mark.parametrize("seed", range(4))
def test_mesh_obstacles_take_the_numpy_path_with_the_same_answers(seed):
    """A mesh is not a primitive: the compiled kernel is skipped, the numpy search runs."""
    import trimesh

    rng = np.random.default_rng(100 + seed)
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    a = s.actors["alice"]
    hc = a.hand_center("right")
    centre = hc[:3, 3] + hc[:3, 2] * rng.uniform(0.02, 0.07) + hc[:3, 0] * rng.uniform(-0.02, 0.06)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    s.apply(parse_command("add_object", {"name": "thing", "shape": "mesh",
                                         "params": {"vertices": ball.vertices.tolist(),
                                                    "faces": ball.faces.tolist()},
                                         "position": centre.tolist()}))
    obstacles = [s.get_object("thing")]
    assert sdf_spec(obstacles[0]) is None
    q_goal = _random_hand_goal(a, rng)
    expected = reference_blocked_fingers(a, "right", q_goal, obstacles, np.zeros((0, 4)))
    live.blocked_fingers(a, "right", q_goal, obstacles, np.zeros((0, 4)))
    np.testing.assert_array_equal(a.q, expected)
    assert not np.array_equal(expected, q_goal), "the mesh should block some finger"


def _reference_drive(s, name, side, target_world, flexion):
    """drive_hand as separate steps (ArmIK.track, refresh, the world cull, the finger
    search, touching): what the compiled live_step must equal."""
    from prehension.server.scene.live_hold import HAND_DOF_INDEX

    a = s.actors[name]
    hand = a.hands[side]
    hand_dofs = a.model.hand_dofs(side)
    goal = a.q[hand_dofs]
    for dof, value in flexion.items():
        goal[HAND_DOF_INDEX[dof]] = value
    r = a.ik[side].track(a.base_inverse @ target_world, a.q)
    arm = a.model.arm_dofs(side)
    a.q[arm] = r.posture[arm]
    a.refresh()
    if hand.phase != "holding":
        q_goal = a.q.copy()
        q_goal[hand_dofs] = goal
        q_goal = a.model.clamp(a.model.apply_couplings(q_goal))
        obstacles, _, spheres, _ = s._world_near(a, (side,), "")
        live.blocked_fingers(a, side, q_goal, obstacles, spheres)
        hand.active = live.touching(a, side, obstacles, spheres)
        hand.phase = "contact" if hand.active.size else "approach"
    s._follow(a.name)


def _ball_scene(actor: dict, rock_offset=None) -> Scene:
    """An actor and a ball (r 4 cm) where the sim glove's hand closes; with
    ``rock_offset`` (m, from the ball's centre) also a mesh there (the numpy finger path)."""
    import trimesh

    from prehension.glove_daemon.scripted import OBJECT_POSITION

    s = Scene(quality=False)
    s.apply(parse_command("add_actor", actor))
    centre = (s.actors[actor["name"]].base @ np.append(OBJECT_POSITION, 1.0))[:3]
    s.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.04},
                                         "position": centre.tolist()}))
    if rock_offset is not None:
        ico = trimesh.creation.icosphere(subdivisions=1, radius=0.03)
        s.apply(parse_command("add_object", {"name": "rock", "shape": "mesh",
                                             "params": {"vertices": ico.vertices.tolist(), "faces": ico.faces.tolist()},
                                             "position": (centre + rock_offset).tolist()}))
    return s


@pytest.mark.parametrize("with_mesh", [False, True])
def test_the_compiled_glove_frame_equals_the_step_by_step_path(with_mesh):
    """A whole sim glove cycle against a ball, next to a second actor (and a mesh, which
    sends the fingers down the numpy path): the same postures and contacts each frame."""
    from prehension.glove_daemon.scripted import reach_grasp_release
    from prehension.server.live.mapping import GloveMapping

    def scene():
        s = _ball_scene({"name": "alice"}, rock_offset=[0.0, 0.07, 0.0] if with_mesh else None)
        s.apply(parse_command("add_actor", {"name": "bob", "position": [0.9, 0.0, 0.0], "yaw": 180}))
        return s

    fused, ref = scene(), scene()
    mapping = GloveMapping()
    base = fused.actors["alice"].base
    phases = set()
    for k in range(0, 480, 4):  # one 4 s cycle at 30 frames/s
        pose = reach_grasp_release(k / 120, 4.0)
        d = mapping.drive(np.concatenate([pose.flexion * 90.0, pose.position, pose.angles]), base)
        fused.drive_hand("alice", "right", d.target, d.flexion)
        _reference_drive(ref, "alice", "right", d.target, d.flexion)
        a, b = fused.actors["alice"], ref.actors["alice"]
        np.testing.assert_array_equal(a.q, b.q, err_msg=f"frame {k}")
        np.testing.assert_array_equal(a.spheres, b.spheres)
        ha, hb = a.hands["right"], b.hands["right"]
        assert ha.phase == hb.phase and np.array_equal(ha.active, hb.active), k
        for s in (fused, ref):
            s.live_hold("alice", "right", release=d.openness >= 0.8)
        assert ha.phase == hb.phase
        phases.add(ha.phase)
    assert {"approach", "contact", "holding"} <= phases


def test_live_use_masks_follow_the_scene_structure():
    """The cached masks of a live hand are rebuilt when objects or actors come or go
    (the compiled cull indexes the pack with them: a stale length would read past it)."""
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    a = s.actors["alice"]
    pose = a.hand_center("right")
    s.drive_hand("alice", "right", pose, {"index_fl1": -10.0})
    for step in range(3):
        if step == 1:
            s.apply(parse_command("add_object", {"name": "plate", "shape": "box",
                                                 "params": {"extents": [0.3, 0.02, 0.3]},
                                                 "position": (pose[:3, 3] + pose[:3, 2] * 0.06).tolist()}))
        if step == 2:
            s.apply(parse_command("add_actor", {"name": "bob", "position": [2.0, 0.0, 0.0]}))
        s._pack.sync(s)
        obj_use, vol_use, sph_use = s._pack.use_masks(s, a, ("right",), "")
        assert obj_use.shape == (len(s._pack.objects),)
        assert vol_use.shape == s._pack.vol_kinds.shape and sph_use.shape == s._pack.spheres.shape[:2]
    # and the plate added after the first frames blocks the fingers
    s.drive_hand("alice", "right", pose, {f"{f}_fl1": -90.0 for f in ("index", "middle", "ring", "pinky")})
    assert a.hands["right"].phase == "contact"
    assert a.q[a.model.dof("r_middle_fl1")] > -90.0


@pytest.mark.parametrize("with_mesh", [False, True])
def test_drive_glove_equals_drive_hand_of_the_mapped_frame(with_mesh, monkeypatch):
    """The service's glove path (Scene.drive_glove: the mapping compiled into the same
    call, the target straight into the body frame) against drive_hand of
    GloveMapping.drive, for an actor turned and moved off the origin, over a
    reach-grasp-release cycle (with a mesh near the ball: the numpy finger path)."""
    from prehension.glove_daemon.scripted import reach_grasp_release
    from prehension.server.live.mapping import GloveMapping

    def scene():
        return _ball_scene({"name": "alice", "position": [0.4, -1.0, 0.0], "yaw": 40},
                           rock_offset=[0.0, 0.0, 0.07] if with_mesh else None)

    glove, ref = scene(), scene()
    numpy_path = []
    monkeypatch.setattr(live, "blocked_fingers",
                        lambda *a, _f=live.blocked_fingers: numpy_path.append(1) or _f(*a))
    mapping = GloveMapping(fl3_per_fl2=0.8)
    base = ref.actors["alice"].base
    phases = []
    for k in range(0, 480, 4):
        pose = reach_grasp_release(k / 120, 4.0)
        v = np.concatenate([pose.flexion * 90.0, pose.position, pose.angles]).astype(np.float32)
        openness = glove.drive_glove("alice", "right", v, mapping)
        d = mapping.drive(v, base)
        ref.drive_hand("alice", "right", d.target, d.flexion)
        assert openness == pytest.approx(d.openness, abs=1e-12)
        a, b = glove.actors["alice"], ref.actors["alice"]
        # the same frame up to rounding: drive_hand's target goes world and back (base⁻¹ @ base)
        np.testing.assert_allclose(a.q, b.q, atol=1e-6, err_msg=f"frame {k}")
        ha, hb = a.hands["right"], b.hands["right"]
        assert ha.phase == hb.phase and np.array_equal(ha.active, hb.active), k
        for s in (glove, ref):
            s.live_hold("alice", "right", release=openness >= 0.8)
        assert ha.phase == hb.phase and ha.object == hb.object
        phases.append(ha.phase)
    assert {"approach", "contact", "holding"} <= set(phases)
    assert bool(numpy_path) == with_mesh  # the mesh sends both paths' fingers to numpy
