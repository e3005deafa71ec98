"""Pose-error metrics, vectorised over N poses, exact where BOP discretises.

Definitions follow the BOP toolkit (``bop_toolkit_lib/pose_error.py``): ``re``,
``te``, ``add``, ``adi`` (ADD-S), ``mssd``, ``mspd``. The toolkit samples a
continuous symmetry at a fixed number of angles; here the minimum over the
angle is solved: MSSD's ``max_x |e(x) − g(R(θ)x)|²`` is an upper envelope of
sinusoids in θ (three numbers per point: ``a + b cos θ + c sin θ``, over the
vertices of the points' convex hull, where a distance between two affine
images is largest), continuous and piecewise smooth, so its minimum is bracketed
on a 5° grid and located by a vectorised golden-section search to 1e-10 rad
(MSPD's the same way, its points turned by Rodrigues' formula once and
projected once). Both search over tens of points, the most erring ones, and check
every point at the angle found (cutting planes, exact: see :func:`_min_over_angle`); the
minimum is certified by bounds per interval (MSSD: each point's exact range over a cell, a
sinusoid's trough; MSPD: Taylor's theorem about the cell's midpoint,
:func:`_pixel_offsets_lower`), cells that may hold a lower basin halved and searched
(:func:`_certified`);
the symmetry-aware rotation error has a closed form (``θ* = atan2(B, A)``,
as in :mod:`pimech.canonical`).

Symmetries are in the model frame, as BOP stores them: discrete ``x ↦ R x + t``
(identity included) and continuous axes through an offset point.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .canonical import best_element
from .error_table import MSPD_REFERENCE_WIDTH
from .poses import as_rotations
from .rotations import axis_angle
from .symmetry.given import GivenSymmetries
from .thresholds import thresholds

#: Points per chunk of the (N, n) distance arrays (bounds memory).
CHUNK = 4_000_000
#: (pose, point) pairs per batch of MSSD and MSPD (about 160 MB of arrays about an axis; larger
#: batches were no faster here).
SYMMETRIC_CHUNK = 1_000_000


@dataclass(frozen=True)
class Symmetries:
    """Model-frame symmetries: ``discrete`` (K, 4, 4) with identity first, and
    ``continuous`` (axis, offset) pairs (at most one axis; ``SO3`` is marked
    by ``full``)."""

    discrete: NDArray[np.float64] = field(default_factory=lambda: np.eye(4)[None])
    continuous: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...] = ()
    full: bool = False

    @classmethod
    def from_bop(cls, info: dict[str, Any]) -> Symmetries:
        """From a ``models_info.json`` entry (identity added), validated as given
        symmetries are (:class:`~pimech.symmetry.given.GivenSymmetries`): a zero
        axis or a matrix that is no rigid motion is an :class:`~pimech.errors.OptionError`."""
        given = GivenSymmetries.from_entry(info, "models_info entry")
        mats = [np.eye(4)] + [np.asarray(m, float).reshape(4, 4) for m in given.discrete]
        cont = tuple((np.asarray(a, float), np.asarray(o, float)) for a, o in given.continuous)
        return cls(np.array(mats), cont[:1], full=len(cont) >= 2)

    @classmethod
    def from_report(cls, report: Any) -> Symmetries:
        return cls.from_bop(report.bop_symmetries())

    @classmethod
    def discretized(cls, info: dict[str, Any], step: float) -> Symmetries:
        """bop_toolkit's discrete set (``misc.get_symmetry_transformations``) of a
        ``models_info.json`` entry, to reproduce its numbers: each continuous axis sampled at
        ``ceil(π / step)`` angles, ``step`` being the largest move of the point furthest from
        the axis as a fraction of the diameter. Like the toolkit (since 2022), the samples start
        at the angle 0 and compose with every discrete element."""
        given = GivenSymmetries.from_entry(info, "models_info entry")
        discrete = [np.eye(4)] + [np.asarray(m, float).reshape(4, 4) for m in given.discrete]
        samples = []
        for axis, offset in given.continuous:
            count = int(np.ceil(np.pi / step))
            samples += list(_about(np.asarray(axis, float) / np.linalg.norm(axis), np.asarray(offset, float),
                                   np.arange(count, dtype=np.float64) * (2.0 * np.pi / count)))
        if not samples:
            return cls(np.array(discrete))
        return cls(np.array([c @ d for d in discrete for c in samples]))


def _pairs(r_est: ArrayLike, r_gt: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    est = as_rotations(r_est, "estimates").reshape(-1, 3, 3)
    return est, as_rotations(r_gt, "ground truth").reshape(-1, 3, 3)


def _angle(r: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.degrees(np.arccos(np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)))


def re(r_est: ArrayLike, r_gt: ArrayLike) -> NDArray[np.float64]:
    """Rotation error in degrees, ``(N,)``: the angle of ``R_est R_gtᵀ``."""
    e, g = _pairs(r_est, r_gt)
    return _angle(e @ np.swapaxes(g, 1, 2))


def te(t_est: ArrayLike, t_gt: ArrayLike) -> NDArray[np.float64]:
    """Translation error ``|t_est − t_gt|``, ``(N,)``."""
    diff = np.asarray(t_est, float).reshape(-1, 3) - np.asarray(t_gt, float).reshape(-1, 3)
    return np.linalg.norm(diff, axis=1)


def _transform(r: NDArray[np.float64], t: NDArray[np.float64],
               pts: NDArray[np.float64]) -> NDArray[np.float64]:
    # A batched matmul: 2.4x einsum's speed on (100, 258) points here.
    return pts @ np.swapaxes(r, 1, 2) + t[:, None, :]


def add(r_est: ArrayLike, t_est: ArrayLike, r_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike) -> NDArray[np.float64]:
    """ADD: mean distance between corresponding model points, ``(N,)``."""
    e, g = _pairs(r_est, r_gt)
    te_, tg = np.asarray(t_est, float).reshape(-1, 3), np.asarray(t_gt, float).reshape(-1, 3)
    p = np.asarray(pts, float)
    # |(Re − Rg) x + (te − tg)|: one (N, n) array per chunk.
    dr, dt = e - g, te_ - tg
    out = np.empty(len(e))
    step = max(1, CHUNK // max(1, len(p)))
    for s in range(0, len(e), step):
        out[s:s + step] = np.linalg.norm(_transform(dr[s:s + step], dt[s:s + step], p), axis=2).mean(axis=1)
    return out


def adi(r_est: ArrayLike, t_est: ArrayLike, r_gt: ArrayLike, t_gt: ArrayLike,
        pts: ArrayLike) -> NDArray[np.float64]:
    """ADI / ADD-S (Hinterstoisser et al. 2012; BOP's ``pose_error.adi``): over the
    *ground-truth* points, the mean distance to the nearest *estimated* point, ``(N,)``.

    One KD-tree of the model points serves every pose: the ground-truth points
    are expressed in the estimated pose's model frame, ``R_eᵀ (R_g x + t_g − t_e)``,
    where the estimated points are the model points themselves.
    """
    from scipy.spatial import cKDTree

    e, g = _pairs(r_est, r_gt)
    te_, tg = np.asarray(t_est, float).reshape(-1, 3), np.asarray(t_gt, float).reshape(-1, 3)
    p = np.asarray(pts, float)
    tree = cKDTree(p)
    rel_r = np.swapaxes(e, 1, 2) @ g
    rel_t = np.einsum("nji,nj->ni", e, tg - te_)
    out = np.empty(len(e))
    step = max(1, CHUNK // max(1, len(p)))
    for s in range(0, len(e), step):
        q = _transform(rel_r[s:s + step], rel_t[s:s + step], p)
        d, _ = tree.query(q.reshape(-1, 3), workers=-1)
        out[s:s + step] = d.reshape(len(q), -1).mean(axis=1)
    return out


def _about(axis: NDArray[np.float64], offset: NDArray[np.float64], theta: NDArray[np.float64]):
    """(k, 4, 4) rotations by ``theta`` about ``axis`` through ``offset``."""
    r = axis_angle(axis, theta)
    m = np.zeros((len(theta), 4, 4))
    m[:, :3, :3] = r
    m[:, :3, 3] = offset - r @ offset
    m[:, 3, 3] = 1
    return m


@dataclass(frozen=True)
class _AngleErrors:
    """Per pose and point, a squared error after a turn by θ about the axis:
    ``formula(cos θ, sin θ, *terms)`` of terms (N, n) each; a subset of the poses or points
    is the same formula over the terms gathered."""

    terms: tuple[NDArray[np.float64], ...]
    formula: Callable[..., NDArray[np.float64]]
    #: ``lower(lo, hi, *terms)``: (N, n) lower bounds of the squared errors over [lo, hi] (N, 1).
    lower: Callable[..., NDArray[np.float64]]

    def __call__(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, n) squared errors at the angles ``theta`` (N,)."""
        return self.formula(np.cos(theta)[:, None], np.sin(theta)[:, None], *self.terms)

    def bound(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) a lower bound of the largest error over [lo, hi] (N,): the largest of the points'
        lower bounds (the largest error is at least each point's)."""
        return self.lower(lo[:, None], hi[:, None], *self.terms).max(axis=1)

    def rows(self, rows: NDArray[np.intp] | NDArray[np.bool_]) -> _AngleErrors:
        return _AngleErrors(tuple(t[rows] for t in self.terms), self.formula, self.lower)

    def points(self, points: NDArray[np.intp]) -> _AngleErrors:
        """The errors of ``points`` (N, k): for each pose, its own k points."""
        return _AngleErrors(tuple(np.take_along_axis(t, points, axis=1) for t in self.terms), self.formula,
                            self.lower)


#: The angles that bracket a minimum (radians).
_GRID = np.radians(np.arange(0.0, 360.0, thresholds.bracket_deg))


def _golden(errors: _AngleErrors, lo: NDArray[np.float64],
            hi: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per pose, the angle in [lo, hi] of least largest error and that error, by golden section."""
    golden = (np.sqrt(5) - 1) / 2
    a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
    fa, fb = errors(a).max(axis=1), errors(b).max(axis=1)
    for _ in range(thresholds.golden_iterations):
        # Keep the side of the smaller value; its inner point is the other's new outer one,
        # so each iteration evaluates one new angle per pose.
        left = fa <= fb
        hi, lo = np.where(left, b, hi), np.where(left, lo, a)
        fresh = np.where(left, hi - golden * (hi - lo), lo + golden * (hi - lo))
        f = errors(fresh).max(axis=1)
        a, b, fa, fb = np.where(left, fresh, b), np.where(left, a, fresh), np.where(left, f, fb), np.where(left, fa, f)
    left = fa <= fb
    return np.where(left, a, b), np.where(left, fa, fb)


def _grid(errors: _AngleErrors) -> NDArray[np.float64]:
    """(N, G): per pose, the largest error at each angle of the bracketing grid."""
    n = len(errors.terms[0])
    return np.stack([errors(np.full(n, a)).max(axis=1) for a in _GRID], axis=1)


def _least_largest(errors: _AngleErrors, values: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Per pose, the angle of least largest error over the points, and that error: from the
    grid's ``values`` (:func:`_grid`), golden section around the best three grid minima."""
    n = len(values)
    order = np.argsort(values, axis=1, kind="stable")
    theta, best = _GRID[order[:, 0]], values[np.arange(n), order[:, 0]]
    half = np.radians(thresholds.bracket_deg)
    for rank in range(3):
        centre = _GRID[order[:, rank]]
        at, value = _golden(errors, centre - half, centre + half)
        better = value < best
        theta, best = np.where(better, at, theta), np.where(better, value, best)
    return theta, best


#: The certificate's cells: a turn cut in 12 (30°, each bounded at once); a cell whose lower
#: bound is below the best value found is halved this many times (to 0.06°), each half kept
#: while its bound still is; golden section then searches every cell left but the one that
#: holds the basin already searched.
_CELLS = np.radians(np.arange(0.0, 360.0, 30.0))
_SPLITS = 9


def _cells_below(errors: _AngleErrors, ceiling: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Every (pose, cell of :data:`_CELLS`) whose lower bound (:meth:`_AngleErrors.bound`: each
    point's exact range over it) is below the pose's ``ceiling``: the pose and the cell's start."""
    n = len(ceiling)
    width = _CELLS[1] - _CELLS[0]
    below = [np.flatnonzero(errors.bound(np.full(n, c), np.full(n, c + width)) < ceiling) for c in _CELLS]
    return (np.concatenate(below).astype(np.intp),
            np.concatenate([np.full(len(rows), c) for c, rows in zip(_CELLS, below, strict=True)]))


def _certified(errors: _AngleErrors, theta: NDArray[np.float64], best: NDArray[np.float64],
               cap: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per pose, the angle and value found made sure of: a cell of the bracketing grid whose
    lower bound is below the best value (and below ``cap``, the best of the other symmetries:
    past it nothing counts) may hold a lower minimum, a basin narrower than the grid; such cells
    are halved and bounded again, their midpoints tried, and golden section searches those
    left, so no basin is missed beyond the last cells' bound."""
    slack = 1e-9 * np.abs(best) + 1e-12  # the bound and the value agree to rounding at the minimum
    searched = theta % (2 * np.pi)  # the basin already located (to 1e-10 rad)
    pose, lo = _cells_below(errors, np.minimum(best, cap) - slack)
    hi = lo + (_CELLS[1] - _CELLS[0])
    for _ in range(_SPLITS):
        if not len(pose):
            return theta, best
        mid = (lo + hi) / 2
        theta, best = _lowest(pose, mid, errors.rows(pose)(mid).max(axis=1), theta, best)
        pose, lo, hi = np.repeat(pose, 2), np.stack([lo, mid], axis=1).ravel(), np.stack([mid, hi], axis=1).ravel()
        keep = errors.rows(pose).bound(lo, hi) < np.minimum(best, cap)[pose] - slack[pose]
        pose, lo, hi = pose[keep], lo[keep], hi[keep]
    # The cells left but the one that holds the basin searched before (its least is known).
    pose, lo, hi = (x[(searched[pose] < lo) | (searched[pose] > hi)] for x in (pose, lo, hi))
    if len(pose):
        at, value = _golden(errors.rows(pose), lo, hi)
        theta, best = _lowest(pose, at, value, theta, best)
    return theta, best


def _lowest(pose: NDArray[np.intp], at: NDArray[np.float64], value: NDArray[np.float64], theta: NDArray[np.float64],
            best: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``theta`` and ``best`` where a candidate (``pose``, angle ``at``, ``value``) is lower."""
    theta, best = theta.copy(), best.copy()
    order = np.lexsort((value, pose))
    first = order[np.r_[True, pose[order][1:] != pose[order][:-1]]]  # each pose's least candidate
    better = value[first] < best[pose[first]]
    theta[pose[first][better]], best[pose[first][better]] = at[first][better], value[first][better]
    return theta, best


def _extremes(pts: NDArray[np.float64]) -> NDArray[np.intp]:
    """The points farthest along the 26 directions of a cube's faces, edges and corners: where
    the largest error of a pose usually lies, the cutting planes' first subset."""
    directions = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], float) - 1
    return np.unique(((pts - pts.mean(axis=0)) @ directions.T).argmax(axis=0))


#: Points added per pose and round of cutting planes: the most erring at the angle found.
_ADDED = 4


def _min_over_angle(errors: _AngleErrors, first: NDArray[np.intp], cap: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per pose, ``min_θ max_x`` of the squared errors where it is below ``cap`` (else ``inf``),
    by cutting planes: minimised over a subset of the points (``first``), then checked over all
    of them at the angle found. Where a point outside the subset errs more there, the most
    erring join that pose's subset and the pose is solved again; where none does, the subset's
    minimum (a lower bound), certified by :func:`_certified`, is attained, so it is the minimum
    over all points. The largest error sits at a few points, so the search runs on tens of
    points instead of all of them; the grid's values only grow by the points added. A pose
    whose bound over the subset is nowhere below ``cap`` is not searched."""
    n, count = errors.terms[0].shape
    best = np.full(n, np.inf)
    if count <= 2 * len(first):
        theta, value = _least_largest(errors, _grid(errors))
        return _certified(errors, theta, value, cap)[1]
    points = np.broadcast_to(first, (n, len(first)))
    # the poses this symmetry may improve: a bound below the others' best somewhere
    rows = (np.arange(n) if np.isinf(cap).all()
            else np.unique(_cells_below(errors.points(points), cap)[0]))
    part, points = errors.rows(rows), points[rows]
    added, values = points, np.full((len(rows), len(_GRID)), -np.inf)
    for _ in range(thresholds.cutting_rounds):
        if not len(rows):
            return best
        values = np.maximum(values, _grid(part.points(added)))
        subset = part.points(points)
        theta, value = _least_largest(subset, values)
        full = part(theta)
        open_ = full.max(axis=1) > value
        closing = np.flatnonzero(~open_)
        if len(closing):  # made sure of over the subset; a lower basin found there is checked over all
            sure_theta, sure = _certified(subset.rows(closing), theta[closing], value[closing], cap[rows[closing]])
            lower = sure < value[closing]
            theta[closing[lower]] = sure_theta[lower]
            full[closing[lower]] = part.rows(closing[lower])(sure_theta[lower])
            value[closing] = sure
            open_ = full.max(axis=1) > value
        best[rows[~open_]] = value[~open_]
        worst = np.argpartition(full, -_ADDED, axis=1)[:, -_ADDED:]
        rows, added, values, part = rows[open_], worst[open_], values[open_], part.rows(open_)
        points = np.concatenate([points[open_], added], axis=1)
    if len(rows):  # past the rounds: over every point
        theta, value = _least_largest(part, _grid(part))
        best[rows] = _certified(part, theta, value, cap[rows])[1]
    return best


def _lift(g: NDArray[np.float64], tg: NDArray[np.float64], d: NDArray[np.float64], axis: NDArray[np.float64],
          offset: NDArray[np.float64], pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """The ground truth's points under ``d`` after a turn by θ about the axis, in the camera frame, as
    ``P + cos θ Q + sin θ W`` (three (N, n, 3) arrays): Rodrigues' formula, once for every angle."""
    axis = axis / np.linalg.norm(axis)
    v = pts - offset
    along = np.outer(v @ axis, axis)
    r = g @ d[:3, :3]
    turned = np.swapaxes(r, 1, 2)
    return _transform(r, g @ d[:3, 3] + tg, offset + along), (v - along) @ turned, np.cross(axis, v) @ turned


def _sinusoids(cos: NDArray[np.float64], sin: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64],
               c: NDArray[np.float64]) -> NDArray[np.float64]:
    """MSSD's squared distances at a turn: ``a + b cos θ + c sin θ`` per point."""
    return a + b * cos + c * sin


def _sinusoids_lower(lo: NDArray[np.float64], hi: NDArray[np.float64], a: NDArray[np.float64],
                     b: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    """MSSD's squared distances over [lo, hi] (shorter than half a turn): each sinusoid's least
    there, at an end or, where its slope rises at ``hi`` after falling at ``lo``, its trough
    ``a − √(b² + c²)``."""
    cos_lo, sin_lo, cos_hi, sin_hi = np.cos(lo), np.sin(lo), np.cos(hi), np.sin(hi)
    ends = np.minimum(a + b * cos_lo + c * sin_lo, a + b * cos_hi + c * sin_hi)
    trough = (c * cos_lo - b * sin_lo < 0) & (c * cos_hi - b * sin_hi > 0)
    return np.where(trough, a - np.hypot(b, c), ends)


def _pixel_offsets(cos: NDArray[np.float64], sin: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64],
                   *lift: NDArray[np.float64]) -> NDArray[np.float64]:
    """MSPD's squared pixel offsets at a turn, from the estimate's pixels (u, v) and the
    projected lift (its base, cosine and sine parts, three coordinates each)."""
    x, y, z = (lift[i] + cos * lift[3 + i] + sin * lift[6 + i] for i in range(3))
    du, dv = u - x / z, v - y / z
    return du * du + dv * dv


def _pixel_offsets_lower(lo: NDArray[np.float64], hi: NDArray[np.float64], u: NDArray[np.float64],
                         v: NDArray[np.float64], *lift: NDArray[np.float64]) -> NDArray[np.float64]:
    """MSPD's squared pixel offsets over [lo, hi], from below, by Taylor's theorem about the
    midpoint ``m`` (half-width ``h``). A lifted coordinate ``c + c_q cos θ + c_w sin θ`` and its
    derivatives are at most ``A = √(c_q² + c_w²)`` a radian, so over the cell the projection
    ``p = (x/z, y/z)`` moves at most ``L`` and bends at most ``C`` a radian (the quotient rule's
    terms where depth is least, ``z_m − A_z h``). The offset ``d = |p − (u, v)|`` is then at least
    ``d(m) − L h``, and ``d(m) − |d'(m)| h − C h²/2`` (``|a + b t| ≥ |a| + t a·b/|a|``): the larger
    of the two. No bound (0) where depth may reach the camera."""
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    cos, sin = np.cos(mid), np.sin(mid)
    x, y, z = (lift[i] + cos * lift[3 + i] + sin * lift[6 + i] for i in range(3))
    dx, dy, dz = (cos * lift[6 + i] - sin * lift[3 + i] for i in range(3))
    ax, ay, az = (np.hypot(lift[3 + i], lift[6 + i]) for i in range(3))
    nearest = z - az * half
    valid = nearest > 0.0
    zn = np.where(valid, nearest, 1.0)
    far_x, far_y, far_z = np.abs(x) + ax * half, np.abs(y) + ay * half, z + az * half
    speed = np.hypot(ax * far_z + far_x * az, ay * far_z + far_y * az) / (zn * zn)
    bend = np.hypot(ax / zn + (2 * ax * az + far_x * az) / zn**2 + 2 * far_x * az * az / zn**3,
                    ay / zn + (2 * ay * az + far_y * az) / zn**2 + 2 * far_y * az * az / zn**3)
    ex, ey = x / z - u, y / z - v
    offset = np.hypot(ex, ey)
    slope = np.abs(ex * (dx * z - x * dz) + ey * (dy * z - y * dz)) / (z * z * np.maximum(offset, 1e-300))
    best = np.maximum(offset - speed * half, offset - slope * half - bend * half * half / 2)
    return np.where(valid, np.maximum(best, 0.0), 0.0) ** 2


def _symmetric_min(points_error: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                   angle_errors: Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
                                          _AngleErrors],
                   g: NDArray[np.float64], tg: NDArray[np.float64], pts: NDArray[np.float64],
                   symmetries: Symmetries) -> NDArray[np.float64]:
    """``min over S`` of the error of the ground truth's points under ``S``: ``points_error`` of
    them (N, n, 3) for each discrete element; where a continuous axis composes with it, the
    square root of ``angle_errors`` of their lift (:func:`_lift`) minimised over the angle."""
    best = np.full(len(g), np.inf)
    first = _extremes(pts) if symmetries.continuous else None
    for d in symmetries.discrete:
        if first is None:
            best = np.minimum(best, points_error(_transform(g @ d[:3, :3], g @ d[:3, 3] + tg, pts)))
            continue
        axis, offset = symmetries.continuous[0]
        squared = _min_over_angle(angle_errors(*_lift(g, tg, d, axis, offset, pts)), first, best * best)
        best = np.minimum(best, np.sqrt(np.maximum(squared, 0.0)))
    return best


def _hull_vertices(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The vertices of the points' convex hull. The distance between two affine images of a
    point is a convex function of it, so its largest value over the points is at one of them:
    MSSD over them is MSSD over all (a flat or tiny set keeps every point)."""
    from scipy.spatial import ConvexHull, QhullError  # 0.3 s: on the first MSSD, not with pimech.metrics

    if len(pts) < 8:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):
        return pts


def _by_rows(error: Callable[..., NDArray[np.float64]], points: int, per_pose: tuple[NDArray[np.float64], ...],
             *shared: Any) -> NDArray[np.float64]:
    """``error(*per_pose, *shared)`` in batches of the poses of at most :data:`SYMMETRIC_CHUNK`
    (pose, point) pairs: a continuous axis's lift holds about twenty (N, n) arrays."""
    n = len(per_pose[0])
    step = max(1, SYMMETRIC_CHUNK // max(1, points))
    if n <= step:
        return error(*per_pose, *shared)
    return np.concatenate([error(*(a[s:s + step] for a in per_pose), *shared) for s in range(0, n, step)])


def mssd(r_est: ArrayLike, t_est: ArrayLike, r_gt: ArrayLike, t_gt: ArrayLike, pts: ArrayLike,
         symmetries: Symmetries | None = None) -> NDArray[np.float64]:
    """MSSD: ``min_S max_x |e(x) − g(S x)|``, ``(N,)``.

    About a continuous axis, each point's squared distance is ``a + b cos θ + c sin θ``
    (the ground truth's point runs on a circle), so the cost of an angle is the upper envelope
    of those sinusoids, three numbers per point.
    """
    e, g = _pairs(r_est, r_gt)
    te_, tg = np.asarray(t_est, float).reshape(-1, 3), np.asarray(t_gt, float).reshape(-1, 3)
    sym = symmetries or Symmetries()
    if sym.full:
        # Any rotation about the centre is a symmetry: the best one makes the
        # two rotations agree, leaving the distance between the centre's images.
        centre = sym.continuous[0][1]
        return np.linalg.norm(e @ centre + te_ - (g @ centre + tg), axis=1)
    p = _hull_vertices(np.asarray(pts, float))
    return _by_rows(_mssd_rows, len(p), (e, te_, g, tg), p, sym)


def _mssd_rows(e: NDArray[np.float64], te_: NDArray[np.float64], g: NDArray[np.float64], tg: NDArray[np.float64],
               p: NDArray[np.float64], sym: Symmetries) -> NDArray[np.float64]:
    est = _transform(e, te_, p)

    def points_error(gt: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(est - gt, axis=2).max(axis=1)

    def angle_errors(base: NDArray[np.float64], q: NDArray[np.float64], w: NDArray[np.float64]) -> _AngleErrors:
        delta = base - est
        a = (delta * delta).sum(axis=2) + (q * q).sum(axis=2)
        return _AngleErrors((a, 2 * (delta * q).sum(axis=2), 2 * (delta * w).sum(axis=2)), _sinusoids,
                            _sinusoids_lower)

    return _symmetric_min(points_error, angle_errors, g, tg, p, sym)


def mspd(r_est: ArrayLike, t_est: ArrayLike, r_gt: ArrayLike, t_gt: ArrayLike, camera: ArrayLike,
         pts: ArrayLike, symmetries: Symmetries | None = None) -> NDArray[np.float64]:
    """MSPD: ``min_S max_x |π(e(x)) − π(g(S x))|`` in pixels, ``(N,)``; ``camera`` is K,
    (3, 3) for every pose or (N, 3, 3) one per pose."""
    e, g = _pairs(r_est, r_gt)
    te_, tg = np.asarray(t_est, float).reshape(-1, 3), np.asarray(t_gt, float).reshape(-1, 3)
    k = np.asarray(camera, float)
    p = np.asarray(pts, float)
    sym = symmetries or Symmetries()
    if k.ndim == 3:
        return _by_rows(_mspd_rows, len(p), (e, te_, g, tg, k), p, sym)
    return _by_rows(_mspd_rows, len(p), (e, te_, g, tg), k, p, sym)


def _mspd_rows(e: NDArray[np.float64], te_: NDArray[np.float64], g: NDArray[np.float64], tg: NDArray[np.float64],
               k: NDArray[np.float64], p: NDArray[np.float64], sym: Symmetries) -> NDArray[np.float64]:
    kt = k.T if k.ndim == 2 else np.swapaxes(k, 1, 2)

    def pixels(uvw: NDArray[np.float64]) -> NDArray[np.float64]:
        return uvw[..., :2] / uvw[..., 2:3]

    est = pixels(_transform(e, te_, p) @ kt)

    def points_error(gt: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(est - pixels(gt @ kt), axis=2).max(axis=1)

    u, v = np.ascontiguousarray(est[..., 0]), np.ascontiguousarray(est[..., 1])

    def angle_errors(base: NDArray[np.float64], q: NDArray[np.float64], w: NDArray[np.float64]) -> _AngleErrors:
        # K is linear: the lift is projected once, each angle only mixes and divides, on one
        # contiguous (N, n) array per coordinate.
        projected = [np.ascontiguousarray(c) for x in (base, q, w) for c in np.moveaxis(x @ kt, 2, 0)]
        return _AngleErrors((u, v, *projected), _pixel_offsets, _pixel_offsets_lower)

    return _symmetric_min(points_error, angle_errors, g, tg, p, sym)


def re_sym(r_est: ArrayLike, r_gt: ArrayLike, symmetries: Symmetries | None = None) -> NDArray[np.float64]:
    """Symmetry-aware rotation error: ``min_S angle(R_est, R_gt R_S)`` in degrees, exact."""
    e, g = _pairs(r_est, r_gt)
    sym = symmetries or Symmetries()
    if sym.full:
        return np.zeros(len(e))
    m = np.swapaxes(e, 1, 2) @ g  # tr(R_eᵀ R_g R_s) is the cosine to maximise
    axis = sym.continuous[0][0] if sym.continuous else None
    best, _, _ = best_element(m, np.ascontiguousarray(sym.discrete[:, :3, :3]), axis)
    return np.degrees(np.arccos(np.clip((best - 1) / 2, -1.0, 1.0)))


def recall(errors: ArrayLike, thresholds: ArrayLike) -> NDArray[np.float64]:
    """Fraction of errors strictly below each threshold, ``(T,)``."""
    err = np.asarray(errors, float).reshape(-1)
    th = np.asarray(thresholds, float).reshape(-1)
    return (err[None, :] < th[:, None]).mean(axis=1)


def mssd_recall(errors: ArrayLike, diameter: float) -> float:
    """BOP average recall of MSSD over thresholds 0.05…0.5 × diameter."""
    return float(recall(errors, np.arange(0.05, 0.51, 0.05) * diameter).mean())


def mspd_recall(errors: ArrayLike, image_width: float = MSPD_REFERENCE_WIDTH) -> float:
    """BOP average recall of MSPD over thresholds 5…50 px × width/640."""
    return float(recall(errors, np.arange(5, 51, 5) * image_width / MSPD_REFERENCE_WIDTH).mean())


def add_s_accuracy(errors: ArrayLike, diameter: float, fraction: float = 0.1) -> float:
    """ADD(-S) accuracy: fraction of poses with error below ``fraction × diameter``."""
    return float(recall(errors, [fraction * diameter])[0])
