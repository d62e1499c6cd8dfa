"""`prehension ik`: solve hand-center IK for one target in the actor's body frame."""

from __future__ import annotations

import argparse

from prehension.cli import CliError, finite_float, print_json
from prehension.commands.model import add_actor_size_arguments, build


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Solve the arm posture that brings one hand's hand-center frame (X along the "
                          "fingers, Z out of the palm) to a target given in the actor's body frame "
                          "(the exported URDF's root: X forward, Y left, Z up, origin on the floor). "
                          "Without --rpy or --quat only the position is solved. Exit status 0 when "
                          "the target is reached (1 mm, 1 degree), 1 when not (the closest posture "
                          "found is still printed), 2 on bad input.")
    parser.add_argument("--side", choices=("right", "left"), default="right")
    parser.add_argument("--position", type=finite_float, nargs=3, required=True, metavar=("X", "Y", "Z"),
                        help="target hand-center position, metres")
    orient = parser.add_mutually_exclusive_group()
    orient.add_argument("--rpy", type=finite_float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                        help="target orientation, degrees, R = Rz(yaw) Ry(pitch) Rx(roll)")
    orient.add_argument("--quat", type=finite_float, nargs=4, metavar=("W", "X", "Y", "Z"),
                        help="target orientation as a quaternion, scalar first")
    parser.add_argument("--orientation-weight", type=finite_float, default=None, metavar="W",
                        help="0 position only ... 1 full pose (default 1 with an orientation, else 0)")
    add_actor_size_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def run(args: argparse.Namespace) -> int:
    from prehension.kinematics.spatial import matrix_to_quat, matrix_to_rpy, quat_to_matrix, rpy_to_matrix
    from prehension.server.ik import ArmIK, IKError, pose_from

    model = build(args)
    if args.rpy is not None:
        rotation = rpy_to_matrix(*args.rpy)
    elif args.quat is not None:
        try:
            rotation = quat_to_matrix(*args.quat)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    else:
        rotation = None
    weight = args.orientation_weight
    if weight is None:
        weight = 0.0 if rotation is None else 1.0
    if not 0.0 <= weight <= 1.0:
        raise CliError("--orientation-weight must be between 0 and 1")
    target = pose_from(args.position, rotation)
    solver = ArmIK(model, args.side, orientation_weight=weight)
    try:
        result = solver.solve(target)
    except IKError as exc:
        raise CliError(str(exc)) from None
    arm = solver.chain.dofs
    reached = result.hand_center
    data = {
        "side": args.side,
        "target": {"position": list(args.position), "orientation_weight": weight,
                   "rotation": None if rotation is None else rotation.tolist()},
        "success": result.success,
        "reason": result.reason,
        "position_error_m": result.position_error,
        "orientation_error_deg": result.orientation_error_deg if rotation is not None else None,
        "iterations": result.iterations,
        "dofs_deg": {model.dof_names[i]: float(result.posture[i]) for i in arm},
        "hand_center": {"position": reached[:3, 3].tolist(), "quat_wxyz": list(matrix_to_quat(reached[:3, :3])),
                        "rpy_deg": list(matrix_to_rpy(reached[:3, :3])), "matrix": reached.tolist()},
        "frame": "actor body frame (URDF root 'body')",
        "height": model.height,
    }
    if args.json:
        print_json(data)
        return 0 if result.success else 1
    status = "reached" if result.success else f"NOT reached ({result.reason})"
    print(f"{args.side} hand center {status}: position error {result.position_error * 1000:.2f} mm"
          + (f", orientation error {result.orientation_error_deg:.2f} deg" if rotation is not None else "")
          + f", {result.iterations} iterations")
    for name, value in data["dofs_deg"].items():
        print(f"  {name:24s} {value:8.2f} deg")
    p = reached[:3, 3]
    print(f"  reached: x={p[0]:+.4f} y={p[1]:+.4f} z={p[2]:+.4f} m, rpy="
          + " ".join(f"{v:.2f}" for v in data["hand_center"]["rpy_deg"]) + " deg")
    return 0 if result.success else 1
