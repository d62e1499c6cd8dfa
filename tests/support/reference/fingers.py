"""The finger-by-finger bisection the batched live blocking replaced: the oracle of
``prehension.server.live.fingers.blocked_fingers`` and ``kernels.live.block_groups``."""

from __future__ import annotations

import numpy as np

from prehension.kinematics.model import FINGER_NAMES, HAND_DOFS, PREFIX
from prehension.server.sensors.hand import hand_kinematics, hand_sensor_centres

#: How far a blocked live finger may end inside something: 0.1 mm (docs/server.md; the
#: bisection's slack), written here, not read from the code under test, so that loosening
#: the code's tolerance fails the equivalence tests.
LIVE_SLACK = 1e-4


def reference_blocked_fingers(a, side, q_goal, obstacles, spheres):
    """The original one-finger-at-a-time bisection (returns the posture, no refresh)."""
    hk = hand_kinematics(a.model, side)
    wrist_R, wrist_p = a.frames.rotations[hk.wrist], a.frames.positions[hk.wrist]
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

        def free(fr):
            trial = np.repeat(q[None], len(fr), axis=0)
            trial[:, dofs] = q0[dofs] + fr[:, None] * (q_goal[dofs] - q0[dofs])
            c = hand_sensor_centres(hk, trial, wrist_R, wrist_p)[:, own]
            r = hk.sensor_radius[own]
            ok = np.ones(len(fr), bool)
            flat = c.reshape(-1, 3)
            for o in obstacles:
                d = o.query(flat).distance.reshape(len(fr), -1) - r
                ok &= np.all(d >= -LIVE_SLACK, axis=1)
            if len(spheres):
                d = np.linalg.norm(c[:, :, None, :] - spheres[None, None, :, :3], axis=-1) - r[None, :, None] \
                    - spheres[None, None, :, 3]
                ok &= np.all(d >= -LIVE_SLACK, axis=(1, 2))
            return ok

        ok = free(fractions)
        if ok.all():
            q[dofs] = q_goal[dofs]
            continue
        k = int(np.argmin(ok))
        if k == 0:
            continue
        lo, hi = fractions[k - 1], fractions[k]
        sub = lo + (hi - lo) * np.linspace(0.0, 1.0, 9)
        ok2 = free(sub)
        best = sub[int(np.flatnonzero(ok2)[-1])] if ok2.any() else lo
        q[dofs] = q0[dofs] + best * (q_goal[dofs] - q0[dofs])
    return q
