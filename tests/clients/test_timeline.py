"""The timeline: models before postures, sample and hold, frame numbering."""

from __future__ import annotations

import numpy as np
import pytest

from prehension import protocol
from prehension.clients.errors import ExportError
from prehension.clients.timeline import Timeline, actor_model, frame_times, load_timeline
from prehension.kinematics.model import build_model
from prehension.kinematics.wire import model_message
from prehension.protocol.recording import RecordingWriter
from tests.support.clients import T0_NS, base_pose, posture_message


def test_postures_unlike_their_model_or_without_one_are_skipped(tmp_path):
    model = build_model()
    base = base_pose()
    q = model.rest_posture()
    path = tmp_path / "t.rec"
    wrong = protocol.Posture("ann", 3, T0_NS + 3 * 10**8, np.zeros(2), np.zeros((1, 3)),
                             np.zeros((0, 4)), np.zeros(0, bool))  # wrong sizes
    with RecordingWriter(path) as w:
        # before any model (a recorder that joined between the server's models): kept
        w.write_message(posture_message("ann", model, base, q, 0, T0_NS))
        w.write_message(protocol.Posture("ann", 9, T0_NS + 10**7, *(getattr(wrong, f) for f in
                                                                    ("dofs", "joints", "sensors", "active"))))
        w.write_message(posture_message("bob", model, base, q, 0, T0_NS))  # bob never gets a model
        w.write_message(model_message("ann", model, base))
        w.write_message(posture_message("ann", model, base, q, 2, T0_NS + 2 * 10**8))
        w.write_message(posture_message("ann", model, base, q, 1, T0_NS + 1 * 10**8))  # out of order
        w.write_message(wrong)
    tl = load_timeline(path)
    assert [p.seq for p in tl.postures["ann"]] == [0, 1, 2]
    assert tl.invalid == 3  # the two of the wrong size, bob's
    assert tl.actors == ["ann"]
    assert tl.posture_at("ann", T0_NS + 15 * 10**7).seq == 1  # sample and hold
    assert tl.posture_at("ann", T0_NS - 1) is None
    assert list(frame_times(tl, 10)) == [T0_NS, T0_NS + 10**8, T0_NS + 2 * 10**8]
    snap = tl.snapshot(T0_NS + 10**9)
    assert snap.actors[0].posture.seq == 2 and snap.scene is None


def test_empty_recording_has_no_frames(tmp_path):
    path = tmp_path / "e.rec"
    RecordingWriter(path).close()
    tl = load_timeline(path)
    with pytest.raises(ExportError, match="no posture"):
        frame_times(tl, 10)
    with pytest.raises(ExportError, match="no actor"):
        tl.check_actors(None)


def _without_tree(msg: protocol.Model, **changes) -> protocol.Model:
    """The model message an older server sent: the base keys only."""
    fields = dict(actor=msg.actor, dof_names=msg.dof_names, dof_limits=msg.dof_limits,
                  joint_names=msg.joint_names, joint_parents=msg.joint_parents,
                  sensor_names=msg.sensor_names, sensor_joint=msg.sensor_joint, height=msg.height,
                  base=msg.base)
    fields.update(changes)
    return protocol.Model(**fields)


def test_actor_model_comes_from_the_message_tree(caplog):
    model = build_model(1.6, 0.2)
    msg = model_message("ann", model, base_pose())
    with caplog.at_level("WARNING"):
        got = actor_model(msg)
    assert not caplog.records
    assert got.hand_length == pytest.approx(0.2) and got.joint_names == model.joint_names
    assert actor_model(msg) is got  # cached per message


def test_an_old_recording_falls_back_to_the_model_rebuilt_from_its_height(caplog):
    model = build_model(1.6)
    old = _without_tree(model_message("ann", model, base_pose()))
    with caplog.at_level("WARNING"):
        got = actor_model(old)
        assert actor_model(old) is got
    assert got.joint_names == model.joint_names and got.height == 1.6
    assert len(caplog.records) == 1 and "no kinematic tree" in caplog.records[0].getMessage()
    other = _without_tree(model_message("ann", model, base_pose()),
                          joint_names=("x",) + model.joint_names[1:])
    for _ in range(2):
        with pytest.raises(ExportError, match="older server version"):
            actor_model(other)


def test_repeated_equal_models_are_kept_as_one_object():
    model = build_model()
    tl = Timeline()
    first = model_message("ann", model, base_pose())
    tl.feed(T0_NS, first)
    tl.feed(T0_NS + 10**9, model_message("ann", model, base_pose()))
    tl.feed(T0_NS + 2 * 10**9, model_message("ann", model, base_pose((1.0, 0.0, 0.0))))
    (_, a), (_, b), (_, c) = tl.models["ann"]
    assert a is first and b is first and c is not first and c.base[0, 3] == 1.0
