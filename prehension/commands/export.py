"""`prehension export`: the model as URDF (recordings as BVH/glTF/CSV come with the recorder)."""

from __future__ import annotations

import argparse
from pathlib import Path

from prehension.cli import CliError
from prehension.commands.model import add_actor_size_arguments, build


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="format", metavar="FORMAT", required=True)
    urdf = sub.add_parser("urdf", help="one side's arm and hand chain as URDF, rooted at the body frame",
                          description="Write one side's arm and hand chain as URDF (revolute joints, "
                                      "limits in radians, hand center as a fixed frame).")
    urdf.add_argument("--side", choices=("right", "left"), default="right")
    add_actor_size_arguments(urdf)
    urdf.add_argument("-o", "--output", required=True, metavar="FILE", help="URDF file to write ('-' for stdout)")
    urdf.set_defaults(run=run_urdf)


def run_urdf(args: argparse.Namespace) -> int:
    from server.urdf import to_urdf

    text = to_urdf(build(args), args.side)
    if args.output == "-":
        print(text, end="")
        return 0
    path = Path(args.output)
    try:
        path.write_text(text)
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror}") from None
    return 0


def run(args: argparse.Namespace) -> int:  # pragma: no cover - a subcommand is required
    raise CliError("choose a format")
