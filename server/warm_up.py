"""Load the server's compiled kernels before the loop starts (docs/server.md, "The loop").

Numba loads a kernel from its on-disk cache at the kernel's first call (~0.6 s for all of
them), and on a machine's first start (no cache yet) compiles it there, tens of seconds:
inside a running loop that would freeze glove frames and grasps. :func:`warm_up` makes
those first calls on throw-away scenes, with the argument types the service passes (a
specialization left out would still compile at the first real frame).
"""

from __future__ import annotations

import numpy as np

from prehension import protocol
from prehension.kinematics.model import build_model
from prehension.protocol.commands import parse_command
from prehension.server.ik import ArmIK
from prehension.server.live.mapping import GloveMapping
from prehension.server.scene import Scene
from prehension.server.sensors.hand import hand_kinematics, hand_sensor_centres


def warm_up() -> None:
    """Call every kernel a glove frame and a scripted grasp run (IK, hand sensors, the
    live glove frame, the planner, the closing). Pure computations; nothing is kept."""
    model = build_model()
    ArmIK(model, "right").solve(np.eye(4))
    hk = hand_kinematics(model, "right")
    hand_sensor_centres(hk, model.rest_posture()[None], np.eye(3), np.zeros(3))
    scene = Scene(quality=False)  # one glove frame, fingers closing on a ball
    scene.apply(parse_command("add_actor", {"name": "warm"}))
    hc = scene.actors["warm"].hand_center("right")
    scene.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.03},
                                             "position": (hc[:3, 3] + 0.04 * hc[:3, 2]).tolist()}))
    scene.drive_hand("warm", "right", hc, {"index_fl1": -60.0, "thumb_fl1": -30.0})
    values = np.zeros(16, np.float32)
    values[10:13] = scene.actors["warm"].base_inverse[:3] @ np.append(hc[:3, 3], 1.0)
    # through the wire and back: a decoded Hand's values are a read-only float32 array,
    # a type of its own to numba (a writeable one here would leave the service's
    # specialization of the kernel to compile at the first real glove frame)
    hand = protocol.decode(protocol.encode(protocol.Hand("warm", "warm", 0, 0, 0, True, values)))
    scene.drive_glove("warm", "right", hand.values, GloveMapping())
    # a scripted grasp, planned, reached and closed: the planner's and the closing's
    # kernels, which numba would otherwise load inside the first grasp's tick (~60 ms
    # frozen loop, glove frames waiting)
    scene = Scene(quality=False)
    scene.apply(parse_command("add_actor", {"name": "warm"}))
    scene.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.04},
                                             "position": [0.45, -0.25, 1.0]}))
    scene.apply(parse_command("grasp", {"actor": "warm", "object": "ball", "duration": 0.1}))
    for _ in range(20):
        scene.step(0.05)
