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
every point at the angle found (cutting planes, exact: see :func:`_min_over_angle`; a basin
narrower than the grid can be missed, docs/conventions.md §7);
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

    def __call__(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, n) squared errors at the angles ``theta`` (N,)."""
        return self.formula(np.cos(theta)[:, None], np.sin(theta)[:, None], *self.terms)

    def rows(self, rows: NDArray[np.intp] | NDArray[np.bool_]) -> _AngleErrors:
        return _AngleErrors(tuple(t[rows] for t in self.terms), self.formula)

    def points(self, points: NDArray[np.intp]) -> _AngleErrors:
        """The errors of ``points`` (N, k): for each pose, its own k points."""
        return _AngleErrors(tuple(np.take_along_axis(t, points, axis=1) for t in self.terms), self.formula)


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


def _extremes(pts: NDArray[np.float64]) -> NDArray[np.intp]:
    """The points farthest along the 26 directions of a cube's faces, edges and corners: where
    the largest error of a pose usually lies, the cutting planes' first subset."""
    directions = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], float) - 1
    return np.unique(((pts - pts.mean(axis=0)) @ directions.T).argmax(axis=0))


#: Points added per pose and round of cutting planes: the most erring at the angle found.
_ADDED = 4


def _min_over_angle(errors: _AngleErrors, first: NDArray[np.intp]) -> NDArray[np.float64]:
    """Per pose, ``min_θ max_x`` of the squared errors, by cutting planes: minimised over a
    subset of the points (``first``), then checked over all of them at the angle found. Where a
    point outside the subset errs more there, the most erring join that pose's subset and the
    pose is solved again; where none does, the subset's minimum (a lower bound) is attained, so
    it is the minimum over all points. The largest error sits at a few points, so the search
    runs on tens of points instead of all of them; the grid's values only grow by the points
    added."""
    n, count = errors.terms[0].shape
    if count <= 2 * len(first):
        return _least_largest(errors, _grid(errors))[1]
    best = np.empty(n)
    rows = np.arange(n)
    points = np.broadcast_to(first, (n, len(first)))
    part, added, values = errors, points, np.full((n, len(_GRID)), -np.inf)
    for _ in range(thresholds.cutting_rounds):
        values = np.maximum(values, _grid(part.points(added)))
        theta, value = _least_largest(part.points(points), values)
        full = part(theta)
        worst = np.argpartition(full, -_ADDED, axis=1)[:, -_ADDED:]
        open_ = full.max(axis=1) > value
        best[rows[~open_]] = value[~open_]
        if not open_.any():
            return best
        rows, added, values, part = rows[open_], worst[open_], values[open_], part.rows(open_)
        points = np.concatenate([points[open_], added], axis=1)
    best[rows] = _least_largest(part, _grid(part))[1]  # past the rounds: over every point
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


def _pixel_offsets(cos: NDArray[np.float64], sin: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64],
                   *lift: NDArray[np.float64]) -> NDArray[np.float64]:
    """MSPD's squared pixel offsets at a turn, from the estimate's pixels (u, v) and the
    projected lift (its base, cosine and sine parts, three coordinates each)."""
    x, y, z = (lift[i] + cos * lift[3 + i] + sin * lift[6 + i] for i in range(3))
    du, dv = u - x / z, v - y / z
    return du * du + dv * dv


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
        squared = _min_over_angle(angle_errors(*_lift(g, tg, d, axis, offset, pts)), first)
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
        return _AngleErrors((a, 2 * (delta * q).sum(axis=2), 2 * (delta * w).sum(axis=2)), _sinusoids)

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
        return _AngleErrors((u, v, *projected), _pixel_offsets)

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
