"""Grasp quality: the Ferrari–Canny epsilon and the volume of the grasp wrench space.

Beyond the paper (Huang et al. 1995 only say whether the fingers touch); this is how
the field scores a grasp (Ferrari & Canny 1992; Miller & Allen 2004, GraspIt!).
docs/grasp_quality.md has the definitions, the conventions and measured figures.

Conventions (every array says its shape, unit and frame where it enters):

* contact points ``(k, 3)`` float, metres, world frame;
* contact normals ``(k, 3)`` float, world frame: the object's **outward** surface
  normal at each contact (what a collision query returns). The force a finger can push
  with points the other way, ``d = −n``, into the object. Normals are normalised here;
  a zero normal raises;
* the reference point ``center`` ``(3,)`` float, metres (the object's centre), about
  which torques are taken;
* ``torque_scale`` ρ, metres: torques are divided by it so that forces and torques are
  commensurate; GraspIt! uses the largest distance from the centre to the surface;
* each contact's Coulomb friction cone (coefficient μ) is linearised into ``edges``
  forces of **unit normal component**: ``f_j = d + μ (cos θ_j t₁ + sin θ_j t₂)``,
  θ_j = 2πj/edges, so every edge lies on the cone (half-angle atan μ) and the L1 bound
  is "the sum of the normal forces is at most 1" (Ferrari & Canny's normalisation);
* each edge gives the 6-D wrench ``w = (f, (p − c) × f / ρ)`` (dimensionless).

Models: ``"hard"`` is the hard-finger point contact with friction (3 force components
per contact). ``"soft"`` adds the torsional friction of a soft finger pad: a moment
about the contact normal of at most ``γ · f_n`` (γ, metres, the torsional coefficient;
default ``DEFAULT_PATCH_RADIUS · μ``, a 1 cm patch). It is linearised by two more
primitives per contact, the pure normal push carrying ± the largest moment,
``(d, ((p − c) × d ± γ d) / ρ)``: together with the cone edges their hull is an inner
approximation of the elliptic limit surface of Howe & Cutkosky used by Ciocarlie et al.
(2007). A pure torque with no normal force is *not* a primitive: the moment is bounded
by γ times the normal force, and the L1 budget counts normal force.

Qualities (all dimensionless):

* ``epsilon``: Ferrari–Canny L1 quality, the radius of the largest origin-centred ball
  inside ``conv(∪ wrenches)`` (GraspIt!'s default "epsilon"); 0 when the origin is not
  strictly inside (not force closure);
* ``volume``: the 6-D volume of the same hull;
* ``epsilon_linf`` (on request, it costs a Minkowski sum): the same radius for the L∞
  set ``⊕_i conv({0} ∪ wrenches_i)``, every contact's normal force at most 1.

Failures the caller expects (fewer than 2 contacts, a flat wrench set, the origin
outside) are results with a ``reason``; a broken contract (wrong shape, NaN, negative
μ, unknown model) raises :class:`GraspQualityError`. Everything here is pure.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from prehension.server.errors import ServerError

log = logging.getLogger(__name__)

#: Contact models accepted by :func:`grasp_quality`.
MODELS: tuple[str, ...] = ("hard", "soft")
#: Friction coefficient μ of the grasp quality: the one value the grasp pipeline, the
#: scene and ``prehension grasp`` use.
DEFAULT_MU = 0.5
DEFAULT_EDGES = 8
#: Contact patch radius (metres) of the default soft-finger torsional coefficient γ = r·μ.
DEFAULT_PATCH_RADIUS = 0.01

# Wrenches are O(1) (unit normal force, torque over ρ), so absolute tolerances work.
# A hull whose nearest facet is closer than this is "touching the origin": not closure.
CLOSURE_TOL = 1e-9
# Relative singular value below which the wrench set is taken as flat (lower-dimensional).
_FLAT_TOL = 1e-9
# The L∞ Minkowski sum is pruned to hull vertices after every contact; if the unpruned
# sum, (primitives + 1)^contacts points, is larger than this, epsilon_linf is None.
# 250 admits two contacts (81 or 121 candidates, up to ~30 ms); three hard contacts (729
# candidates, ~74 000 facets) already take seconds (docs/grasp_quality.md).
LINF_MAX_POINTS = 250


class GraspQualityError(ServerError):
    """Broken contract for a grasp-quality query: shapes, non-finite values, bad parameters."""


@dataclass(frozen=True)
class GraspQuality:
    """Quality of one grasp. Dimensionless except ``mu``'s own units (none).

    ``epsilon`` ≥ 0 is the L1 Ferrari–Canny radius, ``volume`` ≥ 0 the 6-D hull volume,
    ``force_closure`` is ``epsilon > 0``; ``contacts`` the number of contacts scored;
    ``reason`` says in words why (``"force closure"`` or what failed);
    ``epsilon_linf`` the L∞ radius when it was asked for and computed, else None.
    """

    epsilon: float
    volume: float
    force_closure: bool
    contacts: int
    model: str
    mu: float
    reason: str
    epsilon_linf: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/msgpack-ready dict (Python floats, ints, bools, str, None)."""
        return asdict(self)


# ---------------------------------------------------------------------------------
# validation


def _as_array(name: str, value: Any) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GraspQualityError(f"{name} must be numeric, got {type(value).__name__}") from exc


def _as_vectors(name: str, value: Any, rows: int | None = None) -> np.ndarray:
    arr = _as_array(name, value)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GraspQualityError(f"{name} must have shape (k, 3), got {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise GraspQualityError(f"{name} has {arr.shape[0]} rows, expected {rows}")
    if not np.isfinite(arr).all():
        raise GraspQualityError(f"{name} contains NaN or infinity")
    return arr


def _unit_rows(name: str, arr: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(arr, axis=1)
    if arr.shape[0] and norms.min() < 1e-12:
        raise GraspQualityError(f"{name} row {int(norms.argmin())} has zero length")
    return arr / norms[:, None] if arr.shape[0] else arr


def _check_scalar(name: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool):
        raise GraspQualityError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise GraspQualityError(f"{name} must be a number, got {value!r}") from exc
    if not np.isfinite(v):
        raise GraspQualityError(f"{name} must be finite, got {v}")
    if v < 0 or (positive and v == 0):
        raise GraspQualityError(f"{name} must be {'> 0' if positive else '>= 0'}, got {v}")
    return v


def _check_edges(edges: Any) -> int:
    if isinstance(edges, bool) or not isinstance(edges, (int, np.integer)) or edges < 3:
        raise GraspQualityError(f"edges must be an integer >= 3, got {edges!r}")
    return int(edges)


def _check_model(model: Any) -> str:
    if model not in MODELS:
        raise GraspQualityError(f"unknown contact model {model!r}; expected one of {', '.join(MODELS)}")
    return model


# ---------------------------------------------------------------------------------
# wrenches


def tangent_frames(directions: np.ndarray, tangents: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents ``(t1, t2)``, each ``(k, 3)``, with ``t1 × t2 = d`` for unit ``d``.

    ``directions`` ``(k, 3)`` unit. Without ``tangents`` the first tangent is built from
    the world axis least aligned with each direction (deterministic, but not rotation
    equivariant: rotating a grasp turns its linearised cones by some phase). With
    ``tangents`` ``(k, 3)`` the first tangent is that vector made orthogonal to ``d``;
    one parallel to ``d`` raises :class:`GraspQualityError`.
    """
    k = directions.shape[0]
    if tangents is None:
        helper = np.zeros((k, 3))
        helper[np.arange(k), np.abs(directions).argmin(axis=1)] = 1.0
    else:
        helper = _as_vectors("tangents", tangents, rows=k)
    t1 = helper - np.einsum("ij,ij->i", helper, directions)[:, None] * directions
    norms = np.linalg.norm(t1, axis=1)
    if k and norms.min() < 1e-9:
        raise GraspQualityError(f"tangents row {int(norms.argmin())} is parallel to its normal")
    t1 = t1 / norms[:, None]
    t2 = np.cross(directions, t1)
    return t1, t2


def friction_cone_edges(
    normals: np.ndarray,
    mu: float = DEFAULT_MU,
    edges: int = DEFAULT_EDGES,
    tangents: np.ndarray | None = None,
) -> np.ndarray:
    """Linearised friction cones: ``(k, edges, 3)`` forces, unit normal component.

    ``normals`` ``(k, 3)`` are the object's OUTWARD normals; every edge is
    ``−n + μ (cos θ_j t1 + sin θ_j t2)``, at angle atan μ from the push direction −n,
    of length √(1 + μ²). ``tangents`` as in :func:`tangent_frames`.
    """
    n = _unit_rows("normals", _as_vectors("normals", normals))
    mu = _check_scalar("mu", mu)
    edges = _check_edges(edges)
    d = -n
    t1, t2 = tangent_frames(d, tangents)
    theta = 2.0 * np.pi * np.arange(edges) / edges
    return d[:, None, :] + mu * (np.cos(theta)[None, :, None] * t1[:, None, :]
                                 + np.sin(theta)[None, :, None] * t2[:, None, :])


def contact_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    torque_scale: float,
    *,
    mu: float = DEFAULT_MU,
    edges: int = DEFAULT_EDGES,
    model: str = "hard",
    torsion: float | None = None,
    tangents: np.ndarray | None = None,
) -> np.ndarray:
    """Primitive wrenches of every contact: ``(k, m, 6)``, rows ``(f, (p − c) × f / ρ)``.

    ``m = edges`` for ``"hard"``, ``edges + 2`` for ``"soft"`` (the two torsion
    primitives ``(d, ((p − c) × d ± γ d) / ρ)`` come last). ``torsion`` γ in metres,
    default ``DEFAULT_PATCH_RADIUS * mu``. Shapes and units as in the module docstring.
    Raises :class:`GraspQualityError` on a broken contract.
    """
    p = _as_vectors("points", points)
    k = p.shape[0]
    n = _unit_rows("normals", _as_vectors("normals", normals, rows=k))
    c = _as_array("center", center)
    if c.shape != (3,):
        raise GraspQualityError(f"center must have shape (3,), got {c.shape}")
    if not np.isfinite(c).all():
        raise GraspQualityError("center contains NaN or infinity")
    rho = _check_scalar("torque_scale", torque_scale, positive=True)
    mu = _check_scalar("mu", mu)
    model = _check_model(model)
    gamma = DEFAULT_PATCH_RADIUS * mu if torsion is None else _check_scalar("torsion", torsion)

    forces = friction_cone_edges(n, mu, edges, tangents)          # (k, e, 3)
    arm = (p - c)[:, None, :]                                       # (k, 1, 3)
    torques = np.cross(arm, forces) / rho                           # (k, e, 3)
    wrenches = np.concatenate([forces, torques], axis=2)
    if model == "soft":
        d = -n
        base = np.cross(p - c, d)
        twist = gamma * d
        soft = np.stack([
            np.concatenate([d, (base + twist) / rho], axis=1),
            np.concatenate([d, (base - twist) / rho], axis=1),
        ], axis=1)                                                  # (k, 2, 6)
        wrenches = np.concatenate([wrenches, soft], axis=1)
    return wrenches


# ---------------------------------------------------------------------------------
# hulls


def _affine_basis(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, basis rows) of the affine span of ``points`` (n, D); basis (r, D)."""
    mean = points.mean(axis=0)
    centred = points - mean
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    rank = int((s > _FLAT_TOL * s[0]).sum()) if s.size and s[0] > 0 else 0
    return mean, vt[:rank]


def _qhull(points: np.ndarray) -> ConvexHull:
    # Cone edges make highly degenerate point sets (each contact's edges are coplanar),
    # on which exact merging costs about twice the time of joggling ('QJ', a
    # deterministic ~1e-11 perturbation: epsilon and volume move by ~1e-10 relative,
    # far below CLOSURE_TOL's concern). The rank test before this has already sorted
    # out genuinely flat sets; exact triangulated merging is the fallback.
    try:
        return ConvexHull(points, qhull_options="QJ")
    except QhullError:
        log.debug("joggled qhull failed on %d points; retrying with exact merging", len(points))
        return ConvexHull(points, qhull_options="Qt")


def hull_quality(wrenches: np.ndarray) -> tuple[float, float, str]:
    """``(epsilon, volume, reason)`` of ``conv(wrenches)``, ``wrenches`` ``(n, 6)``.

    ``epsilon`` is the smallest distance from the origin to a facet plane when the
    origin is strictly inside, else 0; ``volume`` the 6-D volume (0 when the set is
    flat: singular values below 1e-9 of the largest). The closure threshold
    ``CLOSURE_TOL`` is absolute, made for O(1) wrenches like :func:`contact_wrenches`'
    (any dimension D works the same: ``wrenches`` (n, D)). Never raises on geometry;
    shapes are the caller's business.
    """
    w = np.asarray(wrenches, dtype=float)
    dim = w.shape[1]
    if w.shape[0] <= dim:
        return 0.0, 0.0, f"{w.shape[0]} wrenches cannot enclose a {dim}-D volume"
    _, basis = _affine_basis(w)
    if basis.shape[0] < dim:
        return 0.0, 0.0, f"wrench space is flat: spans {basis.shape[0]} of {dim} dimensions"
    try:
        hull = _qhull(w)
    except QhullError as exc:  # pragma: no cover - the rank test catches flat sets first
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "error"
        return 0.0, 0.0, f"qhull failed: {first}"
    # Facet planes are normal·x + offset ≤ 0 inside, with unit normals, so the origin's
    # distance to each plane is −offset (positive when it is on the inner side).
    epsilon = float(-hull.equations[:, -1].max())
    volume = float(hull.volume)
    if epsilon <= CLOSURE_TOL:
        return 0.0, volume, "not force closure: the origin is not inside the wrench hull"
    return epsilon, volume, "force closure"


def _prune_to_vertices(points: np.ndarray) -> np.ndarray:
    """The vertices of ``conv(points)`` (in its affine span, however flat)."""
    mean, basis = _affine_basis(points)
    r = basis.shape[0]
    if r == 0:
        return points[:1]
    coords = (points - mean) @ basis.T
    if r == 1:
        return points[[coords[:, 0].argmin(), coords[:, 0].argmax()]]
    if points.shape[0] <= r + 1:
        return points
    return points[_qhull(coords).vertices]


def linf_epsilon(wrenches: np.ndarray, max_points: int = LINF_MAX_POINTS) -> float | None:
    """L∞ Ferrari–Canny radius of ``⊕_i conv({0} ∪ wrenches[i])``; ``wrenches`` ``(k, m, 6)``.

    The Minkowski sum is built one contact at a time and pruned to hull vertices after
    each (in the affine span of the partial sum, which stays flat for the first few
    contacts). Returns None, before any work, when the unpruned sum would have more than
    ``max_points`` points, ``(m + 1)^k``: pruning removes almost nothing at these sizes,
    so the bound is also what the hulls would face, and it is known up front.
    """
    w = np.asarray(wrenches, dtype=float)
    k, m, dim = w.shape
    if float(m + 1) ** k > max_points:
        log.info("epsilon_linf given up: (%d + 1)^%d candidate points > %d", m, k, max_points)
        return None
    zero = np.zeros((1, dim))
    acc = zero
    for i in range(k):
        vi = np.concatenate([zero, w[i]], axis=0)
        candidates = (acc[:, None, :] + vi[None, :, :]).reshape(-1, dim)
        # the last sum goes straight to the quality hull: pruning it first would hull twice
        acc = candidates if i == k - 1 else _prune_to_vertices(candidates)
    epsilon, _, _ = hull_quality(acc)
    return epsilon


def grasp_quality(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    torque_scale: float,
    *,
    mu: float = DEFAULT_MU,
    edges: int = DEFAULT_EDGES,
    model: str = "hard",
    torsion: float | None = None,
    tangents: np.ndarray | None = None,
    linf: bool = False,
) -> GraspQuality:
    """Score a grasp: Ferrari–Canny L1 epsilon and wrench-space volume.

    ``points`` ``(k, 3)`` metres world; ``normals`` ``(k, 3)`` the object's OUTWARD
    normals at the contacts (force pushes along −normal); ``center`` ``(3,)`` metres,
    the torque origin; ``torque_scale`` ρ > 0 metres (the object's largest radius);
    ``mu`` ≥ 0; ``edges`` ≥ 3 friction-cone edges; ``model`` ``"hard"`` or ``"soft"``;
    ``torsion`` γ metres (soft model, default ``DEFAULT_PATCH_RADIUS * mu``);
    ``tangents`` optional ``(k, 3)`` first tangent per contact (fixes the phase of the
    linearised cones); ``linf`` also computes ``epsilon_linf`` (slower, see docs).

    Fewer than 2 contacts or a flat wrench set give epsilon 0, volume 0,
    ``force_closure=False`` and a ``reason``. Bad shapes or values raise
    :class:`GraspQualityError`.
    """
    w = contact_wrenches(points, normals, center, torque_scale, mu=mu, edges=edges,
                         model=model, torsion=torsion, tangents=tangents)
    k = w.shape[0]
    mu = float(mu)
    if k < 2:
        return GraspQuality(0.0, 0.0, False, k, model, mu, f"{k} contact(s): at least 2 are needed",
                            0.0 if linf else None)
    epsilon, volume, reason = hull_quality(w.reshape(-1, 6))
    eps_linf = None
    if linf:
        # The L∞ set contains the L1 set, so it cannot be in closure when L1 is not.
        eps_linf = linf_epsilon(w) if epsilon > 0 else 0.0
    return GraspQuality(epsilon, volume, epsilon > 0, k, model, mu, reason, eps_linf)
