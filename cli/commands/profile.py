"""`prehension profile`: position and velocity of the arm-motion profiles (paper Figure 12).

Prints, for linear interpolation, the paper's polynomials for each ``--n`` and minimum
jerk, the peak-to-mean velocity ratio (closed form and measured on the samples) and a
coarse table of positions; ``--json`` prints the sampled curves instead, ``--plot``
draws position and velocity against time in two stacked panels.
"""

from __future__ import annotations

import argparse

from prehension.cli import CliError, positive_float, print_json

_PROFILES = ("linear", "poly", "minjerk")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, nargs="+", default=[1, 2, 3], metavar="N",
                        help="exponents of the paper's polynomials (default: 1 2 3)")
    parser.add_argument("--profile", nargs="+", choices=_PROFILES, default=list(_PROFILES),
                        help="profiles to show (default: all)")
    parser.add_argument("--samples", type=int, default=101,
                        help="samples over the motion, ends included (default: 101, at least 3)")
    parser.add_argument("--duration", type=positive_float, default=1.0,
                        help="motion duration in seconds (default: 1)")
    parser.add_argument("--angle", type=positive_float, default=90.0,
                        help="joint travel θ1 − θ0 in degrees (default: 90)")
    parser.add_argument("--plot", metavar="FILE.png", help="write a PNG of position and velocity")
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def _curves(args: argparse.Namespace) -> list[dict]:
    import numpy as np

    from prehension.server.motion import (
        numeric_peak_to_mean_ratio,
        peak_to_mean_ratio,
        peak_velocity_tau,
        position_profile,
        velocity_profile,
    )

    tau = np.linspace(0.0, 1.0, args.samples)
    curves = []
    for profile in _PROFILES:
        if profile not in args.profile:
            continue
        for n in (sorted(set(args.n)) if profile == "poly" else [1]):
            label = f"poly n={n}" if profile == "poly" else profile
            curves.append({
                "label": label,
                "profile": profile,
                "n": n,
                "position_deg": args.angle * position_profile(tau, profile, n),
                "velocity_deg_s": args.angle / args.duration * velocity_profile(tau, profile, n),
                "peak_to_mean": peak_to_mean_ratio(profile, n),
                "peak_to_mean_sampled": numeric_peak_to_mean_ratio(profile, n, args.samples),
                "peak_time_s": args.duration * peak_velocity_tau(profile, n),
            })
    return curves


def _plot(path: str, time_s, curves: list[dict], args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 6.5), dpi=100)
    for curve in curves:
        style = "--" if curve["profile"] == "linear" else ":" if curve["profile"] == "minjerk" else "-"
        label = f"{curve['label']} (peak/mean {curve['peak_to_mean']:.3f})"
        top.plot(time_s, curve["position_deg"], style, label=label)
        bottom.plot(time_s, curve["velocity_deg_s"], style, label=label)
    top.set_ylabel("position θ − θ0 (deg)")
    top.set_title(f"Arm motion profiles: {args.angle:g}° in {args.duration:g} s")
    top.legend(loc="upper left", fontsize="small")
    top.grid(alpha=0.3)
    bottom.set_ylabel("velocity (deg/s)")
    bottom.set_xlabel("time t − t0 (s)")
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    try:
        fig.savefig(path, format="png")
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)


def _table(time_s, curves: list[dict], args: argparse.Namespace) -> str:
    lines = [f"{'profile':<12} {'peak/mean':>10} {'sampled':>10} {'peak at (s)':>12}"]
    for c in curves:
        lines.append(f"{c['label']:<12} {c['peak_to_mean']:>10.4f} {c['peak_to_mean_sampled']:>10.4f} "
                     f"{c['peak_time_s']:>12.4f}")
    lines.append("")
    lines.append(f"position (deg), travel {args.angle:g} deg over {args.duration:g} s")
    lines.append(f"{'t (s)':>8} " + " ".join(f"{c['label']:>10}" for c in curves))
    rows = min(11, len(time_s))
    step = (len(time_s) - 1) / (rows - 1)
    for r in range(rows):
        i = round(r * step)
        lines.append(f"{time_s[i]:>8.3f} " + " ".join(f"{c['position_deg'][i]:>10.3f}" for c in curves))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    if args.samples < 3:
        raise CliError(f"--samples must be at least 3, got {args.samples}")
    bad = [n for n in args.n if n < 1]
    if bad:
        raise CliError(f"--n must be integers >= 1, got {bad[0]}")
    curves = _curves(args)
    time_s = np.linspace(0.0, args.duration, args.samples)
    if args.plot:
        _plot(args.plot, time_s, curves, args)
    if args.json:
        print_json({
            "duration_s": args.duration,
            "angle_deg": args.angle,
            "samples": args.samples,
            "time_s": time_s,
            "curves": curves,
            "plot": args.plot,
        })
    else:
        print(_table(time_s, curves, args))
        if args.plot:
            print(f"\nwrote {args.plot}")
    return 0
