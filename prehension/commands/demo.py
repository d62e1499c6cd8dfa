"""`prehension demo`: the README's main job.

Today it shows the human model and the hand-center IK at work: both hands of an actor
reach a box held in front of the body (6-D targets on two opposite faces), the figures
of the solve are printed, and a picture of rest and reached postures is written.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from prehension.cli import CliError, positive_float


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo", metavar="DIR", help="where to write the picture (default out/demo)")
    parser.add_argument("--height", type=positive_float, default=1.75, metavar="M", help="actor stature, metres")
    parser.add_argument("--headless", action="store_true", help="accepted for compatibility; the demo is offscreen today")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from server.ik import ArmIK, pose_from
    from server.kinematics import forward_kinematics, sensor_spheres
    from server.model import ModelError, build_model

    try:
        model = build_model(args.height)
    except ModelError as exc:
        raise CliError(str(exc)) from None
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create {out}: {exc.strerror}") from None

    print(f"[1/3] actor: {model.height:.2f} m, hand {model.hand_length * 100:.1f} cm, "
          f"{model.n_dofs} DOFs, {len(model.sensor_names)} sphere sensors")
    # A 20 cm box 40 cm in front of the chest: each palm faces it from one side, fingers forward.
    centre = np.array([0.40, 0.0, 0.60 * model.height])
    half = 0.10
    right = pose_from(centre + [0, -half, 0], np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float))  # palm +Y
    left = pose_from(centre + [0, half, 0], np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float))  # palm -Y
    q = model.rest_posture()
    print("[2/3] solving both hands (first run compiles the IK kernel, a few seconds)")
    for side, target in (("right", right), ("left", left)):
        ik = ArmIK(model, side)
        ik.solve(target, q)  # warm-up: compile / load the kernel cache
        t0 = time.perf_counter()
        result = ik.solve(target, q)
        dt = time.perf_counter() - t0
        print(f"      {side:5s} hand: {result.reason}, error {result.position_error * 1000:.2f} mm / "
              f"{result.orientation_error_deg:.2f} deg, {result.iterations} iterations, {dt * 1000:.2f} ms")
        q = result.posture

    from clients.drawing import draw_actor, equal_axes, new_figure

    fig, ax = new_figure()
    rest = forward_kinematics(model, model.rest_posture())
    reach = forward_kinematics(model, q)
    draw_actor(ax, model.joint_parent, rest.positions, color="0.7", label="rest")
    draw_actor(ax, model.joint_parent, reach.positions, sensor_spheres(model, reach), label="reaching")
    corners = centre + half * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    ax.scatter(*corners.T, color="tab:orange", label="box corners")
    equal_axes(ax, np.vstack([rest.positions, reach.positions]))
    ax.view_init(elev=15, azim=-60)
    ax.legend(loc="upper left")
    picture = out / "reach.png"
    fig.savefig(picture)
    print(f"[3/3] wrote {picture}")
    return 0
