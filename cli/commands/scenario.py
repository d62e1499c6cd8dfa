"""`prehension scenario run FILE --out DIR [--rate HZ]`: a scenario, headless.

Runs the file's timeline at a fixed simulated rate as fast as the machine goes, writes
``DIR/recording.rec`` (protocol messages, docs/scenes.md) and ``DIR/summary.json``,
and prints progress (frames/s, simulated time) on stderr. A bad file is one line
``FILE:LINE: reason`` and exit 2; a command the scene refused while running is an
``error`` event in the summary and exit 1.
"""

from __future__ import annotations

import argparse
import sys

from prehension.cli import CliError, positive_float, print_json


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="scenario_command", metavar="ACTION", required=True)
    run = sub.add_parser("run", help="run a scenario file headless")
    run.add_argument("file", metavar="FILE", help="scenario TOML file (docs/scenarios.md)")
    run.add_argument("--out", required=True, metavar="DIR", help="directory for recording.rec and summary.json")
    run.add_argument("--rate", type=positive_float, default=None, metavar="HZ",
                     help="simulated tick rate (default: the file's rate, else 60)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument("--no-check", action="store_true",
                     help="skip the per-frame penetration check (faster; no penetration figures in the summary)")
    run.add_argument("--json", action="store_true", help="print the run's figures as one JSON document")
    run.set_defaults(run=_run)
    check = sub.add_parser("check", help="validate a scenario file and exit")
    check.add_argument("file", metavar="FILE")
    check.set_defaults(run=_check)


def _load(path: str):
    from prehension.server.scenario.file import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None


def _check(args: argparse.Namespace) -> int:
    scenario = _load(args.file)
    print(f"{args.file}: ok ({len(scenario.actors)} actors, {len(scenario.objects)} objects, "
          f"{len(scenario.timeline)} timeline entries, {scenario.duration:g} s)")
    return 0


def _run(args: argparse.Namespace) -> int:
    from prehension.server.scenario.runner import run_scenario

    scenario = _load(args.file)

    def progress(frame: int, sim: float, wall: float) -> None:
        if not args.quiet:
            fps = frame / wall if wall > 0 else 0.0
            print(f"frame {frame:6d}  sim {sim:7.2f} s  {fps:8.1f} frames/s", file=sys.stderr, flush=True)

    try:
        result = run_scenario(scenario, args.out, args.rate, progress=progress, check_penetration=not args.no_check)
    except OSError as exc:
        raise CliError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
    s = result.summary
    figures = {"frames": result.frames, "sim_time_s": result.sim_time, "wall_time_s": result.wall_time,
               "real_time_factor": result.sim_time / result.wall_time if result.wall_time > 0 else None,
               "messages": result.messages, "errors": result.errors, "grasps": len(s["grasps"]),
               "max_penetration_m": s["max_penetration_m"], "out": args.out}
    if args.json:
        print_json(figures)
    else:
        depth = "not checked" if args.no_check else f"{s['max_penetration_m'] * 1000:.2f} mm"
        print(f"{result.frames} frames, {result.sim_time:.2f} s simulated in {result.wall_time:.2f} s "
              f"({figures['real_time_factor'] or 0:.1f}x real time), {len(s['grasps'])} grasps, "
              f"max penetration {depth} -> {args.out}")
        for e in s["errors"]:
            print(f"error: {scenario.filename}:{e['line']}: {e['code']}: {e['message']}", file=sys.stderr)
    return 1 if result.errors else 0


def run(args: argparse.Namespace) -> int:
    """Fallback entry (cli.main calls the action's own function set by set_defaults)."""
    return _run(args) if getattr(args, "scenario_command", None) == "run" else _check(args)
