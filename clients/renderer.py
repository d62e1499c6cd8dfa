"""Offscreen rendering (matplotlib Agg) of timeline frames to PNG or GIF.

A frame shows every chosen actor's bones (one colour per actor), its body volumes
(grey, translucent, from the kinematic tree of its model message), its sensor spheres
(grey, red while touching), the scene's objects as meshes (blue, orange while held),
and a title with the time and each hand's phase. The camera and the axis limits are
the same for every frame of a file (fitted to everything drawn in all frames), so a
GIF does not jitter. GIFs are assembled with Pillow.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from prehension import protocol
from prehension.clients.errors import ClientError, ExportError
from prehension.clients.timeline import Snapshot, actor_model, object_mesh
from prehension.kinematics.fk import forward_kinematics, volume_poses
from prehension.objects import make_object

log = logging.getLogger(__name__)

__all__ = ["RenderOptions", "render", "scene_bounds"]

_ACTOR_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")


class RenderOptions:
    """Picture settings: ``size`` (width, height) pixels, camera ``elev``/``azim``
    degrees, GIF ``fps``, ``margin`` metres around what is drawn."""

    def __init__(self, size: tuple[int, int] = (900, 700), elev: float = 18.0, azim: float = -60.0,
                 fps: float = 10.0, margin: float = 0.1,
                 look: tuple[float, float, float, float] | None = None) -> None:
        self.size, self.elev, self.azim, self.fps, self.margin = size, elev, azim, fps, margin
        #: (x, y, z, half) metres: view a cube of half-size ``half`` around a point
        #: instead of fitting everything (a close-up of a hand)
        self.look = look


def scene_bounds(snapshots: list[Snapshot]) -> np.ndarray:
    """(k, 3) points that must be in view: every joint, each actor's floor point (its
    base), and every object centre."""
    points = [np.zeros((1, 3))]
    for snap in snapshots:
        for a in snap.actors:
            if a.posture is not None:
                points.append(np.asarray(a.posture.joints, float))
                points.append(np.asarray(a.model.base, float)[None, :3, 3])
        if snap.scene is not None:
            points += [np.asarray(o.pose, float)[None, :3, 3] for o in snap.scene.objects]
    pts = np.concatenate(points)
    if len(snapshots) and len(pts) > 1:
        pts = pts[1:]  # the origin only when nothing else is drawn
    return pts


def _draw(ax, snap: Snapshot, meshes: dict, colors: dict[str, str], t0_ns: int, marker_scale: float) -> None:
    from prehension.clients.drawing import draw_actor, draw_mesh

    if snap.scene is not None:
        for obj in snap.scene.objects:
            key = (obj.name, obj.shape, repr(obj.params), np.asarray(obj.pose).tobytes())
            if key not in meshes:
                meshes[key] = object_mesh(obj)
            mesh = meshes[key]
            label = obj.name + (f" (held by {obj.held_by})" if obj.held_by else "")
            if mesh is None:
                ax.scatter(*np.asarray(obj.pose)[:3, 3], marker="x", color="k", label=label)
                continue
            draw_mesh(ax, np.asarray(mesh.vertices), np.asarray(mesh.faces),
                      color="tab:orange" if obj.held_by else "steelblue", alpha=0.55, label=label)
    phases = []
    for state in snap.actors:
        p = state.posture
        if p is None:
            continue
        for vertices, faces in _body_meshes(state.model, p, meshes):
            draw_mesh(ax, vertices, faces, color="0.75", alpha=0.25)
        draw_actor(ax, np.asarray(state.model.joint_parents), np.asarray(p.joints, float),
                   np.asarray(p.sensors, float), np.asarray(p.active, bool), color=colors[state.name],
                   label=state.name, scale=marker_scale)
        hands = ", ".join(f"{side[0].upper()}: {h.phase}" + (f" {h.object}" if h.object else "")
                          for side, h in sorted(p.hands.items(), reverse=True))
        phases.append(f"{state.name} [{hands}]" if hands else state.name)
    title = f"t = {(snap.t_ns - t0_ns) / 1e9:.2f} s"
    if phases:
        title += "   " + "   ".join(phases)
    ax.set_title(title, fontsize=9)


def _body_meshes(model: protocol.Model, posture: protocol.Posture, cache: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """World meshes of the actor's body volumes (torso, neck, head, upper arms,
    forearms, palms) at the posture's DOFs, from the kinematic tree of its model message
    (:func:`prehension.clients.timeline.actor_model`); none when there is no usable tree
    (an old recording whose layout is not this version's model: only bones are drawn)."""
    try:
        ref = actor_model(model)
    except ExportError as exc:
        if ("no tree", id(model)) not in cache:
            cache[("no tree", id(model))] = model
            log.warning("%s: body volumes not drawn", exc)
        return []
    key = ("volumes", id(ref))
    if key not in cache:
        cache[key] = (ref, [make_object(v.shape, v.params).mesh() for v in ref.volumes])
    local = cache[key][1]
    base = np.asarray(model.base, float)
    poses = volume_poses(ref, forward_kinematics(ref, np.asarray(posture.dofs, float), base), base)
    out = []
    for mesh, pose in zip(local, poses):
        v = np.asarray(mesh.vertices) @ pose[:3, :3].T + pose[:3, 3]
        out.append((v, np.asarray(mesh.faces)))
    return out


def render(snapshots: list[Snapshot], out: str | Path, options: RenderOptions | None = None,
           t0_ns: int | None = None) -> list[Path]:
    """Draw ``snapshots`` into ``out``: ``.gif`` an animation of all of them; ``.png``
    one picture per snapshot (``out`` itself for one, ``<stem>_<k>.png`` for several).
    ``t0_ns`` is the time shown as 0 (default the first snapshot's). Returns the files
    written. Raises ClientError for another suffix or an empty selection."""
    from prehension.clients.drawing import equal_axes, new_figure

    opts = options or RenderOptions()
    out = Path(out)
    kind = out.suffix.lower()
    if kind not in (".png", ".gif"):
        raise ClientError(f"output must end in .png or .gif, got {out.name!r}")
    if not snapshots:
        raise ClientError("no frame to render")
    t0 = snapshots[0].t_ns if t0_ns is None else t0_ns
    names = sorted({a.name for s in snapshots for a in s.actors})
    colors = {n: _ACTOR_COLORS[i % len(_ACTOR_COLORS)] for i, n in enumerate(names)}
    if opts.look is None:
        bounds = scene_bounds(snapshots)
        margin = opts.margin
    else:
        x, y, z, half = opts.look
        bounds = np.array([[x - half, y - half, z - half], [x + half, y + half, z + half]])
        margin = 0.0
    half_extent = (bounds.max(axis=0) - bounds.min(axis=0)).max() / 2 + margin
    # sensor markers at ~0.7 of their true size (the axes span ~0.7 of the figure's
    # height): neighbouring sensors overlap, smaller markers keep the fingers readable
    marker_scale = 1.0 / max(half_extent, 1e-3) * opts.size[1] / 700
    fig, ax = new_figure(*opts.size)
    meshes: dict = {}
    images = []
    written: list[Path] = []
    try:
        for k, snap in enumerate(snapshots):
            ax.cla()
            _draw(ax, snap, meshes, colors, t0, marker_scale)
            equal_axes(ax, bounds, margin)
            ax.view_init(elev=opts.elev, azim=opts.azim)
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                ax.legend(handles, labels, loc="upper left", fontsize=8)
            fig.canvas.draw()
            rgba = np.asarray(fig.canvas.buffer_rgba())
            if kind == ".gif":
                images.append(rgba[..., :3].copy())
            else:
                path = out if len(snapshots) == 1 else out.with_name(f"{out.stem}_{k:04d}.png")
                _save_png(rgba, path)
                written.append(path)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    if kind == ".gif":
        _save_gif(images, out, opts.fps)
        written.append(out)
    return written


def _save_png(rgba: np.ndarray, path: Path) -> None:
    from PIL import Image

    try:
        Image.fromarray(rgba[..., :3]).save(path)
    except OSError as exc:
        raise ClientError(f"cannot write {path}: {exc}") from None


def _save_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from PIL import Image

    pictures = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
    try:
        pictures[0].save(path, save_all=True, append_images=pictures[1:], loop=0,
                         duration=max(20, int(round(1000 / fps))), optimize=False)
    except OSError as exc:
        raise ClientError(f"cannot write {path}: {exc}") from None
