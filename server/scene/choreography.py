"""Two-actor actions built from grasp and release jobs: give and handshake (docs/scenes.md,
"Multi-actor actions"). Each is a :class:`~prehension.server.scene.jobs.SequenceJob`
moved on by the callbacks of the jobs it starts. The functions take the scene first
and are bound as its command handlers.
"""

from __future__ import annotations

import numpy as np

from prehension.kinematics.model import PREFIX
from prehension.protocol import commands as cs
from prehension.server.grasp.strategies import get_strategy, preshape
from prehension.server.motion import JointTrajectory
from prehension.server.scene.actors import SceneError
from prehension.server.scene.jobs import GraspJob, SequenceJob, TimerJob, plan_grasp, start_grasp, start_release

#: Seconds both actors hold the object during a give before the giver lets go.
GIVE_SHARE_TIME = 0.3
#: The offered hand of a handshake, in the offering actor's body frame, per metre of
#: height (right hand; the left mirrors y): in front of the navel, near the midline.
HANDSHAKE_POSITION_PER_H = (0.24, -0.03, 0.60)
#: The offered palm's normal in the body frame (right hand; the left mirrors y).
HANDSHAKE_PALM = (0.0, 1.0, 0.0)


def give(scene, c: cs.Give) -> dict:
    """The receiver grasps what the giver holds; both hold it for GIVE_SHARE_TIME; then
    the giver lets go (a ``given`` event)."""
    giver = scene._actor(c.from_actor)
    name = scene._resolve_target(c.object, scene._actor(c.to_actor))
    giver_sides = tuple(s for s, h in giver.hands.items() if h.phase == "holding" and h.object == name)
    if not giver_sides:
        raise SceneError("bad_request", f"give: {c.from_actor} does not hold {name!r}")
    job = plan_grasp(scene, c.to_actor, name, c.hands, c.strategy, c.duration, c.profile, c.n, scene.time)
    seq = SequenceJob("give", {"from": c.from_actor, "to": c.to_actor, "object": name})

    def received(grasp_job: GraspJob) -> None:
        if giver.name not in scene.actors:
            seq.stage = "failed"
            return
        sides = tuple(s for s in giver_sides if giver.hands[s].phase == "holding" and giver.hands[s].object == name)

        def released(_job) -> None:
            seq.stage = "done"
            scene.add_event("given", {"from": c.from_actor, "to": c.to_actor, "object": name, "grasp": grasp_job.id})

        if not sides:
            released(None)
            return
        release = start_release(scene, giver, sides, max(0.5 * c.duration, 0.2), c.profile, c.n)
        release.on_done = released

    def shared(grasp_job: GraspJob) -> None:  # both hold it for a moment, then the giver lets go
        scene._jobs.append(TimerJob(scene.time + GIVE_SHARE_TIME, lambda: received(grasp_job)))

    job.on_done = shared
    start_grasp(scene, job)
    scene._jobs.append(seq)
    return {**job.reply(), "from": c.from_actor, "to": c.to_actor}


def _offered_hand(height: float, side: str) -> np.ndarray:
    """(4, 4) the offered hand-center pose in the body frame: forward, palm facing the
    midline (Z out of the palm), fingers forward (X), so the thumb is up."""
    x, y, z = HANDSHAKE_POSITION_PER_H
    sign = 1.0 if side == "right" else -1.0
    local = np.eye(4)
    local[:3, 3] = (x * height, sign * y * height, z * height)
    palm_normal = np.array(HANDSHAKE_PALM) * np.array([1.0, sign, 1.0])
    fingers = np.array([1.0, 0.0, 0.0])
    local[:3, :3] = np.column_stack([fingers, np.cross(palm_normal, fingers), palm_normal])
    return local


def handshake(scene, c: cs.Handshake) -> dict:
    """The offerer puts its hand forward (wrap preshape) while the grasper reaches for it
    (planned against the hand where it will be); when the grasper holds it, the offerer
    closes around the grasper's palm."""
    offer_name, grasp_name = c.actors
    offerer, grasper = scene._actor(offer_name), scene._actor(grasp_name)
    side = c.side
    for who in (offerer, grasper):
        if who.hands[side].busy() or who.hands[side].phase == "holding":
            raise SceneError("busy", f"{who.name}'s {side} hand is {who.hands[side].phase}")
    ik = offerer.ik[side].solve(_offered_hand(offerer.model.height, side), offerer.q)
    if not ik.success:
        raise SceneError("unreachable", f"handshake: {offer_name} cannot put the {side} hand forward "
                                        f"({ik.reason}, {ik.position_error * 1000:.0f} mm off)")
    q_offer = preshape(offerer.model, side, get_strategy("wrap"), ik.posture)
    arm, hand_dofs = offerer.model.arm_dofs(side), offerer.model.hand_dofs(side)
    dofs = np.concatenate([arm, hand_dofs])
    # plan the grasper's reach against the offered hand where it will be
    q_saved = offerer.q.copy()
    offerer.q = q_offer.copy()
    offerer.refresh()
    try:
        part = f"{offer_name}.{PREFIX[side]}hand"
        job = plan_grasp(scene, grasp_name, part, side, "auto", c.duration, c.profile, c.n, scene.time + c.duration)
    finally:
        offerer.q = q_saved
        offerer.refresh()
    hand = offerer.hands[side]
    hand.home = offerer.q[arm].copy()
    hand.phase, hand.object, hand.strategy = "offering", part, "wrap"
    hand.motion = JointTrajectory(offerer.q[dofs], q_offer[dofs], scene.time, c.duration, c.profile, c.n)
    hand.motion_dofs = dofs
    grasper.hands[side].reserved = True
    seq = SequenceJob("handshake", {"actors": [offer_name, grasp_name], "side": side})
    grasp_id = scene._new_id()

    def grasped(_job: GraspJob) -> None:  # the offerer closes around the grasper's hand
        if offerer.name not in scene.actors or grasper.name not in scene.actors:
            seq.stage = "failed"
            return
        target = f"{grasp_name}.{PREFIX[side]}palm"
        close = GraspJob(grasp_id, offer_name, target, (side,), "wrap", None, (), {}, None, scene.time, c.duration,
                         c.profile, c.n, stage="approaching")
        close.on_done = lambda _j: setattr(seq, "stage", "done")
        try:
            scene._resolve_target(target, offerer)
        except SceneError:
            seq.stage = "failed"
            return
        offerer.hands[side].grasp_id = grasp_id
        offerer.hands[side].object = target
        scene._jobs.append(close)
        scene.add_event("grasp_started", {"actor": offer_name, "object": target, "hands": [side],
                                          "strategy": "wrap", "grasp": grasp_id})

    job.on_done = grasped
    start_grasp(scene, job, reserve_only=True)
    scene._jobs.append(seq)
    return {"actors": [offer_name, grasp_name], "side": side, "grasp": job.id,
            "decision": job.decision.to_dict() if job.decision else None}
