"""An axis of rotation as a line: a unit direction through a point (one place for it, light
enough for the parsers of given symmetries)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..rotations import axis_angle


@dataclass(frozen=True)
class Line:
    """An axis: unit direction ``u`` through point ``p`` (local coordinates).

    A ``pinned`` line keeps its direction when it is refined (only its
    position moves): a direction the colour fixes exactly, which the shape
    alone does not (:meth:`pimech.frame.FrameSelector.colour_axes`).
    """

    u: NDArray[np.float64]
    p: NDArray[np.float64]
    pinned: bool = False

    def rotations(self, angles: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(k, 3, 3)`` rotations by ``angles`` and their ``(k, 3)`` centres."""
        rot = axis_angle(self.u, np.asarray(angles, dtype=np.float64).reshape(-1))
        return rot, np.broadcast_to(self.p, (rot.shape[0], 3)).copy()

    def nearest_point(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The point of the line nearest to ``x``."""
        return self.p + float((x - self.p) @ self.u) * self.u

    def same_as(self, other: Line, angle: float, distance: float) -> bool:
        """Parallel within ``angle`` (radians, either sense) and within ``distance`` of each other."""
        if abs(float(self.u @ other.u)) < np.cos(angle):
            return False
        gap = other.p - self.p
        return bool(np.linalg.norm(gap - (gap @ self.u) * self.u) <= distance)
