"""Time one grasp-quality evaluation (prehension.server.grasp.quality) against the number of contacts.

    .venv/bin/python benchmarks/grasp_quality_measure.py [--repeat 41] [--json]

Contacts are spread over a 4 cm sphere (a fixed seed, so every run scores the same
grasps). For each contact count and contact model it prints the median and the 90th
percentile wall time of ``grasp_quality`` (validation, rank test, wrenches, joggled
Qhull), the hull's facet count and the epsilon found; as a peer, the same hull with
exact merging (Qhull 'Qt', what the module falls back to) and the ratio; then the
opt-in L∞ epsilon for the counts where it is computed at all. One thread: the BLAS
pools are pinned before numpy starts.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_name] = "1"

import numpy as np  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from prehension.server.grasp.quality import MODELS, contact_wrenches, grasp_quality  # noqa: E402

RADIUS = 0.04
COUNTS = (2, 3, 5, 10, 20)
LINF_COUNTS = (2, 3)


def spread_directions(k: int, seed: int = 0) -> np.ndarray:
    """k unit directions: the two poles for k = 2, else a Fibonacci sphere turned by a fixed rotation."""
    if k == 2:
        return np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = np.pi * (1 + 5**0.5) * i
    d = np.c_[np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z]
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return d @ q.T


def timed(fn, repeat: int) -> list[float]:
    fn()  # warm-up (imports, Qhull's first allocation)
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def p90(xs: list[float]) -> float:
    return sorted(xs)[min(len(xs) - 1, int(0.9 * len(xs)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=41, help="timed runs per case (median reported)")
    parser.add_argument("--edges", type=int, default=8, help="friction-cone edges per contact")
    parser.add_argument("--json", action="store_true", help="print one JSON document instead of a table")
    args = parser.parse_args()

    rows = []
    for k in COUNTS:
        d = spread_directions(k)
        points, normals, center = RADIUS * d, d, np.zeros(3)
        for model in MODELS:
            kw = dict(model=model, edges=args.edges)
            q = grasp_quality(points, normals, center, RADIUS, **kw)
            w = contact_wrenches(points, normals, center, RADIUS, **kw).reshape(-1, 6)
            total = timed(lambda: grasp_quality(points, normals, center, RADIUS, **kw), args.repeat)
            full = q.volume > 0   # a flat set never reaches Qhull (the rank test answers)
            hull_t = timed(lambda: ConvexHull(w, qhull_options="Qt"), args.repeat) if full else None
            rows.append(dict(contacts=k, model=model, wrenches=len(w),
                             facets=len(ConvexHull(w).equations) if full else 0,
                             median_ms=statistics.median(total) * 1e3, p90_ms=p90(total) * 1e3,
                             exact_ms=statistics.median(hull_t) * 1e3 if full else None,
                             epsilon=q.epsilon, volume=q.volume, force_closure=q.force_closure))
    linf_rows = []
    for k in LINF_COUNTS:
        d = spread_directions(k)
        for model in MODELS:
            kw = dict(model=model, edges=args.edges, linf=True)
            q = grasp_quality(RADIUS * d, d, np.zeros(3), RADIUS, **kw)
            t = timed(lambda: grasp_quality(RADIUS * d, d, np.zeros(3), RADIUS, **kw),
                      max(3, args.repeat // 10))
            linf_rows.append(dict(contacts=k, model=model, median_ms=statistics.median(t) * 1e3,
                                  epsilon=q.epsilon, epsilon_linf=q.epsilon_linf))

    if args.json:
        print(json.dumps({"repeat": args.repeat, "edges": args.edges, "l1": rows, "linf": linf_rows}, indent=2))
        return 0
    print(f"grasp_quality per evaluation, {args.edges} cone edges, median of {args.repeat} runs, one thread")
    print(f"{'contacts':>8} {'model':>5} {'wrenches':>8} {'facets':>7} {'median ms':>10} {'p90 ms':>8} "
          f"{'exact Qt ms':>11} {'ratio':>6} {'epsilon':>9} {'volume':>9} closure")
    for r in rows:
        if r["exact_ms"] is not None:
            ex = f"{r['exact_ms']:11.3f} {r['exact_ms'] / r['median_ms']:6.2f}"
        else:
            ex = f"{'-':>11} {'-':>6}"
        print(f"{r['contacts']:8d} {r['model']:>5} {r['wrenches']:8d} {r['facets']:7d} {r['median_ms']:10.3f} "
              f"{r['p90_ms']:8.3f} {ex} {r['epsilon']:9.4f} {r['volume']:9.4f} {r['force_closure']}")
    print("\nwith linf=True (Minkowski sum; given up, None, beyond LINF_MAX_POINTS candidates)")
    print(f"{'contacts':>8} {'model':>5} {'median ms':>10} {'epsilon':>9} {'eps_linf':>9}")
    for r in linf_rows:
        el = f"{r['epsilon_linf']:9.4f}" if r["epsilon_linf"] is not None else f"{'None':>9}"
        print(f"{r['contacts']:8d} {r['model']:>5} {r['median_ms']:10.3f} {r['epsilon']:9.4f} {el}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
