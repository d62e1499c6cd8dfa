"""Live-driven hands (a glove): fingers move toward the glove's flexion only as far as
their sensors stay out of everything (DESIGN.md: approach, then contact with glove
flexion blocked by contacts). Pure functions on an :class:`~server.scene.actors.Actor`."""

from __future__ import annotations

import numpy as np

from server.model import FINGER_NAMES, HAND_DOFS, PREFIX
from server.scene.actors import Actor
from server.sensors import TOUCH_DISTANCE, hand_kinematics, hand_sensor_centres

#: A finger may end this far (metres) inside something while blocked (bisection slack).
BLOCK_TOLERANCE = 1e-4


def blocked_fingers(a: Actor, side: str, q_goal: np.ndarray, obstacles, spheres: np.ndarray) -> None:
    """Move each finger of ``side`` from ``a.q`` toward ``q_goal`` as far as no sensor of
    that finger goes into anything (bisection over the fraction of the move)."""
    hk = hand_kinematics(a.model, side)
    wrist_R = a.frames.rotations[hk.wrist]
    wrist_p = a.frames.positions[hk.wrist]
    names = [a.model.sensor_names[i] for i in hk.sensors]
    prefix = PREFIX[side]
    q0 = a.q.copy()
    q = q0.copy()
    for finger in ("thumb",) + FINGER_NAMES + ("palm",):
        if finger == "palm":
            dofs = [a.model.dof(prefix + "metacarpus")]
            own = np.array([i for i, n in enumerate(names) if not any(
                n.startswith(prefix + f + "_") for f in ("thumb",) + FINGER_NAMES)])
        else:
            dofs = [a.model.dof(prefix + d) for d in HAND_DOFS if d.startswith(finger + "_")]
            own = np.array([i for i, n in enumerate(names) if n.startswith(f"{prefix}{finger}_")])
        dofs = np.array(dofs)
        if np.allclose(q0[dofs], q_goal[dofs]):
            continue
        fractions = np.linspace(0.0, 1.0, 9)
        lo, hi = 0.0, 1.0

        def free(fr: np.ndarray) -> np.ndarray:
            trial = np.repeat(q[None], len(fr), axis=0)
            trial[:, dofs] = q0[dofs] + fr[:, None] * (q_goal[dofs] - q0[dofs])
            c = hand_sensor_centres(hk, trial, wrist_R, wrist_p)[:, own]
            r = hk.sensor_radius[own]
            ok = np.ones(len(fr), bool)
            flat = c.reshape(-1, 3)
            for o in obstacles:
                d = o.query(flat).distance.reshape(len(fr), -1) - r
                ok &= np.all(d >= -BLOCK_TOLERANCE, axis=1)
            if len(spheres):
                d = np.linalg.norm(c[:, :, None, :] - spheres[None, None, :, :3], axis=-1) - r[None, :, None] \
                    - spheres[None, None, :, 3]
                ok &= np.all(d >= -BLOCK_TOLERANCE, axis=(1, 2))
            return ok

        ok = free(fractions)
        if ok.all():
            q[dofs] = q_goal[dofs]
            continue
        k = int(np.argmin(ok))  # first blocked fraction
        lo, hi = fractions[k - 1] if k > 0 else 0.0, fractions[k]
        if k == 0:  # already inside at the start: do not move this finger
            continue
        sub = lo + (hi - lo) * np.linspace(0.0, 1.0, 9)
        ok2 = free(sub)
        best = sub[int(np.flatnonzero(ok2)[-1])] if ok2.any() else lo
        q[dofs] = q0[dofs] + best * (q_goal[dofs] - q0[dofs])
    a.q = q
    a.refresh()

def touching(a: Actor, side: str, obstacles, spheres: np.ndarray) -> np.ndarray:
    """Sensor indices of ``side`` (hand center excluded) within touch distance of anything."""
    idx = np.array([i for i in a.model.side_sensors(side) if a.contact_mask[i]])
    s = a.spheres[idx]
    gap = np.full(len(idx), np.inf)
    for o in obstacles:
        gap = np.minimum(gap, o.query(s[:, :3]).distance - s[:, 3])
    if len(spheres):
        d = np.linalg.norm(s[:, None, :3] - spheres[None, :, :3], axis=-1) - s[:, None, 3] - spheres[None, :, 3]
        gap = np.minimum(gap, d.min(axis=1))
    return idx[gap <= TOUCH_DISTANCE]
