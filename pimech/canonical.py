"""Canonical labels: one rotation per appearance of a symmetric object.

``canon(R_pa) = R_pa S*`` with ``S* = argmax_{S∈G} tr(R_refᵀ R_pa S)`` — the
equivalent pose closest to ``R_ref`` (default identity). For every ``S ∈ G``:
``canon(R S) = canon(R)``, ``canon(R) ∈ R·G`` and ``canon(canon(R)) = canon(R)``.

Finite groups score every element at once (one ``(N, 9) @ (9, K)`` product);
a continuous axis is maximised in closed form: with ``M = R_refᵀ R_pa D`` and
``S = D R(a, θ)``, ``tr(M R(a, θ)) = A cos θ + B sin θ + aᵀMa`` with
``A = tr M − aᵀMa`` and ``B = tr(M [a]×)``, so ``θ* = atan2(B, A)``.

Ties (a measure-zero set, e.g. a continuous axis pointing exactly along the
reference's) go to the lowest element index and to ``θ = 0``; near them the
canonical label jumps, which is inherent to any choice of one representative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._accel import kernels
from .poses import as_rotations
from .rotations import axis_angle, skew
from .thresholds import thresholds

#: Scores within this of the maximum count as tied (lowest index wins).
TIE = thresholds.tie


@dataclass(frozen=True)
class Canonical:
    """Canonical rotations and the symmetry applied to reach each.

    Attributes
    ----------
    rotation : (..., 3, 3) float
        ``canon(R_pa) = R_pa S``.
    index : (...,) int
        Index into ``discrete`` of the discrete part of ``S``.
    angle : (...,) float
        Radians about the continuous axis (0 for finite groups);
        ``S = discrete[index] @ R(axis, angle)``.
    """

    rotation: NDArray[np.float64]
    index: NDArray[np.int64]
    angle: NDArray[np.float64]


def best_element(m: NDArray[np.float64], elements: NDArray[np.float64],
                 axis: NDArray[np.float64] | None = None
                 ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """``max over S = D R(axis, θ)`` of ``tr(M S)``, per (n, 3, 3) ``M``.

    Returns the maximum score, the index of ``D`` in ``elements`` (lowest
    within ``TIE``) and ``θ`` (0 without an axis).
    """
    n = m.shape[0]
    if axis is None:
        # tr(M S) = Σ_ij M_ij S_ji: one product for all poses and elements.
        scores = m.reshape(n, 9) @ np.swapaxes(elements, 1, 2).reshape(-1, 9).T
        best = _first_max(scores)
        return scores[np.arange(n), best], best, np.zeros(n)
    aa, k = np.outer(axis, axis), skew(axis)
    score_list: list[NDArray[np.float64]] = []
    theta_list: list[NDArray[np.float64]] = []
    for d in elements:
        md = m @ d
        ama = np.einsum("nij,ij->n", md, aa)
        big_a = np.trace(md, axis1=1, axis2=2) - ama
        big_b = np.einsum("nij,ji->n", md, k)
        theta = np.where(np.hypot(big_a, big_b) > TIE, np.arctan2(big_b, big_a), 0.0)
        score_list.append(np.hypot(big_a, big_b) + ama)
        theta_list.append(theta)
    scores = np.stack(score_list, axis=1)
    best = _first_max(scores)
    rows = np.arange(n)
    return scores[rows, best], best, np.stack(theta_list, axis=1)[rows, best]


def canonicalize(rotation_pa: ArrayLike, discrete: list[NDArray[np.float64]],
                 continuous_axes: list[NDArray[np.float64]],
                 reference: ArrayLike | None = None, validate: bool = True) -> Canonical:
    """Canonical PA-frame rotations for the group ``discrete`` ⋉ ``continuous_axes``.

    Parameters
    ----------
    rotation_pa : (..., 3, 3) float
    discrete : list of (3, 3)
        The finite part, identity first.
    continuous_axes : list of (3,)
        None, one (``C_inf``/``D_inf``) or several (``SO3``).
    reference : (3, 3), optional
        ``R_ref``; default identity.
    validate : bool
        Check that the input are proper rotations (skip only for rotations
        that were just validated, e.g. the output of ``to_principal``).
    """
    fast = _compiled(rotation_pa, discrete, continuous_axes, reference)
    if fast is not None:
        return fast
    r = as_rotations(rotation_pa) if validate else np.asarray(rotation_pa, dtype=np.float64)
    shape = r.shape[:-2]
    flat = r.reshape(-1, 3, 3)
    ref = np.eye(3) if reference is None else as_rotations(reference, "reference").reshape(3, 3)
    if len(continuous_axes) >= 2:  # SO3: every rotation is equivalent to R_ref
        rot = np.broadcast_to(ref, flat.shape).copy()
        return Canonical(rot.reshape(r.shape), np.zeros(shape, np.int64), np.zeros(shape))
    m = np.swapaxes(ref, -1, -2)[None] @ flat  # R_refᵀ R_pa
    elems = np.asarray(discrete, dtype=np.float64).reshape(-1, 3, 3)
    if not continuous_axes:
        _, best, _ = best_element(m, elems)
        out = flat @ elems[best]
        return Canonical(out.reshape(r.shape), best.reshape(shape), np.zeros(shape))
    a = np.asarray(continuous_axes[0], dtype=np.float64)
    _, best, theta = best_element(m, elems, a)
    out = flat @ elems[best] @ axis_angle(a, theta)
    return Canonical(out.reshape(r.shape), best.reshape(shape), theta.reshape(shape))


def _compiled(rotation_pa: ArrayLike, discrete: list[NDArray[np.float64]],
              continuous_axes: list[NDArray[np.float64]], reference: ArrayLike | None) -> Canonical | None:
    """The fused numba kernels, for large batches (validation included)."""
    r = rotation_pa if isinstance(rotation_pa, np.ndarray) else None
    if r is None or r.dtype != np.float64 or r.ndim < 3 or r.shape[-2:] != (3, 3):
        return None
    _kernels = kernels(r.size // 9)
    if _kernels is None:
        return None
    flat = np.ascontiguousarray(r.reshape(-1, 3, 3))
    n = flat.shape[0]
    use_ref = reference is not None
    ref_t = np.eye(3)
    if reference is not None:
        ref_t = np.ascontiguousarray(as_rotations(reference, "reference").reshape(3, 3).T)
    elems = np.ascontiguousarray(np.asarray(discrete, dtype=np.float64).reshape(-1, 3, 3))
    out = np.empty_like(flat)
    index = np.zeros(n, dtype=np.int64)
    angle = np.zeros(n)
    bad = np.zeros(n, dtype=np.uint8)
    if len(continuous_axes) >= 2:  # SO3: validate, then every label is R_ref
        _kernels.canonical_finite(flat, ref_t, use_ref, np.eye(3)[None], out, index, bad,
                                  thresholds.orthonormal, TIE)
        out[:] = ref_t.T
    elif continuous_axes:
        axis = np.ascontiguousarray(np.asarray(continuous_axes[0], dtype=np.float64))
        _kernels.canonical_axis(flat, ref_t, use_ref, elems, axis, out, index, angle, bad,
                                thresholds.orthonormal, TIE)
    else:
        _kernels.canonical_finite(flat, ref_t, use_ref, elems, out, index, bad, thresholds.orthonormal, TIE)
    if bad.any():
        as_rotations(flat)  # raises the standard message for the first bad pose
    shape = r.shape[:-2]
    return Canonical(out.reshape(r.shape), index.reshape(shape), angle.reshape(shape))


def _first_max(scores: NDArray[np.float64]) -> NDArray[np.int64]:
    top = scores.max(axis=1, keepdims=True)
    return np.argmax(scores >= top - TIE, axis=1).astype(np.int64)
