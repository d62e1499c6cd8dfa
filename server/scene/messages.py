"""The scene's outgoing messages: model, posture and scene (docs/scenes.md, "Public API").

The functions take the :class:`~prehension.server.scene.core.Scene` first and are
bound as its methods; :func:`posture_frames` is the service's per-frame publish path.
The model message is :func:`prehension.kinematics.wire.model_message`'s.
"""

from __future__ import annotations

import numpy as np

from prehension import protocol
from prehension.kinematics import wire
from prehension.protocol.fields import to_plain


def model_message(scene, actor: str) -> protocol.Model:
    """The actor's model (kinematics, sensors, volumes) at its base pose."""
    a = scene._actor(actor)
    return wire.model_message(actor, a.model, a.base)


def posture_message(scene, actor: str, t_ns: int | None = None,
                    source: protocol.SourceFrame | None = None) -> protocol.Posture:
    """The actor's posture now; each call takes the actor's next ``seq``. ``source``:
    the glove frame that drove it, if any."""
    a = scene._actor(actor)
    a.seq += 1
    return protocol.Posture(actor, a.seq, scene.t_ns() if t_ns is None else t_ns, a.q, a.frames.positions,
                            a.spheres, a.active_flags(), {s: h.state() for s, h in a.hands.items()}, source)


def posture_frames(scene, actor: str, t_ns: int, source: protocol.SourceFrame | None = None) -> list[bytes]:
    """``protocol.encode(posture_message(actor, t_ns, source))`` in one pass
    (protocol.encode_posture: same checks, same bytes, a third of the cost); takes
    the actor's next ``seq`` likewise. The service publishes every posture this way."""
    a = scene._actor(actor)
    a.seq += 1
    return protocol.encode_posture(actor, a.seq, t_ns, a.q, a.frames.positions, a.spheres, a.active_flags(),
                                   {s: h.state() for s, h in a.hands.items()}, source)


def posture_key(scene, actor: str) -> tuple:
    """Changes whenever what :func:`posture_message` would say changes (apart from
    seq and time): the posture version and each hand's state and contacts."""
    a = scene._actor(actor)
    return (a.version,) + tuple(
        (h.phase, h.object, h.strategy, None if h.active is None else np.asarray(h.active).tobytes())
        for h in a.hands.values())


def posture_messages(scene, t_ns: int | None = None) -> list[protocol.Posture]:
    """Every actor's :func:`posture_message`."""
    return [posture_message(scene, name, t_ns) for name in scene.actors]


def scene_message(scene, t_ns: int | None = None) -> protocol.Scene:
    """The scene now. Each object's SceneObject is kept and reused while the object,
    its pose and its primary holder stay the same (the server sends this at every
    tick in which a held object moved; most objects did not)."""
    objects, cache = [], {}
    for name in scene.object_names():
        obj = scene.get_object(name)
        holders = scene.held_by.get(name, [])
        holder = holders[0][0] if holders else None
        kept = scene._scene_objects.get(name)
        if kept is not None and kept[0] is obj and kept[1] is obj._pose and kept[2] == holder:
            record = kept[3]
        else:
            params = kept[3].params if kept is not None and kept[0] is obj else to_plain(obj.to_params())
            record = protocol.SceneObject(name, obj.shape, params, obj._pose, holder)
        cache[name] = (obj, obj._pose, holder, record)
        objects.append(record)
    scene._scene_objects = cache
    return protocol.Scene(scene.t_ns() if t_ns is None else t_ns, tuple(scene.actors), tuple(objects))
