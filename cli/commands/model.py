"""`prehension model`: print the articulated human model."""

from __future__ import annotations

import argparse

from prehension.cli import CliError, positive_float, print_json


def add_actor_size_arguments(parser: argparse.ArgumentParser, flag: str = "--height") -> None:
    parser.add_argument(flag, type=positive_float, default=1.75, dest="height", metavar="M",
                        help="actor stature in metres (default 1.75)")
    parser.add_argument("--hand-length", type=positive_float, default=None, metavar="M",
                        help="hand length in metres (default 0.108 x height)")


def configure(parser: argparse.ArgumentParser) -> None:
    add_actor_size_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def build(args: argparse.Namespace):
    from prehension.kinematics.model import ModelError, build_model

    try:
        return build_model(args.height, args.hand_length)
    except ModelError as exc:
        raise CliError(str(exc)) from None


def describe_model(model) -> dict:
    from prehension.kinematics.fk import forward_kinematics, sensor_spheres

    rest = forward_kinematics(model, model.rest_posture())
    spheres = sensor_spheres(model, rest)
    return {
        "height": model.height,
        "hand_length": model.hand_length,
        "dofs": [{"name": n, "limits_deg": model.dof_limits[i].tolist(), "joint": model.joint_names[model.dof_joint[i]]}
                 for i, n in enumerate(model.dof_names)],
        "joints": [{"name": n, "parent": (model.joint_names[p] if p >= 0 else None),
                    "dof": (model.dof_names[d] if d >= 0 else None),
                    "offset": model.joint_offset[j].tolist(), "axis": model.joint_axis[j].tolist(),
                    "rest_position": rest.positions[j].tolist()}
                   for j, (n, p, d) in enumerate(zip(model.joint_names, model.joint_parent, model.joint_dof))],
        "sensors": [{"name": n, "joint": model.joint_names[model.sensor_joint[i]],
                     "radius": float(model.sensor_radius[i]), "rest_center": spheres[i, :3].tolist()}
                    for i, n in enumerate(model.sensor_names)],
        "volumes": [{"name": v.name, "shape": v.shape, "params": v.params,
                     "joint": (model.joint_names[v.joint] if v.joint >= 0 else None),
                     "local_pose": v.local_pose.tolist()} for v in model.volumes],
        "couplings": [{"dof": "r_thumb_twist", "driver": "r_thumb_pivot", "ratio": _ratio()},
                      {"dof": "l_thumb_twist", "driver": "l_thumb_pivot", "ratio": _ratio()}],
    }


def _ratio() -> float:
    from prehension.kinematics.model import THUMB_TWIST_PER_PIVOT

    return THUMB_TWIST_PER_PIVOT


def run(args: argparse.Namespace) -> int:
    model = build(args)
    data = describe_model(model)
    if args.json:
        print_json(data)
        return 0
    hc = {j["name"]: j["rest_position"] for j in data["joints"] if j["name"].endswith("hand_center")}
    print(f"actor: height {model.height:.3f} m, hand length {model.hand_length:.3f} m")
    print(f"{model.n_dofs} DOFs ({model.n_dofs // 2} per side: 11 arm + 23 hand), "
          f"{len(model.joint_names)} joints, {len(model.sensor_names)} sensors, {len(model.volumes)} body volumes")
    for name, p in hc.items():
        print(f"{name} at rest: x={p[0]:+.3f} y={p[1]:+.3f} z={p[2]:+.3f} m (body frame)")
    print("run with --json for the whole model")
    return 0
