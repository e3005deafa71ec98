"""The pose-label pipeline: one conversion that the library, the CLI, the HTTP
service and the dataset converter all call.

Operations (:data:`OPERATIONS`):

``to-principal``
    model-frame poses into the PA frame, ``R V``, ``t + R c``;
``to-original``
    PA-frame poses back, ``R_pa Vᵀ``, ``t_pa − R c``;
``canonicalize``
    model-frame labels to canonical labels, ``canon(R V)``, in the PA frame,
    or (``frame="model"``) expressed back in the model frame, with the
    symmetry applied to each (``sym_index`` into ``symmetry.discrete`` and
    ``sym_angle_deg`` about the continuous axis).

Everything is batched over leading dimensions; nothing loops per pose.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import poses
from .canonical import canonicalize
from .errors import OptionError, PoseError
from .operations import FRAMES, OPERATIONS
from .poses import as_rotations

#: Why an object analysed without symmetry detection has no canonical labels.
NO_SYMMETRY = "this report was made without symmetry detection"


@dataclass(frozen=True)
class PoseFrame:
    """What pose labels of one object are converted with: its PA frame ``x_model = c + V x_pa``
    and, where it was analysed for symmetry, its group in the PA frame.

    A :class:`~pimech.report.Report` hands its own down (``report.pose_frame``); the
    pipeline needs nothing else of it.
    """

    rotation: NDArray[np.float64]
    origin: NDArray[np.float64]
    discrete: list[NDArray[np.float64]] | None = None
    continuous_axes: list[NDArray[np.float64]] | None = None

    def symmetry(self) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
        if self.discrete is None or self.continuous_axes is None:
            raise OptionError("symmetry", NO_SYMMETRY)
        return self.discrete, self.continuous_axes


class HasPoseFrame(Protocol):
    """Anything that hands down a :class:`PoseFrame` (a report)."""

    @property
    def pose_frame(self) -> PoseFrame: ...


@dataclass(frozen=True)
class Converted:
    """Converted poses ``(..., 3, 3)``, ``(..., 3)`` and, for ``canonicalize``,
    the applied symmetry per pose."""

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    sym_index: NDArray[np.int64] | None = None
    sym_angle_deg: NDArray[np.float64] | None = None

    def symmetry_records(self) -> list[dict[str, Any]]:
        """``[{"sym_index": k, "sym_angle_deg": θ}, ...]`` (empty without symmetry)."""
        if self.sym_index is None or self.sym_angle_deg is None:
            return []
        return [{"sym_index": int(k), "sym_angle_deg": float(a)}
                for k, a in zip(self.sym_index.reshape(-1), self.sym_angle_deg.reshape(-1), strict=True)]

    def table(self) -> NDArray[np.float64]:
        """``(N, 12)`` rows ``[R row-major, t]``, ``(N, 14)`` with index and angle appended."""
        cols = [self.rotation.reshape(-1, 9), self.translation.reshape(-1, 3)]
        if self.sym_index is not None and self.sym_angle_deg is not None:
            cols += [self.sym_index.reshape(-1, 1).astype(np.float64), self.sym_angle_deg.reshape(-1, 1)]
        return np.concatenate(cols, axis=1)


_NUMBER = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
#: ``R_ref`` as text: 9 decimal numbers, row-major, separated by a comma or blanks (the HTTP query
#: parameter's pattern too).
REFERENCE_PATTERN = rf"^\s*{_NUMBER}(?:\s*,\s*{_NUMBER}|\s+{_NUMBER}){{8}}\s*$"


def parse_reference(text: str) -> NDArray[np.float64]:
    """``R_ref`` ``(3, 3)`` from text: 9 numbers, row-major, separated by commas or spaces."""
    parts = text.replace(",", " ").split()
    if len(parts) != 9:
        raise OptionError("reference", f"must be 9 numbers (a rotation, row-major), got {len(parts)}")
    if not re.fullmatch(REFERENCE_PATTERN, text):
        raise OptionError("reference", f"must be 9 decimal numbers, got {text[:60]!r}")
    return np.asarray([float(x) for x in parts]).reshape(3, 3)


def check_operation(operation: str, frame: str = "principal", reference: object | None = None) -> None:
    """An operation, its frame and its reference that go together (both are canonicalize's only)."""
    if operation not in OPERATIONS:
        raise OptionError("operation", f"must be one of {', '.join(OPERATIONS)}, got {operation!r}")
    if frame not in FRAMES:
        raise OptionError("frame", f"must be one of {', '.join(FRAMES)}, got {frame!r}")
    if reference is not None and operation != "canonicalize":
        raise OptionError("reference", f"applies to canonicalize only, not to {operation}")


def convert(report: HasPoseFrame | PoseFrame, operation: str, rotation: ArrayLike, translation: ArrayLike, *,
            frame: str = "principal", reference: ArrayLike | None = None) -> Converted:
    """Apply ``operation`` to a batch of poses of the object of ``report``.

    Parameters
    ----------
    report : Report or PoseFrame
        The object's report (it hands down its :class:`PoseFrame`), or that frame.
    operation : {"to-principal", "to-original", "canonicalize"}
    rotation : (..., 3, 3) or (..., 9) float
    translation : (..., 3) float
    frame : {"principal", "model"}
        Frame of the canonical labels (``canonicalize`` only).
    reference : (3, 3) or (9,) float, optional
        ``R_ref`` of the canonical label (default identity).

    Raises
    ------
    PoseError
        Naming the index of the first pose that is not a proper rigid motion.
    OptionError
        For an unknown operation or frame, or a report without symmetry.
    """
    check_operation(operation, frame, reference)
    return _finite(_convert(report, operation, rotation, translation, frame, reference))


def _finite(out: Converted) -> Converted:
    """The converted poses, refused when one overflowed (a translation near the float range).

    Only translations can: a rotation is a product of validated rotations, so its
    entries stay within [-1, 1].
    """
    bad = ~np.isfinite(out.translation.reshape(-1, 3)).all(1)
    if bad.any():
        k = int(np.argmax(bad))
        raise PoseError(f"poses[{k}]", "the converted pose is not finite (a translation near the float range?)",
                        index=k)
    return out


def _convert(report: HasPoseFrame | PoseFrame, operation: str, rotation: ArrayLike, translation: ArrayLike,
             frame: str, reference: ArrayLike | None) -> Converted:
    pose_frame = report if isinstance(report, PoseFrame) else report.pose_frame
    v, c = pose_frame.rotation, pose_frame.origin
    if operation == "to-principal":
        return Converted(*poses.to_principal(rotation, translation, v, c))
    if operation == "to-original":
        return Converted(*poses.to_original(rotation, translation, v, c))
    discrete, axes = pose_frame.symmetry()
    ref = None
    if reference is not None:
        ref = as_rotations(reference, "reference")
        if ref.size != 9:
            raise OptionError("reference", f"must be one rotation (9 numbers), got shape {ref.shape}")
        ref = ref.reshape(3, 3)
    r_pa, t_pa = poses.to_principal(rotation, translation, v, c)  # validates the poses
    result = canonicalize(r_pa, discrete, axes, ref, validate=False)
    r, t = result.rotation, t_pa
    if frame == "model":  # canonical rotations are proper by construction: not validated again
        r, t = poses.to_original(r, t, v, c, validate=False)
    return Converted(r, t, result.index, np.degrees(result.angle))
