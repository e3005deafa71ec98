"""What a loader table entry is: one file format, its media types and its reader."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: What a reader returns: vertices ``(n, 3)`` and triangles ``(m, 3)`` (``None``
#: for a point cloud), not yet validated (see :func:`pimech.geometry.make_geometry`).
RawModel = tuple[NDArray[np.float64], NDArray[np.int64] | None]


@dataclass(frozen=True)
class FileFormat:
    """One readable format.

    Attributes
    ----------
    name : str
        Lower-case suffix, e.g. ``"ply"``.
    description : str
    holds : str
        ``"mesh"``, ``"point cloud"`` or ``"mesh or point cloud"``.
    media_types : tuple of str
        Media types an HTTP upload may declare for it.
    read : callable
        ``read(data: bytes, where: str) -> RawModel``; raises
        :class:`~pimech.errors.GeometryError` for a file it cannot use.
    """

    name: str
    description: str
    holds: str
    media_types: tuple[str, ...]
    read: Callable[[bytes, str], RawModel]
