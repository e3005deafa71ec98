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
projected once);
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
from .poses import as_rotations
from .rotations import axis_angle
from .symmetry.given import GivenSymmetries
from .thresholds import thresholds

#: Points per chunk of the (N, n) distance arrays (bounds memory).
CHUNK = 4_000_000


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
        the axis as a fraction of the diameter. Like the toolkit, the samples start at one step
        (the angle 0 is not among them) and compose with every discrete element."""
        given = GivenSymmetries.from_entry(info, "models_info entry")
        discrete = [np.eye(4)] + [np.asarray(m, float).reshape(4, 4) for m in given.discrete]
        samples = []
        for axis, offset in given.continuous:
            count = int(np.ceil(np.pi / step))
            samples += list(_about(np.asarray(axis, float) / np.linalg.norm(axis), np.asarray(offset, float),
                                   np.arange(1, count, dtype=np.float64) * (2.0 * np.pi / count)))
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


def _min_over_angle(cost: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                    n: int) -> NDArray[np.float64]:
    """Per pose, ``min_θ cost(θ)`` where ``cost`` maps (n,) angles to (n,) values:
    bracket on the grid, then golden-section around the best three grid minima."""
    grid = np.radians(np.arange(0.0, 360.0, thresholds.bracket_deg))
    values = np.stack([cost(np.full(n, a)) for a in grid], axis=1)  # (n, G)
    best = values.min(axis=1)
    half = np.radians(thresholds.bracket_deg)
    golden = (np.sqrt(5) - 1) / 2
    for rank in range(3):
        centre = grid[np.argsort(values, axis=1, kind="stable")[:, rank]]
        lo, hi = centre - half, centre + half
        a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
        fa, fb = cost(a), cost(b)
        for _ in range(thresholds.golden_iterations):
            left = fa <= fb
            hi = np.where(left, b, hi)
            lo = np.where(left, lo, a)
            b_new = np.where(left, a, lo + golden * (hi - lo))
            a_new = np.where(left, hi - golden * (hi - lo), b)
            fa_new = np.where(left, np.nan, fb)
            fb_new = np.where(left, fa, np.nan)
            need_a, need_b = np.isnan(fa_new), np.isnan(fb_new)
            a, b = a_new, b_new
            fa = np.where(need_a, cost(a), fa_new)
            fb = np.where(need_b, cost(b), fb_new)
        best = np.minimum(best, np.minimum(fa, fb))
    return best


#: A cost of the angle: per pose, its error at the angles ``theta`` (N,).
AngleCost = Callable[[NDArray[np.float64]], NDArray[np.float64]]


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


def _symmetric_min(points_error: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                   angle_cost: Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], AngleCost],
                   g: NDArray[np.float64], tg: NDArray[np.float64], pts: NDArray[np.float64],
                   symmetries: Symmetries) -> NDArray[np.float64]:
    """``min over S`` of the error of the ground truth's points under ``S``: ``points_error`` of
    them (N, n, 3) for each discrete element, ``angle_cost`` of their lift (:func:`_lift`) minimised
    over the angle where a continuous axis composes with it."""
    best = np.full(len(g), np.inf)
    for d in symmetries.discrete:
        if not symmetries.continuous:
            best = np.minimum(best, points_error(_transform(g @ d[:3, :3], g @ d[:3, 3] + tg, pts)))
            continue
        axis, offset = symmetries.continuous[0]
        best = np.minimum(best, _min_over_angle(angle_cost(*_lift(g, tg, d, axis, offset, pts)), len(g)))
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
    est = _transform(e, te_, p)

    def points_error(gt: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(est - gt, axis=2).max(axis=1)

    def angle_cost(base: NDArray[np.float64], q: NDArray[np.float64], w: NDArray[np.float64]) -> AngleCost:
        delta = base - est
        a = (delta * delta).sum(axis=2) + (q * q).sum(axis=2)
        b, c = 2 * (delta * q).sum(axis=2), 2 * (delta * w).sum(axis=2)
        return lambda theta: np.sqrt(np.maximum(
            (a + b * np.cos(theta)[:, None] + c * np.sin(theta)[:, None]).max(axis=1), 0.0))

    return _symmetric_min(points_error, angle_cost, g, tg, p, sym)


def mspd(r_est: ArrayLike, t_est: ArrayLike, r_gt: ArrayLike, t_gt: ArrayLike, camera: ArrayLike,
         pts: ArrayLike, symmetries: Symmetries | None = None) -> NDArray[np.float64]:
    """MSPD: ``min_S max_x |π(e(x)) − π(g(S x))|`` in pixels, ``(N,)``; ``camera`` is K,
    (3, 3) for every pose or (N, 3, 3) one per pose."""
    e, g = _pairs(r_est, r_gt)
    te_, tg = np.asarray(t_est, float).reshape(-1, 3), np.asarray(t_gt, float).reshape(-1, 3)
    k = np.asarray(camera, float)
    p = np.asarray(pts, float)

    kt = k.T if k.ndim == 2 else np.swapaxes(k, 1, 2)

    def pixels(uvw: NDArray[np.float64]) -> NDArray[np.float64]:
        return uvw[..., :2] / uvw[..., 2:3]

    est = pixels(_transform(e, te_, p) @ kt)
    sym = symmetries or Symmetries()

    def points_error(gt: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.linalg.norm(est - pixels(gt @ kt), axis=2).max(axis=1)

    u, v = np.ascontiguousarray(est[..., 0]), np.ascontiguousarray(est[..., 1])

    def angle_cost(base: NDArray[np.float64], q: NDArray[np.float64], w: NDArray[np.float64]) -> AngleCost:
        # K is linear: the lift is projected once, each angle only mixes and divides, on one
        # contiguous (N, n) array per coordinate.
        kb, kq, kw = ([np.ascontiguousarray(c) for c in np.moveaxis(x @ kt, 2, 0)] for x in (base, q, w))

        def cost(theta: NDArray[np.float64]) -> NDArray[np.float64]:
            c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
            x, y, z = (kb[i] + c * kq[i] + s * kw[i] for i in range(3))
            du, dv = u - x / z, v - y / z
            return np.sqrt((du * du + dv * dv).max(axis=1))

        return cost

    return _symmetric_min(points_error, angle_cost, g, tg, p, sym)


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


def mspd_recall(errors: ArrayLike, image_width: float = 640.0) -> float:
    """BOP average recall of MSPD over thresholds 5…50 px × width/640."""
    return float(recall(errors, np.arange(5, 51, 5) * image_width / 640.0).mean())


def add_s_accuracy(errors: ArrayLike, diameter: float, fraction: float = 0.1) -> float:
    """ADD(-S) accuracy: fraction of poses with error below ``fraction × diameter``."""
    return float(recall(errors, [fraction * diameter])[0])
