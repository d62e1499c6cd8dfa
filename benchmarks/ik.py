"""Hand-center IK benchmark: success, cold / warm / batch speed, and two peers.

    python benchmarks/ik.py [--targets 1000] [--runs 5] [--seed 0] [--json]

Targets (issue 3): forward kinematics of seeded random postures of the right arm's 11
DOFs, uniform inside the limits, the hand and everything else at rest; each solved
from the rest posture (cold). A solve succeeds when the posture it returns is within
every joint limit and reaches the target within 1 mm and 1 degree. All three are
checked here, by our own forward kinematics of the returned posture, not taken from
the result's fields.

Figures, all on one core (thread pools pinned to 1 before numpy loads):

* success rate, and median cold 6-D solve time: single ``ArmIK.solve`` calls; the
  whole pass is repeated ``--runs`` times and the median of the per-run medians is
  quoted;
* warm start (the live per-frame case): each target's solution posture moved by
  about 1 degree per joint (normal, sigma 1 degree), its FK solved from that solution;
  and, as an extra line, the reached pose shifted 5 mm in a random direction;
* batch throughput: ``solve_batch`` of all targets at once, solves per second;
* position-only mode (``orientation_weight=0``): success and cold time;
* peers on the same targets, on the exported URDF: a damped-least-squares loop on
  pinocchio (the pinocchio docs' inverse-kinematics example, clamped to the limits)
  and ikpy (slow: a subset), each run once, each given one untimed warm-up solve.

The numba kernel compiles (or loads from its disk cache) on the first call: that
call is made and reported before any timing. Exit status: 0 whatever the figures
(a MISS is a finding, not a failure), 1 on a wrong answer (a posture outside the
limits, a result that misreports its own error, batch != one-by-one, the URDF's FK
disagreeing with ours), and a traceback on a crash.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout
sys.path.insert(1, str(Path(__file__).resolve().parent))  # benchmarks/_common.py

import _common  # noqa: E402  (before numpy: it pins the thread pools)

_common.single_core()

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from prehension.kinematics.fk import hand_center_pose  # noqa: E402
from prehension.kinematics.model import build_model  # noqa: E402
from prehension.kinematics.urdf import to_urdf  # noqa: E402
from prehension.server.ik import ArmIK, arm_chain  # noqa: E402

SIDE = "right"
POSITION_TOLERANCE = 1e-3  # metres: the success thresholds, restated here on
ORIENTATION_TOLERANCE_DEG = 1.0  # purpose rather than imported from the solver
LIMIT_SLACK_DEG = 1e-6  # radian <-> degree round trips and the URDF's 9 digits
WARM_SIGMA_DEG = 1.0
WARM_SHIFT = 5e-3  # metres
#: A result's own error fields may differ from ours by float noise only.
REPORT_SLACK_M, REPORT_SLACK_DEG = 1e-9, 1e-6
#: The exported URDF writes 9 significant digits, so its FK matches ours to ~1e-8 m.
URDF_FK_SLACK = 1e-6
#: Pinocchio peer, as in the pinocchio docs' example (step 0.1, damping 1e-12), with
#: the iteration cap raised to 1000 because that step needs it; it stops at the same
#: inner tolerance as ours (half the success thresholds). A second, tuned run (full
#: step, damping like ours: lambda = 0.01) shows whether speed or the limits is what
#: holds the classic loop back.
PIN_VARIANTS = {  # name: (label, step, damping lambda^2)
    "pinocchio": ("pinocchio DLS, docs loop (step 0.1, l2 1e-12)", 0.1, 1e-12),
    "pinocchio_tuned": ("pinocchio DLS, tuned (step 1, l2 1e-4)", 1.0, 1e-4),
}
PIN_MAX_ITERATIONS = 1000
PEER_LABELS = {name: label for name, (label, _, _) in PIN_VARIANTS.items()}
PEER_LABELS["ikpy"] = "ikpy, least_squares (defaults)"
PIN_STOP_POSITION, PIN_STOP_ANGLE = 0.5e-3, np.radians(0.5)

TARGETS = {  # figure: (target, higher is better, unit)
    "success_pct": (99.5, True, "%"),
    "cold_ms": (0.5, False, "ms"),
    "warm_ms": (0.1, False, "ms"),
    "batch_per_s": (10_000.0, True, "solves/s"),
}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --- targets and verification ------------------------------------------------------

def make_targets(model, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, n_dofs) degrees of seeded random right-arm postures and their (n, 4, 4)
    hand-center poses (body frame)."""
    chain = arm_chain(model, SIDE)
    lo, hi = model.dof_limits[chain.dofs].T
    q = np.zeros((n, model.n_dofs))
    q[:, chain.dofs] = np.random.default_rng(seed).uniform(lo, hi, size=(n, len(chain.dofs)))
    return q, hand_center_pose(model, q, SIDE)


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle (...,) degrees of Ra^T Rb, by atan2 (accurate near 0, unlike arccos)."""
    E = np.swapaxes(Ra, -1, -2) @ Rb
    s = 0.5 * np.linalg.norm(np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0],
                                       E[..., 1, 0] - E[..., 0, 1]], -1), axis=-1)
    c = 0.5 * (np.trace(E, axis1=-2, axis2=-1) - 1.0)
    return np.degrees(np.arctan2(s, c))


def verify(model, postures_deg: np.ndarray, targets: np.ndarray, orientation: bool = True) -> dict:
    """Independent check of (N, n_dofs) degree postures against (N, 4, 4) targets:
    FK here, limits here. Returns arrays: position error m, orientation error deg,
    within limits, success."""
    reached = hand_center_pose(model, postures_deg, SIDE)
    pe = np.linalg.norm(reached[:, :3, 3] - targets[:, :3, 3], axis=-1)
    oe = rotation_angle_deg(reached[:, :3, :3], targets[:, :3, :3])
    lo, hi = model.dof_limits.T
    within = np.all((postures_deg >= lo - LIMIT_SLACK_DEG) & (postures_deg <= hi + LIMIT_SLACK_DEG), axis=-1)
    ok = within & (pe <= POSITION_TOLERANCE)
    if orientation:
        ok &= oe <= ORIENTATION_TOLERANCE_DEG
    return {"position_error": pe, "orientation_error_deg": oe, "within_limits": within, "success": ok}


class Problems:
    """Wrong answers found along the way (they make the exit status 1)."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def check(self, ok: bool, what: str) -> None:
        if not ok:
            self.items.append(what)
            log(f"WRONG ANSWER: {what}")


def audit_results(model, results, targets, check: dict, problems: Problems, label: str,
                  initial: np.ndarray | None = None) -> None:
    """Our solver must keep every posture within limits, leave non-arm DOFs where they
    started, and report its own errors and success truthfully."""
    chain = arm_chain(model, SIDE)
    q = np.array([r.posture for r in results])
    start = np.zeros_like(q) if initial is None else initial
    others = np.setdiff1d(np.arange(model.n_dofs), chain.dofs)
    problems.check(bool(check["within_limits"].all()),
                   f"{label}: {int((~check['within_limits']).sum())} postures outside the joint limits")
    problems.check(bool(np.array_equal(q[:, others], start[:, others])), f"{label}: non-arm DOFs changed")
    pe = np.array([r.position_error for r in results])
    oe = np.array([r.orientation_error_deg for r in results])
    claimed = np.array([r.success for r in results])
    problems.check(bool(np.all(np.abs(pe - check["position_error"]) <= REPORT_SLACK_M)),
                   f"{label}: reported position error differs from FK by up to "
                   f"{np.abs(pe - check['position_error']).max():.3g} m")
    problems.check(bool(np.all(np.abs(oe - check["orientation_error_deg"]) <= REPORT_SLACK_DEG)),
                   f"{label}: reported orientation error differs from FK by up to "
                   f"{np.abs(oe - check['orientation_error_deg']).max():.3g} deg")
    # Success at exactly the threshold may flip on float noise; only flag clear lies.
    margin = (np.abs(check["position_error"] - POSITION_TOLERANCE) > REPORT_SLACK_M) & (
        np.abs(check["orientation_error_deg"] - ORIENTATION_TOLERANCE_DEG) > REPORT_SLACK_DEG)
    problems.check(bool(np.all((claimed == check["success"]) | ~margin)),
                   f"{label}: {int(((claimed != check['success']) & margin).sum())} results misreport success")
    hc = np.array([r.hand_center for r in results])
    problems.check(bool(np.allclose(hc, hand_center_pose(model, q, SIDE), atol=1e-9)),
                   f"{label}: reported hand_center differs from FK of the posture")


# --- prehension --------------------------------------------------------------------

def time_solves(ik: ArmIK, targets: np.ndarray, initials: np.ndarray | None = None):
    """Per-target seconds and results of single ``solve`` calls."""
    if initials is None:
        return _common.time_each(ik.solve, targets)
    return _common.time_each(lambda pair: ik.solve(pair[0], pair[1]), zip(targets, initials))


def warm_targets(model, solutions: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Targets a frame away from each solution: (joint-perturbed FK, 5 mm shifted)."""
    chain = arm_chain(model, SIDE)
    rng = np.random.default_rng(seed + 1)
    q = solutions.copy()
    q[:, chain.dofs] += rng.normal(0.0, WARM_SIGMA_DEG, size=(len(q), len(chain.dofs)))
    nudged = hand_center_pose(model, model.clamp(q), SIDE)
    shifted = hand_center_pose(model, solutions, SIDE)
    d = rng.normal(size=(len(q), 3))
    shifted[:, :3, 3] += WARM_SHIFT * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return nudged, shifted


def bench_prehension(model, targets: np.ndarray, runs: int, seed: int, problems: Problems) -> dict:
    ik = ArmIK(model, SIDE)
    ik_pos = ArmIK(model, SIDE, orientation_weight=0.0)
    first, _ = _common.time_once(lambda: ik.solve(targets[0]))
    first_pos, _ = _common.time_once(lambda: ik_pos.solve(targets[0]))
    log(f"warm-up: first solve {first:.2f} s (numba compile or disk-cache load; excluded), "
        f"position-only {first_pos * 1e3:.2f} ms")
    n = len(targets)
    cold_runs, warm_runs, shift_runs, batch_times, pos_runs = [], [], [], [], []
    cold_per_target = np.empty((runs, n))
    for run in range(runs):
        seconds, results = time_solves(ik, targets)
        cold_per_target[run] = seconds
        cold_runs.append(_common.median(seconds))
        if run == 0:
            cold_results = results
            cold_q = np.array([r.posture for r in results])
            cold_check = verify(model, cold_q, targets)
            audit_results(model, results, targets, cold_check, problems, "cold 6-D")
            nudged, shifted = warm_targets(model, cold_q, seed)
        else:  # every run must give the same answers (deterministic solver)
            q = np.array([r.posture for r in results])
            problems.check(bool(np.array_equal(q, cold_q)), f"cold run {run + 1} differs from run 1")

        seconds, results = time_solves(ik, nudged, cold_q)
        warm_runs.append(_common.median(seconds))
        if run == 0:
            warm_q = np.array([r.posture for r in results])
            warm_check = verify(model, warm_q, nudged)
            audit_results(model, results, nudged, warm_check, problems, "warm 6-D", cold_q)
            warm_iterations = np.array([r.iterations for r in results])
        seconds, results = time_solves(ik, shifted, cold_q)
        shift_runs.append(_common.median(seconds))
        if run == 0:
            shift_q = np.array([r.posture for r in results])
            shift_check = verify(model, shift_q, shifted)
            audit_results(model, results, shifted, shift_check, problems, "warm 6-D, 5 mm shift", cold_q)

        seconds, batch = _common.time_once(lambda: ik.solve_batch(targets))
        batch_times.append(seconds)
        if run == 0:
            bq = np.array([r.posture for r in batch])
            deviation = float(np.abs(bq - cold_q).max())
            problems.check(deviation <= 1e-9, f"solve_batch differs from one-by-one by {deviation:.3g} deg")

        seconds, results = time_solves(ik_pos, targets)
        pos_runs.append(_common.median(seconds))
        if run == 0:
            pos_q = np.array([r.posture for r in results])
            pos_check = verify(model, pos_q, targets, orientation=False)
            problems.check(bool(pos_check["within_limits"].all()), "position-only: postures outside the limits")
        log(f"run {run + 1}/{runs}: cold {cold_runs[-1] * 1e3:.3f} ms, warm {warm_runs[-1] * 1e3:.3f} ms, "
            f"batch {n / batch_times[-1]:,.0f}/s, position-only {pos_runs[-1] * 1e3:.3f} ms")

    iterations = np.array([r.iterations for r in cold_results])
    reasons = {}
    for r in cold_results:
        reasons[r.reason] = reasons.get(r.reason, 0) + 1
    failed = np.flatnonzero(~cold_check["success"])
    return {
        "first_call_s": first,
        "success_pct": 100.0 * cold_check["success"].mean(),
        "failed_targets": failed.tolist(),
        "reasons": reasons,
        "cold_ms": 1e3 * _common.median(cold_runs),
        "cold_ms_runs": [1e3 * t for t in cold_runs],
        "cold_success_ms": 1e3 * _common.median([_common.median(r[cold_check["success"]]) for r in cold_per_target]),
        "cold_p90_ms": 1e3 * float(np.percentile(cold_per_target, 90, axis=1).mean()),
        "cold_max_ms": 1e3 * float(cold_per_target.max(axis=1).mean()),
        "cold_iterations_median": float(np.median(iterations)),
        "cold_seconds": cold_per_target,  # (runs, n); dropped from the JSON
        "max_position_error_mm": 1e3 * float(cold_check["position_error"][cold_check["success"]].max(initial=0)),
        "max_orientation_error_deg": float(cold_check["orientation_error_deg"][cold_check["success"]].max(initial=0)),
        "warm_success_pct": 100.0 * warm_check["success"].mean(),
        "warm_ms": 1e3 * _common.median(warm_runs),
        "warm_ms_runs": [1e3 * t for t in warm_runs],
        "warm_iterations_median": float(np.median(warm_iterations)),
        "warm_shift_success_pct": 100.0 * shift_check["success"].mean(),
        "warm_shift_ms": 1e3 * _common.median(shift_runs),
        "batch_per_s": n / _common.median(batch_times),
        "batch_per_s_runs": [n / t for t in batch_times],
        "position_only_success_pct": 100.0 * pos_check["success"].mean(),
        "position_only_ms": 1e3 * _common.median(pos_runs),
    }


# --- peers -------------------------------------------------------------------------

def write_urdf(model, directory: str) -> str:
    path = str(Path(directory) / f"prehension_{SIDE}_arm.urdf")
    Path(path).write_text(to_urdf(model, SIDE))
    return path


class PinocchioDLS:
    """The pinocchio docs' DLS loop on the arm: the URDF reduced to the 11 arm joints
    (fingers locked at 0), the hand-center link as the frame, limits clamped each step."""

    def __init__(self, urdf_path: str, model):
        import pinocchio as pin

        self.pin = pin
        chain = arm_chain(model, SIDE)
        arm_names = [model.dof_names[d] for d in chain.dofs]
        full = pin.buildModelFromUrdf(urdf_path)
        lock = [full.getJointId(name) for name in list(full.names)[1:] if name not in arm_names]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        names = list(self.model.names)[1:]
        if names != arm_names:
            raise RuntimeError(f"reduced pinocchio model has joints {names}, expected {arm_names}")
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(f"{SIDE[0]}_hand_center_link")
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.step, self.damping = PIN_VARIANTS["pinocchio"][1:]

    def fk(self, theta: np.ndarray) -> np.ndarray:
        self.pin.framesForwardKinematics(self.model, self.data, theta)
        return self.data.oMf[self.frame].homogeneous.copy()

    def solve(self, target: np.ndarray) -> np.ndarray:
        """(11,) radians from zeros toward a (4, 4) body-frame target."""
        pin, model, data, fid = self.pin, self.model, self.data, self.frame
        step, damping = self.step, self.damping
        goal = pin.SE3(target)
        q = pin.neutral(model)
        eye6 = np.eye(6)
        for _ in range(PIN_MAX_ITERATIONS):
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacement(model, data, fid)
            iMd = data.oMf[fid].actInv(goal)
            err = pin.log6(iMd).vector  # in the hand-center frame
            if np.linalg.norm(iMd.translation) < PIN_STOP_POSITION and np.linalg.norm(err[3:]) < PIN_STOP_ANGLE:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + damping * eye6, err)
            q = np.clip(pin.integrate(model, q, v * step), self.lower, self.upper)
        return q


class IkpyChain:
    """ikpy on the exported URDF: body -> 11 arm joints -> fixed hand-center link."""

    def __init__(self, urdf_path: str, model):
        from ikpy.chain import Chain

        chain = arm_chain(model, SIDE)
        path = ["body"]
        for d in chain.dofs:
            path += [model.dof_names[d], model.dof_names[d] + "_link"]
        path += [f"{SIDE[0]}_hand_center", f"{SIDE[0]}_hand_center_link"]
        mask = [False] + [True] * len(chain.dofs) + [False]  # origin, arm, hand center
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.chain = Chain.from_urdf_file(urdf_path, base_elements=path, last_link_vector=None,
                                              active_links_mask=mask)
        names = [link.name for link in self.chain.links]
        expected = ["Base link"] + [model.dof_names[d] for d in chain.dofs] + [f"{SIDE[0]}_hand_center"]
        if names[1:] != expected[1:]:
            raise RuntimeError(f"ikpy chain has links {names}, expected {expected}")

    def solve(self, target: np.ndarray) -> np.ndarray:
        q = self.chain.inverse_kinematics(target[:3, 3], target[:3, :3], orientation_mode="all",
                                          initial_position=np.zeros(len(self.chain.links)))
        return np.asarray(q)[1:-1]


def arm_to_full(model, theta: np.ndarray) -> np.ndarray:
    """(N, 11) radians -> (N, n_dofs) degrees, everything else at rest."""
    q = np.zeros((len(theta), model.n_dofs))
    q[:, arm_chain(model, SIDE).dofs] = np.degrees(theta)
    return q


def bench_peer(name: str, solver, model, targets: np.ndarray, warmup_target: np.ndarray) -> dict:
    solver.solve(warmup_target)
    log(f"{name}: solving {len(targets)} targets once ...")
    t0 = time.perf_counter()
    seconds, thetas = _common.time_each(solver.solve, targets)
    theta = np.array(thetas)
    check = verify(model, arm_to_full(model, theta), targets)
    log(f"{name}: {time.perf_counter() - t0:.1f} s")
    chain = arm_chain(model, SIDE)
    on_limit = np.any((np.abs(theta - chain.lower) < 1e-6) | (np.abs(theta - chain.upper) < 1e-6), axis=-1)
    failed = ~check["success"]
    return {"label": name, "targets": len(targets), "success_pct": 100.0 * check["success"].mean(),
            "ms": 1e3 * _common.median(seconds), "mean_ms": 1e3 * float(np.mean(seconds)),
            "success_ms": 1e3 * _common.median([t for t, ok in zip(seconds, check["success"]) if ok]),
            "within_limits_pct": 100.0 * check["within_limits"].mean(),
            "failures_with_a_joint_on_a_limit": int((failed & on_limit).sum()), "failures": int(failed.sum())}


def urdf_fk_deviation(model, pin_solver: PinocchioDLS, seed: int, n: int = 20) -> float:
    """Max |pinocchio FK of the URDF - our FK| over n random arm postures (4x4 entries)."""
    chain = arm_chain(model, SIDE)
    theta = np.random.default_rng(seed + 2).uniform(chain.lower, chain.upper, size=(n, len(chain.dofs)))
    ours = hand_center_pose(model, arm_to_full(model, theta), SIDE)
    theirs = np.array([pin_solver.fk(t) for t in theta])
    return float(np.abs(ours - theirs).max())


def run_peers(model, targets: np.ndarray, ours: dict, args, problems: Problems) -> dict:
    peers: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        urdf_path = write_urdf(model, tmp)
        warmup = make_targets(model, 1, args.seed + 3)[1][0]
        try:
            pin_solver = PinocchioDLS(urdf_path, model)
        except ImportError as exc:
            log(f"pinocchio not installed ({exc}); pip install pin")
        else:
            deviation = urdf_fk_deviation(model, pin_solver, args.seed)
            peers["urdf_fk_max_deviation"] = deviation
            problems.check(deviation <= URDF_FK_SLACK, f"URDF FK (pinocchio) differs from ours by {deviation:.3g}")
            n = min(args.pinocchio_targets, len(targets))
            for name, (label, step, damping) in PIN_VARIANTS.items():
                pin_solver.step, pin_solver.damping = step, damping
                peers[name] = bench_peer(label, pin_solver, model, targets[:n], warmup)
        try:
            ikpy_solver = IkpyChain(urdf_path, model)
        except ImportError as exc:
            log(f"ikpy not installed ({exc}); pip install ikpy")
        else:
            n = min(args.ikpy_targets, len(targets))
            peers["ikpy"] = bench_peer(PEER_LABELS["ikpy"], ikpy_solver, model, targets[:n], warmup)
    for name in PEER_LABELS:
        if name in peers:  # ratio against our median cold time on the same targets
            n = peers[name]["targets"]
            ours_ms = 1e3 * _common.median([_common.median(r[:n]) for r in ours["cold_seconds"]])
            peers[name]["prehension_ms_same_targets"] = ours_ms
            peers[name]["ratio"] = peers[name]["ms"] / ours_ms
    return peers


# --- report ------------------------------------------------------------------------

def report(ours: dict, peers: dict, args, n: int) -> str:
    figures = [
        ("success (<=1 mm, <=1 deg, in limits)", ours["success_pct"], "success_pct", f"% of {n}"),
        ("median cold 6-D solve", ours["cold_ms"], "cold_ms", "ms"),
        ("median warm-start solve (1 deg/joint)", ours["warm_ms"], "warm_ms", "ms"),
        ("batch throughput (one core)", ours["batch_per_s"], "batch_per_s", "solves/s"),
    ]
    rows = []
    for label, value, key, unit in figures:
        target, higher, _ = TARGETS[key]
        rows.append([label, value, unit, ("≥ " if higher else "≤ ") + f"{target:g}",
                     _common.verdict(value, target, higher)])
    rows += [
        ["warm success (1 deg/joint)", ours["warm_success_pct"], "%", "", ""],
        ["warm 5 mm shift: success / median", f"{ours['warm_shift_success_pct']:.1f} % / {ours['warm_shift_ms']:.4f}",
         "% / ms", "", ""],
        ["position-only: success / median",
         f"{ours['position_only_success_pct']:.1f} % / {ours['position_only_ms']:.4f}",
         "% / ms", "", ""],
    ]
    out = [f"prehension IK benchmark: {n} targets, {args.runs} runs, seed {args.seed}, side {SIDE}",
           f"machine: {_common.machine()}; thread pools pinned to 1; "
           f"load average {ours['load_average'][0]:.2f} at start, {ours['load_average'][1]:.2f} at end",
           f"first call {ours['first_call_s']:.2f} s (numba compile or cache load), excluded from timing",
           "", _common.format_table(["figure", "value", "unit", "target", ""], rows), "",
           f"cold per-run medians (ms): {', '.join(f'{t:.4f}' for t in ours['cold_ms_runs'])}; "
           f"p90 {ours['cold_p90_ms']:.3f} ms, max {ours['cold_max_ms']:.2f} ms, "
           f"median iterations {ours['cold_iterations_median']:g} (warm {ours['warm_iterations_median']:g})",
           f"batch per run (solves/s): {', '.join(f'{t:,.0f}' for t in ours['batch_per_s_runs'])}",
           f"worst successful error: {ours['max_position_error_mm']:.3f} mm, "
           f"{ours['max_orientation_error_deg']:.3f} deg; "
           f"reasons {ours['reasons']}"]
    if ours["failed_targets"]:
        out.append(f"failed targets (index): {ours['failed_targets'][:20]}")
    if peers:
        out += ["", "peers on the same targets (exported URDF, cold start from zeros, one pass each):"]
        rows = [["prehension ArmIK", n, ours["success_pct"], ours["cold_ms"], ours["cold_success_ms"], 1.0, ""]]
        for name in PEER_LABELS:
            if name in peers:
                p = peers[name]
                rows.append([p["label"], p["targets"], p["success_pct"], p["ms"], p["success_ms"], p["ratio"],
                             f"{p['failures_with_a_joint_on_a_limit']}/{p['failures']}"])
        out.append(_common.format_table(["solver", "targets", "success %", "median ms", "ms if solved", "time ratio",
                                         "failed on a limit"], rows))
        out.append("time ratio = peer median / prehension median cold on the same targets ("
                   + "; ".join(sorted({f"{peers[name]['targets']} targets: "
                                       f"{peers[name]['prehension_ms_same_targets']:.4f} ms"
                                       for name in PEER_LABELS if name in peers})) + ")")
        if "urdf_fk_max_deviation" in peers:
            out.append(f"URDF cross-check: pinocchio FK vs ours at 20 random postures, max deviation "
                       f"{peers['urdf_fk_max_deviation']:.2g} (pose matrix entries, m)")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--targets", type=int, default=1000, help="random reachable targets (default 1000)")
    parser.add_argument("--runs", type=int, default=5, help="timed passes over the targets (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pinocchio-targets", type=int, default=1000,
                        help="targets the pinocchio peer solves (first N; default 1000)")
    parser.add_argument("--ikpy-targets", type=int, default=100, help="targets ikpy solves (first N; default 100)")
    parser.add_argument("--no-peers", action="store_true", help="skip pinocchio and ikpy")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = parser.parse_args(argv)
    if args.targets < 1 or args.runs < 1:
        parser.error("--targets and --runs must be at least 1")

    load_before = _common.load_average()
    model = build_model()
    _, targets = make_targets(model, args.targets, args.seed)
    problems = Problems()
    ours = bench_prehension(model, targets, args.runs, args.seed, problems)
    peers = {} if args.no_peers else run_peers(model, targets, ours, args, problems)
    ours["load_average"] = [load_before, _common.load_average()]
    if args.json:
        ours.pop("cold_seconds")
        verdicts = {k: _common.verdict(ours[k], t, h) for k, (t, h, _) in TARGETS.items()}
        print(json.dumps({"targets": args.targets, "runs": args.runs, "seed": args.seed,
                          "machine": _common.machine(), "prehension": ours, "peers": peers,
                          "verdicts": verdicts, "wrong_answers": problems.items}, indent=2))
    else:
        print(report(ours, peers, args, args.targets))
        if problems.items:
            print("\nWRONG ANSWERS:\n  " + "\n  ".join(problems.items))
    return 1 if problems.items else 0


if __name__ == "__main__":
    sys.exit(main())
