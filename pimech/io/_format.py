"""What a loader table entry is: one file format (:mod:`pimech.formats`) and its reader."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..formats import ModelFormat

#: What a reader returns: vertices ``(n, 3)`` and triangles ``(m, 3)`` (``None``
#: for a point cloud), not yet validated (see :func:`pimech.geometry.make_geometry`).
RawModel = tuple[NDArray[np.float64], NDArray[np.int64] | None]


@dataclass(frozen=True)
class FileFormat(ModelFormat):
    """One readable format (:class:`pimech.formats.ModelFormat`) and its reader.

    Attributes
    ----------
    read : callable
        ``read(data: bytes, where: str) -> RawModel``; raises
        :class:`~pimech.errors.GeometryError` for a file it cannot use.
    """

    read: Callable[[bytes, str], RawModel]
