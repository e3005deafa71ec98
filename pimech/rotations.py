"""Small rotation helpers (batched where it matters)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[a]×``: the matrix with ``[a]× v = a × v``."""
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def axis_angle(axis: NDArray[np.float64], angle: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices about a unit ``axis`` by ``angle`` (radians), Rodrigues.

    ``angle`` may be an array of shape ``(k,)``; the result is then ``(k, 3, 3)``.
    """
    a = np.asarray(angle, dtype=np.float64)
    k = skew(axis)
    s, c = np.sin(a)[..., None, None], np.cos(a)[..., None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def rotation_angle(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation angle in [0, π] of ``(..., 3, 3)`` rotations."""
    tr = np.trace(r, axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1) / 2, -1.0, 1.0))


def nearest_rotation(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """The proper rotation nearest to ``(..., 3, 3)`` matrices (polar factor)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= d[..., None]
    return u @ vt


def rotation_axis(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit axis of a rotation ``(3, 3)`` (for angle π, from the symmetric part)."""
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    n = np.linalg.norm(w)
    if n > 1e-6:
        return w / n
    vals, vecs = np.linalg.eigh(0.5 * (r + r.T))
    return vecs[:, int(np.argmax(vals))]
