"""Offscreen drawing of actors with matplotlib (Agg): bones, sensor spheres, volumes.

Used by the demo and the renderer; import it only where a picture is made (matplotlib
is slow to import).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def _clip() -> dict:
    """``axlim_clip=True`` where matplotlib has it (3.10+): artists outside the axis limits
    are not drawn, which close-ups (``prehension render --look``) need; older versions
    draw everything."""
    import matplotlib

    major, minor = (int(p) for p in matplotlib.__version__.split(".")[:2])
    return {"axlim_clip": True} if (major, minor) >= (3, 10) else {}


def new_figure(width_px: int = 900, height_px: int = 700):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width_px / 100, height_px / 100), dpi=100)
    ax = fig.add_subplot(projection="3d")
    return fig, ax


def draw_actor(ax, joint_parent: np.ndarray, joints: np.ndarray, spheres: np.ndarray | None = None,
               active: Sequence[bool] | None = None, color: str = "tab:blue", label: str | None = None,
               scale: float = 1.0) -> None:
    """Draw bones from each joint to its parent, and sensor centres sized by radius.

    joints: (J, 3) world metres; spheres: (m, 4) x, y, z, radius; active: (m,) touching
    (drawn red); scale: marker size factor (1 suits a ~1 m wide view at 900 px).
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    segs = [(joints[p], joints[j]) for j, p in enumerate(joint_parent) if p >= 0]
    # one collection for all bones: one artist instead of ~80 (drawing a GIF frame is
    # dominated by artist count)
    if segs:
        ax.add_collection3d(Line3DCollection(segs, colors=color, linewidths=1.5, label=label, **_clip()))
    if spheres is not None and len(spheres):
        act = np.zeros(len(spheres), bool) if active is None else np.asarray(active, bool)
        size = (spheres[:, 3] * 1500 * scale) ** 2 / 40
        ax.scatter(*spheres[~act, :3].T, s=size[~act], color="0.6", alpha=0.5, depthshade=False, **_clip())
        if act.any():
            ax.scatter(*spheres[act, :3].T, s=size[act], color="tab:red", alpha=0.9, depthshade=False,
                       zorder=5, **_clip())


def equal_axes(ax, points: np.ndarray, margin: float = 0.1) -> None:
    """Same scale on X, Y and Z around ``points`` (k, 3)."""
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, color: str = "tab:blue", alpha: float = 0.5,
              label: str | None = None) -> None:
    """Draw a triangle mesh: vertices (v, 3) world metres, faces (f, 3) indices."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    poly = Poly3DCollection(vertices[faces], facecolor=color, edgecolor="none", alpha=alpha, label=label,
                            **_clip())
    ax.add_collection3d(poly)
