"""The one bridge between an :class:`~prehension.kinematics.model.ActorModel` and the
wire's ``model/<actor>`` message (:class:`prehension.protocol.Model`).
"""

from __future__ import annotations

import numpy as np

from prehension import protocol
from prehension.kinematics.model import ActorModel


def model_message(actor: str, model: ActorModel, base: np.ndarray) -> protocol.Model:
    """The ``model/<actor>`` message of ``model`` standing at ``base`` (4, 4) world pose."""
    m = model
    return protocol.Model(actor, m.dof_names, m.dof_limits, m.joint_names, tuple(int(p) for p in m.joint_parent),
                          m.sensor_names, tuple(int(j) for j in m.sensor_joint), m.height, base)
