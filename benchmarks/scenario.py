"""Scenario speed: simulated time over wall time for 2-actor scenarios (issue 6: >= 20x).

    python benchmarks/scenario.py [--runs 5] [--rate 60] [--json] [FILE ...]

Default files: ``examples/give_and_back.toml`` and ``examples/frustum_two_actors.toml``
(two actors each). For each file, ``--runs`` headless runs (one untimed warm-up run
first: numba kernels load from their disk cache on first use), three ways:

* ``scene``: the scene alone (``Scene.apply`` + ``Scene.step``, grasp quality on),
  what the server's tick loop costs;
* ``runner``: ``run_scenario`` without writing: snapshots and protocol messages built,
  per-frame penetration check on (what ``prehension scenario run`` does, minus disk);
* ``runner+disk``: the same, writing recording.rec and summary.json to a temp dir;
* ``runner+disk, no check``: as ``prehension scenario run --no-check``.

Prints the median real-time factor (simulated seconds per wall second) of each, on
one core. Exit 0 whatever the figures (a miss is a finding).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(1, str(Path(__file__).resolve().parent))

from _common import median, single_core  # noqa: E402

single_core()

TARGET = 20.0


def scene_only(scenario, rate: float) -> float:
    from prehension.server.scene import Scene, SceneError

    scene = Scene()
    for c in scenario.setup_commands():
        scene.apply(c)
    timeline = list(scenario.timeline)
    dt = 1.0 / rate
    t0 = time.perf_counter()
    while scene.time < scenario.duration - 1e-9:
        while timeline and timeline[0][0] <= scene.time + 1e-9:
            try:
                scene.apply(timeline.pop(0)[1])
            except SceneError:
                pass
        scene.step(dt)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--rate", type=float, default=60.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    from prehension.server.scenario.file import load_scenario
    from prehension.server.scenario.runner import run_scenario

    root = Path(__file__).resolve().parent.parent
    files = args.files or [str(root / "examples/give_and_back.toml"), str(root / "examples/frustum_two_actors.toml")]
    report = []
    for path in files:
        scenario = load_scenario(path)
        run_scenario(scenario, None, args.rate)  # warm-up: kernels, caches
        ways = {"scene": [], "runner": [], "runner+disk": [], "runner+disk, no check": []}
        for _ in range(args.runs):
            ways["scene"].append(scene_only(scenario, args.rate))
            ways["runner"].append(run_scenario(scenario, None, args.rate).wall_time)
            with tempfile.TemporaryDirectory() as tmp:
                ways["runner+disk"].append(run_scenario(scenario, tmp, args.rate).wall_time)
            with tempfile.TemporaryDirectory() as tmp:
                ways["runner+disk, no check"].append(
                    run_scenario(scenario, tmp, args.rate, check_penetration=False).wall_time)
        for way, walls in ways.items():
            factor = scenario.duration / median(walls)
            report.append({"file": Path(path).name, "way": way, "sim_s": scenario.duration, "rate_hz": args.rate,
                           "median_wall_s": median(walls), "real_time_factor": factor,
                           "target_met": factor >= TARGET})
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"{'file':28s} {'way':22s} {'sim s':>6s} {'wall s (median)':>16s} {'x real time':>12s}")
        for r in report:
            mark = "" if r["target_met"] else f"  MISS (target {TARGET:g}x)"
            print(f"{r['file']:28s} {r['way']:22s} {r['sim_s']:6.2f} {r['median_wall_s']:16.3f} "
                  f"{r['real_time_factor']:12.1f}{mark}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
