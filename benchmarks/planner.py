"""Time of the grasp decision plus the final object frame (issue 4's targets).

    python benchmarks/planner.py [--repeats 30] [--json]

Targets: <= 1 ms for a primitive, <= 10 ms for a 10,000-face mesh (decision + frame,
IK check excluded; it is timed on its own line). Medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from _common import format_table, load_average, machine, median, single_core, verdict

single_core()

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from prehension.kinematics.model import build_model  # noqa: E402
from prehension.objects import make_object  # noqa: E402
from prehension.server.grasp.decision import HandMeasures, decide  # noqa: E402
from prehension.server.grasp.frame import FrameSearch  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    model = build_model()
    measures = HandMeasures.from_model(model)
    search = FrameSearch(model)
    q = model.rest_posture()
    T = np.eye(4)
    T[:3, 3] = (0.4, -0.18, 1.0)
    torus = trimesh.creation.torus(major_radius=0.03, minor_radius=0.012, major_sections=100, minor_sections=50)
    objects = [("cube 5 cm", make_object("cube", {"size": 0.05}, T)),
               ("sphere r 2 cm", make_object("sphere", {"radius": 0.02}, T)),
               ("cylinder r 3.5 cm", make_object("cylinder", {"radius": 0.035, "height": 0.15}, T)),
               ("frustum", make_object("frustum", {"bottom_radius": 0.04, "top_radius": 0.012, "height": 0.25}, T)),
               (f"mesh torus {len(torus.faces)} faces",
                make_object("mesh", {"vertices": torus.vertices.tolist(), "faces": torus.faces.tolist()}, T))]
    rows, records = [], []
    for label, obj in objects:
        d = decide(obj, measures)
        search.plan(obj, d, q, check_ik=False)  # warm caches (the hand shapes, compiled kernels)
        plan_s, ik_s = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            d = decide(obj, measures)
            frames = search.plan(obj, d, q, check_ik=False)
            t1 = time.perf_counter()
            search.plan(obj, d, q, check_ik=True)
            t2 = time.perf_counter()
            plan_s.append(t1 - t0)
            ik_s.append((t2 - t1) - (t1 - t0))
        target = 10.0 if label.startswith("mesh") else 1.0
        ms = median(plan_s) * 1e3
        records.append({"object": label, "strategy": d.strategy, "frames": len(frames), "decision_frame_ms": ms,
                        "ik_extra_ms": median(ik_s) * 1e3, "target_ms": target})
        rows.append([label, d.strategy, len(frames), f"{ms:.2f}", f"{median(ik_s) * 1e3:.2f}", f"{target:g}",
                     verdict(ms, target, higher_is_better=False)])
    if args.json:
        print(json.dumps({"machine": machine(), "load": load_average(), "rows": records}, indent=2))
    else:
        print(f"# planner, {machine()}, load {load_average():.1f}, medians of {args.repeats}")
        print(format_table(["object", "strategy", "frames", "decision+frame ms", "+IK ms", "target ms", ""], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
