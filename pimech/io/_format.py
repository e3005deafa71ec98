"""What a loader table entry is: one file format (:mod:`pimech.formats`) and its reader."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..appearance import Appearance
from ..formats import ModelFormat
from .assets import Assets


class RawModel(NamedTuple):
    """What a reader returns, not yet validated (see :func:`pimech.geometry.make_geometry`).

    ``vertices`` ``(n, 3)``, ``faces`` ``(m, 3)`` (``None`` for a point cloud), the
    ``appearance`` of those faces where the file carries colour, and
    ``appearance_problem``: why colour the file refers to could not be read.
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64] | None
    appearance: Appearance | None = None
    appearance_problem: str | None = None


@dataclass(frozen=True)
class FileFormat(ModelFormat):
    """One readable format (:class:`pimech.formats.ModelFormat`) and its reader.

    Attributes
    ----------
    read : callable
        ``read(data: bytes, where: str, assets: Assets) -> RawModel``; raises
        :class:`~pimech.errors.GeometryError` for a file it cannot use.
        ``assets`` hands it the files the model refers to (:mod:`.assets`).
    admit : callable
        ``admit(data: bytes, where: str)``, run before ``read``: refuses a header that
        declares more than the file holds (:mod:`.admission`).
    """

    read: Callable[[bytes, str, Assets], RawModel]
    admit: Callable[[bytes, str], None]
