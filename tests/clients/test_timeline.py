"""The timeline: models before postures, sample and hold, frame numbering."""

from __future__ import annotations

import numpy as np
import pytest

from prehension import protocol
from prehension.clients.errors import ExportError
from prehension.protocol.recording import RecordingWriter
from prehension.clients.timeline import frame_times, load_timeline
from prehension.kinematics.model import build_model
from tests.support.clients import T0_NS, base_pose, model_message, posture_message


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
