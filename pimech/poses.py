"""Pose conversion between the model frame and the PA frame (``docs/conventions.md``).

Poses are camera-from-model, ``x_cam = R x_model + t``. With the PA frame
``x_model = c + V x_pa`` (``c`` the PA origin)::

    R_pa = R V          t_pa = t + R c
    R    = R_pa Vᵀ      t    = t_pa − R c

All functions take leading batch dimensions, ``(..., 3, 3)`` and ``(..., 3)``,
and never loop in Python per pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._accel import kernels
from .errors import PoseError
from .thresholds import thresholds


def _real(values: ArrayLike, where: str, what: str) -> NDArray[np.float64]:
    """float64, refusing strings, booleans and anything else numpy would coerce."""
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError):
        raise PoseError(where, f"{what} are not numeric arrays") from None
    if raw.dtype.kind not in "iuf":
        kind = {"b": "booleans", "U": "strings", "S": "strings"}.get(raw.dtype.kind, "a mix of values")
        raise PoseError(where, f"{what} must be real numbers, not {kind}")
    return raw.astype(np.float64, copy=False)


def as_rotations(rotations: ArrayLike, where: str = "poses") -> NDArray[np.float64]:
    """Validate ``(..., 3, 3)`` proper rotations; raise naming the first bad index.

    Accepts ``(..., 9)`` row-major too (BOP's ``cam_R_m2c``).
    """
    r = _real(rotations, where, "rotations")
    if r.ndim >= 1 and r.shape[-1] == 9:
        r = r.reshape(*r.shape[:-1], 3, 3)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise PoseError(where, f"rotations have shape {r.shape}, expected (..., 3, 3) or (..., 9)")
    flat = r.reshape(-1, 3, 3)
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(flat).all(axis=(1, 2)))
    err = np.abs(flat @ np.swapaxes(flat, 1, 2) - np.eye(3)).max(axis=(1, 2))
    # The determinant as a triple product of the rows (LAPACK per 3×3 is ten times slower).
    safe = np.where(finite[:, None, None], flat, 0.0)
    det = np.einsum("ni,ni->n", safe[:, 0], np.cross(safe[:, 1], safe[:, 2]))
    bad = np.flatnonzero(~finite | ~(err <= thresholds.orthonormal) | ~(det > 0))
    if bad.size:
        i = int(bad[0])
        if not finite[i]:
            what = "rotation has a non-finite entry"
        elif not err[i] <= thresholds.orthonormal:
            what = f"rotation is not orthonormal (|R Rᵀ − I| = {err[i]:.2e} > {thresholds.orthonormal:g})"
        else:
            what = f"rotation has determinant {det[i]:.6g}, a proper rotation has +1"
        raise PoseError(f"{where}[{i}]", what, index=i)
    return r


def as_translations(translations: ArrayLike, batch_shape: tuple[int, ...],
                    where: str = "poses") -> NDArray[np.float64]:
    """Validate ``(..., 3)`` finite translations matching ``batch_shape``."""
    t = _real(translations, where, "translations")
    if t.shape[-2:] == (3, 1):
        t = t[..., 0]
    if t.shape != (*batch_shape, 3):
        raise PoseError(where, f"translations have shape {t.shape}, expected {(*batch_shape, 3)}")
    flat = t.reshape(-1, 3)
    bad = np.flatnonzero(~np.isfinite(flat).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise PoseError(f"{where}[{i}]", "translation has a non-finite entry", index=i)
    return t


def _compiled(rotation: ArrayLike, translation: ArrayLike, frame_rotation: NDArray[np.float64],
              centre: NDArray[np.float64], inverse: bool
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Validation and frame change in one compiled pass, for large float64 batches (else ``None``).

    Where the kernel refuses a pose it returns ``None`` too: numpy's path then
    names the first bad pose with the standard message, so both paths say the
    same thing. An overflowed translation is returned, as numpy's path returns it.
    """
    if not (isinstance(rotation, np.ndarray) and isinstance(translation, np.ndarray)
            and rotation.dtype == np.float64 and translation.dtype == np.float64):
        return None
    r = rotation.reshape(*rotation.shape[:-1], 3, 3) if rotation.ndim and rotation.shape[-1] == 9 else rotation
    t = translation[..., 0] if translation.shape[-2:] == (3, 1) else translation
    if r.ndim < 3 or r.shape[-2:] != (3, 3) or t.shape != (*r.shape[:-2], 3):
        return None
    compiled = kernels(r.size // 9)
    if compiled is None:
        return None
    flat_r, flat_t = np.ascontiguousarray(r.reshape(-1, 3, 3)), np.ascontiguousarray(t.reshape(-1, 3))
    out_r, out_t = np.empty_like(flat_r), np.empty_like(flat_t)
    bad = np.zeros(len(flat_r), dtype=np.uint8)
    compiled.change_frame(flat_r, flat_t, np.ascontiguousarray(frame_rotation, dtype=np.float64),
                          np.ascontiguousarray(centre, dtype=np.float64), inverse, out_r, out_t, bad,
                          thresholds.orthonormal)
    if bad.any():
        return None
    return out_r.reshape(r.shape), out_t.reshape(t.shape)


def to_principal(rotation: ArrayLike, translation: ArrayLike, frame_rotation: NDArray[np.float64],
                 centroid: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Model-frame poses to PA-frame poses: ``R_pa = R V``, ``t_pa = t + R c``.

    Parameters
    ----------
    rotation : (..., 3, 3) or (..., 9) float
    translation : (..., 3) float
    frame_rotation : (3, 3) float
        ``V``.
    centroid : (3,) float
        ``c``.

    Returns
    -------
    R_pa : (..., 3, 3) float
    t_pa : (..., 3) float
    """
    fast = _compiled(rotation, translation, frame_rotation, centroid, inverse=False)
    if fast is not None:
        return fast
    r = as_rotations(rotation)
    t = as_translations(translation, r.shape[:-2])
    with np.errstate(over="ignore"):  # an overflow is refused by the caller, naming the pose
        return r @ frame_rotation, t + r @ centroid


def to_original(rotation_pa: ArrayLike, translation_pa: ArrayLike,
                frame_rotation: NDArray[np.float64],
                centroid: NDArray[np.float64], validate: bool = True
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """PA-frame poses to model-frame poses: ``R = R_pa Vᵀ``, ``t = t_pa − R c``
    (``validate=False`` only for poses this library just produced)."""
    fast = _compiled(rotation_pa, translation_pa, frame_rotation, centroid, inverse=True)
    if fast is not None:
        return fast
    if validate:
        r_pa = as_rotations(rotation_pa)
        t_pa = as_translations(translation_pa, r_pa.shape[:-2])
    else:
        r_pa, t_pa = np.asarray(rotation_pa, np.float64), np.asarray(translation_pa, np.float64)
    r = r_pa @ frame_rotation.T
    with np.errstate(over="ignore"):  # an overflow is refused by the caller, naming the pose
        return r, t_pa - r @ centroid
