"""The renderer draws what the frames hold: pixels of actors, touching sensors, held objects."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from prehension import protocol
from prehension.clients.errors import ClientError
from prehension.clients.renderer import RenderOptions, render
from prehension.clients.timeline import frame_times, load_timeline, parse_frames
from tests.support.clients import write_recording


@pytest.fixture(scope="module")
def timeline(tmp_path_factory):
    path = tmp_path_factory.mktemp("render") / "r.rec"
    write_recording(path, n_frames=10)
    return load_timeline(path)


def _orange(img: np.ndarray) -> int:
    """Pixels of the held colour (tab:orange, half transparent over white or grey)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((r - b > 80) & (r - g > 40) & (r > 180)).sum())


def _count(img: np.ndarray, rgb, tol=40) -> int:
    return int((np.abs(img[..., :3].astype(int) - rgb).max(axis=-1) < tol).sum())


def test_png_shows_actor_sensor_and_held_object(timeline, tmp_path):
    t = frame_times(timeline, 30)
    late = timeline.snapshot(int(t[-1]))
    early = timeline.snapshot(int(t[0]))
    out = render([late], tmp_path / "late.png", RenderOptions(size=(500, 400)))
    assert out == [tmp_path / "late.png"]
    img = np.asarray(Image.open(out[0]))
    assert img.shape[:2] == (400, 500)
    assert _count(img, (31, 119, 180)) > 200  # tab:blue bones
    assert _orange(img) > 20  # orange: the cup is held at the end
    render([early], tmp_path / "early.png", RenderOptions(size=(500, 400)))
    img_early = np.asarray(Image.open(tmp_path / "early.png"))
    assert _orange(img_early) < 5  # not held yet: blue, no orange


def test_gif_has_one_picture_per_frame(timeline, tmp_path):
    t = frame_times(timeline, 30)
    chosen = parse_frames("0:10:3", len(t))
    assert chosen == [0, 3, 6, 9]
    render([timeline.snapshot(int(t[i])) for i in chosen], tmp_path / "a.gif", RenderOptions(size=(320, 240)))
    gif = Image.open(tmp_path / "a.gif")
    assert gif.n_frames == 4 and gif.size == (320, 240)


def test_several_pngs_are_numbered(timeline, tmp_path):
    t = frame_times(timeline, 30)
    out = render([timeline.snapshot(int(x)) for x in t[:2]], tmp_path / "f.png", RenderOptions(size=(200, 200)))
    assert out == [tmp_path / "f_0000.png", tmp_path / "f_0001.png"]


def test_bad_requests():
    with pytest.raises(ClientError, match="png or .gif"):
        render([], "x.jpg")
    with pytest.raises(ClientError, match="no frame"):
        render([], "x.png")
    for spec in ("a:b", "1:2:0", "5:5", "99", "1:2:3:4"):
        with pytest.raises(ClientError):
            parse_frames(spec, 10)
    assert parse_frames("-1", 10) == [9] and parse_frames("::4", 10) == [0, 4, 8]


def _changed(a, b) -> int:
    """Pixels that differ between two pictures."""
    x, y = (np.asarray(Image.open(p))[..., :3].astype(int) for p in (a, b))
    return int((np.abs(x - y).max(axis=-1) > 3).sum())


def test_body_volumes_come_from_the_model_message(timeline, tmp_path, caplog):
    snap = timeline.snapshot(timeline.span()[1])
    state = snap.actors[0]
    assert state.model.has_tree and state.model.volumes
    opts = RenderOptions(size=(300, 300))
    render([snap], tmp_path / "body.png", opts)
    state.model = dataclasses.replace(state.model, volumes=())  # a tree without volumes
    render([snap], tmp_path / "bones.png", opts)
    assert _changed(tmp_path / "body.png", tmp_path / "bones.png") > 300  # torso, head, arms
    # an old recording of a layout this version does not build: bones only, and a warning
    m = state.model
    state.model = protocol.Model(m.actor, m.dof_names, m.dof_limits, ("x",) + m.joint_names[1:],
                                 m.joint_parents, m.sensor_names, m.sensor_joint, m.height, m.base)
    with caplog.at_level("WARNING"):
        render([snap], tmp_path / "old.png", opts)
    assert _changed(tmp_path / "old.png", tmp_path / "bones.png") == 0
    assert any("body volumes not drawn" in r.getMessage() for r in caplog.records)
