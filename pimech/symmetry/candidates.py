"""Axis hypotheses: where a symmetry axis may lie, before refinement.

* The principal axes. An N-fold axis with N ≥ 3 (and a continuous one) is
  always one of them: it makes two moments equal and is the third.
* A 2-fold axis is an eigenvector of an exactly symmetric shape too, but when
  two moments are close a small detail turns the eigenvectors in their plane
  arbitrarily (on a real T-LESS part, 17° away from the 2-fold axis). So the
  plane of every pair of moments closer than :data:`thresholds.plane_gap` is sampled.
* Geometry: the dominant directions of the area-weighted face normals (the
  extended Gaussian image). A 2-fold axis lies along a large flat face's
  normal, or halfway between two large faces it swaps.
* Isotropic and nearly isotropic shapes: the critical directions of the
  spherical mass profile (every axis of a finite rotation group is one).

Directions are unit vectors in model coordinates; duplicates (within
:data:`np.radians(thresholds.same_direction_deg)`, either sense) are dropped, first kept.
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import NDArray

from ..frame import Frame, FrameSelector, fibonacci_sphere
from ..geometry import Geometry
from ..thresholds import thresholds


def unique_directions(directions: list[NDArray[np.float64]], angle: float = np.radians(thresholds.same_direction_deg)
                      ) -> list[NDArray[np.float64]]:
    out: list[NDArray[np.float64]] = []
    for d in directions:
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            continue
        d = d / n
        if all(abs(float(d @ o)) < np.cos(angle) for o in out):
            out.append(d)
    return out


def near_degenerate_planes(frame: Frame) -> list[NDArray[np.float64]]:
    """Directions sampled in the planes of pairs of nearly equal moments."""
    m, v = frame.moments, frame.rotation
    top = max(float(m[2]), 1e-300)
    out = []
    for i, j in ((0, 1), (1, 2), (0, 2)):
        if abs(float(m[j] - m[i])) / top < thresholds.plane_gap:
            for t in np.radians(np.arange(thresholds.plane_step_deg, 180.0, thresholds.plane_step_deg)):
                out.append(np.cos(t) * v[:, i] + np.sin(t) * v[:, j])
    return out


def normal_clusters(geometry: Geometry, normals: NDArray[np.float64] | None = None
                    ) -> list[tuple[NDArray[np.float64], float]]:
    """Dominant face-normal directions with their share of the area, largest first.

    Normals are binned on 2000 near-uniform directions (a normal and its
    opposite count apart: a slab's two faces are two clusters).
    """
    from scipy.spatial import cKDTree

    if geometry.faces is not None:
        v, f = geometry.vertices, geometry.faces
        step = max(1, f.shape[0] // 50_000)
        f = f[::step]
        cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        weight = np.linalg.norm(cross, axis=1)
        ok = weight > 0
        dirs, weight = cross[ok] / weight[ok, None], weight[ok]
    elif normals is not None:
        dirs, weight = normals, np.ones(normals.shape[0])
    else:
        return []
    bins = fibonacci_sphere(2000)
    _, idx = cKDTree(bins).query(dirs)
    share = np.bincount(idx, weights=weight, minlength=bins.shape[0]) / max(float(weight.sum()), 1e-300)
    out: list[tuple[NDArray[np.float64], float]] = []
    taken = np.zeros(bins.shape[0], dtype=bool)
    for b in np.argsort(-share):
        if share[b] < thresholds.min_cluster_share or len(out) >= thresholds.normal_clusters:
            break
        if taken[b]:
            continue
        # The cluster: every bin within 10° of the peak; its mean normal.
        near = bins @ bins[b] > np.cos(np.radians(10.0))
        members = near[idx]
        mean = (dirs[members] * weight[members, None]).sum(axis=0)
        taken |= near
        out.append((mean / np.linalg.norm(mean), float(share[near].sum())))
    return out


def twofold_candidates(geometry: Geometry, frame: Frame, normals: NDArray[np.float64] | None = None
                       ) -> list[NDArray[np.float64]]:
    """Directions a 2-fold axis may start from (model frame): see the module text."""
    dirs = [frame.rotation[:, i] for i in range(3)]
    dirs += near_degenerate_planes(frame)
    clusters = normal_clusters(geometry, normals)
    dirs += [d for d, _ in clusters]
    for i in range(len(clusters)):
        for j in range(i + 1, len(clusters)):
            (a, wa), (b, wb) = clusters[i], clusters[j]
            if min(wa, wb) >= thresholds.swap_ratio * max(wa, wb):
                dirs += [a + b, a - b]
    return unique_directions(dirs)


#: Each selector's critical directions: the appearance convention's two decisions (shape first,
#: then colour) and a close call's reruns ask for them again (0.1-0.15 s for a 20k-point cloud).
_CRITICAL: weakref.WeakKeyDictionary[FrameSelector, NDArray[np.float64]] = weakref.WeakKeyDictionary()


def critical_directions(selector: FrameSelector) -> NDArray[np.float64]:
    """:func:`find_critical_directions` of ``selector``, found once (read-only)."""
    if selector not in _CRITICAL:
        found = find_critical_directions(selector)
        found.flags.writeable = False
        _CRITICAL[selector] = found
    return _CRITICAL[selector]


def find_critical_directions(selector: FrameSelector, starts: int = 240) -> NDArray[np.float64]:
    """Critical points of the spherical mass profile, by damped Newton on the sphere.

    Every rotation axis of a finite group of symmetries is a critical point of
    any invariant function on the sphere: the gradient there would have to be
    invariant under the rotation, hence zero. The step solves the tangent
    Hessian in the least-squares sense (a singular Hessian — a flat profile,
    as on a cylinder whose inertia happens to be isotropic — gives a bounded
    step, not an error), is capped at 0.2 rad, and directions are returned
    sorted by how far their profile value is from the mean (most distinct first).
    """
    kappa = thresholds.sphere_kappa
    n = fibonacci_sphere(starts)
    stride = max(1, selector.dirs.shape[0] // 2500)
    x, w = selector.dirs[::stride], selector.omega[::stride]
    # [x xᵀ, x] per direction: the Hessian and the gradient are then one matrix
    # product (a three-operand einsum loops in C without BLAS, ~100× slower here).
    moments = np.concatenate([(x[:, :, None] * x[:, None, :]).reshape(-1, 9), x], axis=1)
    active = np.arange(len(n))  # starts still moving: a converged one costs nothing more
    for _ in range(25):
        m = n[active]
        e = np.exp(kappa * (m @ x.T - 1.0)) * w  # (s, m)
        both = e @ moments
        h = (kappa * kappa * both[:, :9]).reshape(-1, 3, 3)
        g = kappa * both[:, 9:]  # Euclidean gradient (s, 3)
        gn = np.einsum("si,si->s", g, m)
        nn = m[:, :, None] * m[:, None, :]
        proj = np.eye(3) - nn
        hess = proj @ h @ proj - gn[:, None, None] * proj + nn
        grad_t = g - gn[:, None] * m
        pinv = np.linalg.pinv(hess, rcond=1e-10)
        step = -np.einsum("sij,sj->si", pinv, grad_t)
        step -= np.einsum("si,si->s", step, m)[:, None] * m
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step = step * np.minimum(1.0, 0.2 / np.maximum(norm, 1e-300))
        m = m + step
        n[active] = m / np.linalg.norm(m, axis=1, keepdims=True)
        active = active[norm[:, 0] > 1e-12]  # a step this small moves no decision
        if not active.size:
            break
    values = selector.sphere_profile(n)
    order = np.argsort(-np.abs(values - values.mean()), kind="stable")
    unique: list[NDArray[np.float64]] = []
    for d in n[order]:
        if all(abs(float(d @ u)) < np.cos(np.radians(thresholds.same_direction_deg)) for u in unique):
            unique.append(d)
    return np.array(unique)
