"""What every pose format reads into and writes from.

A :class:`PoseTable` is a parsed input: its rows, the object each row names,
and everything else it holds (other keys, other columns, other objects'
records), which its format writes back as it was read. An :class:`Update`
is what a conversion changed: the rows converted, their new poses and, for
canonical labels, the symmetry applied to each.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..labels import Converted

ROTATION_KEY = "cam_R_m2c"
TRANSLATION_KEY = "cam_t_m2c"
OBJECT_KEY = "obj_id"
SYM_INDEX = "sym_index"
SYM_ANGLE = "sym_angle_deg"


@dataclass(frozen=True)
class ErrorColumns:
    """A pose-errors table's own columns (:mod:`.scored`), beside the ground truth's pose
    columns: the estimate's (BOP results' names), the camera's (``scene_camera.json``'s), and
    the errors added, in mm and px."""

    rotation: str = "R"
    translation: str = "t"
    camera: str = "cam_K"
    mssd: str = "mssd"
    mspd: str = "mspd"


ERROR_COLUMNS = ErrorColumns()


#: A written pose table: ``bytes``, or a ``bytearray`` where the writer filled one buffer in place
#: (both read as bytes; turning one into the other would copy the whole answer).
Encoded = bytes | bytearray

@dataclass(frozen=True)
class Limits:
    """Bounds checked while a table is read, before its rows are materialised.

    ``poses``: the most rows; ``decoded_bytes``: the most bytes a compressed
    table may decode to. ``None`` is no bound.
    """

    poses: int | None = None
    decoded_bytes: int | None = None


@dataclass(frozen=True)
class ObjectIds:
    """Per row: ``ids`` ``(N,)`` the object id, ``named`` whether the row names one, and
    ``odd`` whether what it names is no whole number (``ids`` is 0 there)."""

    ids: NDArray[np.int64]
    named: NDArray[np.bool_]
    odd: NDArray[np.bool_]

    @classmethod
    def none(cls, n: int) -> ObjectIds:
        """``n`` rows that name no object."""
        return cls(np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))


@dataclass
class Update:
    """The rows a conversion changed, over all ``N`` rows of a table.

    ``rotation`` ``(N, 3, 3)`` and ``translation`` ``(N, 3)`` hold the new
    poses where ``rows`` is true; ``sym_index`` (``-1`` elsewhere) and
    ``sym_angle_deg`` (NaN elsewhere) are set for canonical labels only.
    """

    rows: NDArray[np.bool_]
    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    sym_index: NDArray[np.int64] | None = None
    sym_angle_deg: NDArray[np.float64] | None = None

    @classmethod
    def nothing(cls, n: int, symmetry: bool) -> Update:
        """No row changed yet; ``symmetry``: the conversion records the applied symmetry."""
        return cls(np.zeros(n, dtype=bool), np.zeros((n, 3, 3)), np.zeros((n, 3)),
                   np.full(n, -1, dtype=np.int64) if symmetry else None,
                   np.full(n, np.nan) if symmetry else None)

    def poses_only(self) -> Update:
        """The same poses without the applied symmetry (for files that keep it apart)."""
        return replace(self, sym_index=None, sym_angle_deg=None)

    def record(self, rows: NDArray[np.bool_], converted: Converted) -> None:
        """Store ``converted`` (one pose per true entry of ``rows``, in order)."""
        if rows.all() and not self.rows.any():  # every row at once: kept as it is, not copied
            self.rows = rows.copy()
            self.rotation = converted.rotation.reshape(-1, 3, 3)
            self.translation = converted.translation.reshape(-1, 3)
            if self.sym_index is not None and self.sym_angle_deg is not None:
                if converted.sym_index is None or converted.sym_angle_deg is None:
                    raise ValueError("a conversion without symmetry recorded into an update with symmetry")
                self.sym_index = converted.sym_index.reshape(-1)
                self.sym_angle_deg = converted.sym_angle_deg.reshape(-1)
            return
        self.rows |= rows
        self.rotation[rows] = converted.rotation.reshape(-1, 3, 3)
        self.translation[rows] = converted.translation.reshape(-1, 3)
        if self.sym_index is not None and self.sym_angle_deg is not None:
            if converted.sym_index is None or converted.sym_angle_deg is None:
                raise ValueError("a conversion without symmetry recorded into an update with symmetry")
            self.sym_index[rows] = converted.sym_index.reshape(-1)
            self.sym_angle_deg[rows] = converted.sym_angle_deg.reshape(-1)


class PoseTable(ABC):
    """A parsed pose input of ``size`` rows (see the formats in :mod:`pimech.poseio`)."""

    #: Where the table came from, as error messages name it ("" for a request body).
    where: str
    size: int
    #: ``R_ref`` the input itself carries (a JSON body's ``reference``), or ``None``.
    reference: object | None = None

    @abstractmethod
    def object_ids(self) -> ObjectIds:
        """Which object each row names (rows naming none belong to the model they are
        converted with)."""

    @abstractmethod
    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(M, 3, 3)`` rotations and ``(M, 3)`` translations of the rows selected by ``rows``;
        a :class:`~pimech.errors.PoseError`'s ``index`` is the table row."""

    def locate(self, row: int) -> str:
        """How error messages name row ``row``."""
        return f"{self.where}: poses[{row}]" if self.where else f"poses[{row}]"


def symmetry_entries(update: Update, size: int) -> list[Any]:
    """Per row of a ``size``-row table, in order: the applied symmetry
    (``{"sym_index": k, "sym_angle_deg": a}``), or ``None`` where the row was not converted
    (every row, for a conversion without symmetry)."""
    entries: list[Any] = [None] * size
    if update.sym_index is not None and update.sym_angle_deg is not None:
        index, angle = update.sym_index.tolist(), update.sym_angle_deg.tolist()
        for i in np.flatnonzero(update.rows).tolist():
            entries[i] = {SYM_INDEX: index[i], SYM_ANGLE: angle[i]}
    return entries
