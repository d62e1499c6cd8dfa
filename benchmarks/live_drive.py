"""Micro-benchmark of one live glove frame: ``Scene.drive_hand`` (arm IK warm start +
fingers blocked by contacts) for one actor with a sphere where the sim glove grasps.

The 16 glove values are built as the daemon does for ``sim:`` (flexion fractions × 90,
palm position, angles) from ``glove_daemon.motion.reach_grasp_release(t)`` and mapped by
``server.glove_mapping.GloveMapping``. Prints the median and percentiles of drive_hand
per frame over whole cycles, and the phases seen (approach/contact).

    python benchmarks/live_drive.py [--frames N] [--rate HZ]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import single_core  # noqa: E402

single_core()

import time  # noqa: E402

import numpy as np  # noqa: E402

from glove_daemon.motion import OBJECT_POSITION, reach_grasp_release  # noqa: E402
from server.command_schema import parse_command  # noqa: E402
from server.glove_mapping import GloveMapping  # noqa: E402
from server.scene import Scene  # noqa: E402


def glove_values(t: float, period: float) -> np.ndarray:
    """(16,) glove frame: 10 flexion degrees (0–90), x y z metres, azimuth elevation roll."""
    pose = reach_grasp_release(t, period)
    return np.concatenate([pose.flexion * 90.0, pose.position, pose.angles])


def make_scene(radius: float) -> Scene:
    s = Scene(quality=False)
    s.apply(parse_command("add_actor", {"name": "alice"}))
    a = s.actors["alice"]
    centre = (a.base @ np.append(OBJECT_POSITION, 1.0))[:3]
    s.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": radius},
                                   "position": centre.tolist()}))
    return s


def run(frames: int, rate: float, period: float, radius: float) -> dict:
    s = make_scene(radius)
    mapping = GloveMapping()
    base = s.actors["alice"].base
    times, phases = [], {}
    for k in range(frames):
        v = glove_values(k / rate, period)
        t0 = time.perf_counter()
        out = s.drive_hand("alice", "right", mapping.hand_target(v, base), mapping.flexion(v))
        times.append(time.perf_counter() - t0)
        phases[out["phase"]] = phases.get(out["phase"], 0) + 1
    ms = np.array(times[int(rate):]) * 1e3  # skip the first second (numba compile, warm-up)
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "max_ms": float(ms.max()), "frames": len(ms), "phases": phases}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--rate", type=float, default=100.0, help="glove frames per second of motion time")
    p.add_argument("--period", type=float, default=3.0, help="seconds per reach-grasp-release cycle")
    p.add_argument("--radius", type=float, default=0.04, help="sphere radius, metres")
    args = p.parse_args()
    r = run(args.frames, args.rate, args.period, args.radius)
    print(f"drive_hand: median {r['median_ms']:.3f} ms  p90 {r['p90_ms']:.3f} ms  max {r['max_ms']:.3f} ms"
          f"  over {r['frames']} frames; phases {r['phases']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
