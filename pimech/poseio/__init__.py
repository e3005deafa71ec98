"""Pose tables in every format pimech reads, and the one pipeline over them.

Each format is one entry of :data:`POSE_FORMATS` (as :data:`pimech.io.LOADERS`
is for models): its suffixes and media types, ``read(bytes, where, limits)``
and ``write(table, update)``. The CLI, the HTTP service, ``bop convert``
and the Python API all go read → :func:`convert_table` (which calls
:func:`pimech.labels.convert`) → write::

    table = read_path("scene_gt.json")
    data = write_as(table, convert_table(table, report, "canonicalize", obj_id=5))

Rows that name another object (an ``obj_id`` key or column) pass through
unchanged, as does everything else a table holds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._accel import LOADED_MIN_POSES, preload
from ..errors import OptionError, PoseError
from ..files import read_regular
from ..labels import HasPoseFrame, PoseFrame, check_operation, convert
from ..operations import OPERATIONS
from . import arrow, npy, records
from ._table import (
    ERROR_COLUMNS,
    ROTATION_KEY,
    SYM_ANGLE,
    SYM_INDEX,
    TRANSLATION_KEY,
    Encoded,
    Limits,
    PoseTable,
    Update,
)

__all__ = [
    "ERROR_COLUMNS",
    "MAX_FILE_BYTES",
    "POSE_FORMATS",
    "ROTATION_KEY",
    "SYM_ANGLE",
    "SYM_INDEX",
    "TRANSLATION_KEY",
    "UNLIMITED",
    "Limits",
    "PoseFormat",
    "PoseTable",
    "Update",
    "convert_rows",
    "convert_table",
    "format_of_media_type",
    "format_of_path",
    "load_kernels",
    "read_bytes",
    "read_path",
    "select",
    "write_as",
]

#: A pose file is read whole; this bounds one (BOP's largest scene_gt.json are tens of MB).
MAX_FILE_BYTES = 2 << 30


@dataclass(frozen=True)
class PoseFormat:
    """One pose-table format.

    ``family`` names what a table keeps when written: a table is written back
    in its own family only (records stay records, Arrow columns stay columns).
    ``served``: the service accepts it as a request body, because its size
    once decoded is known from its first bytes.
    """

    name: str
    family: str
    suffixes: tuple[str, ...]
    media_types: tuple[str, ...]
    read: Callable[[bytes, str, Limits], PoseTable]
    write: Callable[[PoseTable, Update, bool], Encoded]
    served: bool = True

    @property
    def media_type(self) -> str:
        return self.media_types[0]


POSE_FORMATS = {f.name: f for f in (
    PoseFormat("json", "records", (".json",), ("application/json",), records.read, records.write),
    PoseFormat("npy", "rows", (".npy",), ("application/x-npy",), npy.read, npy.write),
    PoseFormat("arrow-stream", "arrow", (".arrows",), ("application/vnd.apache.arrow.stream",),
               arrow.read_stream, arrow.write_stream),
    PoseFormat("arrow", "arrow", (".arrow", ".feather"), ("application/vnd.apache.arrow.file",),
               arrow.read_file, arrow.write_file, served=False),
    PoseFormat("parquet", "arrow", (".parquet",), ("application/vnd.apache.parquet",),
               arrow.read_parquet, arrow.write_parquet, served=False),
)}


def load_kernels() -> None:
    """Load the compiled conversions now (0.7–1.1 s; the first time after an install, their
    compilation: tens of seconds), for a process that lives long enough to convert many
    batches (a service, a notebook). From then on every batch of 64 poses or more converts
    compiled. Without it they load by themselves once this process has converted a million
    poses, where they have paid for their load."""
    preload()
    _warm_conversions()


def _warm_conversions() -> None:
    """Each compiled conversion called once (a frame change each way, canonical labels of a
    finite group and of one with an axis): the first request does not compile or load them."""
    half_turn = np.diag([-1.0, -1.0, 1.0])
    frames = (PoseFrame(np.eye(3), np.zeros(3), [np.eye(3), half_turn], []),
              PoseFrame(np.eye(3), np.zeros(3), [np.eye(3)], [np.array([0.0, 0.0, 1.0])]))
    rotations, translations = np.tile(np.eye(3), (LOADED_MIN_POSES, 1, 1)), np.zeros((LOADED_MIN_POSES, 3))
    for frame in frames:
        for operation in OPERATIONS:
            convert(frame, operation, rotations, translations)
        convert(frame, "canonicalize", rotations, translations, reference=half_turn)


def format_of_path(path: str | Path, field: str = "input") -> PoseFormat:
    suffix = Path(path).suffix.lower()
    for fmt in POSE_FORMATS.values():
        if suffix in fmt.suffixes:
            return fmt
    known = ", ".join(s for f in POSE_FORMATS.values() for s in f.suffixes)
    raise OptionError(field, f"{path} is not a pose table pimech reads (suffixes: {known})")


def format_of_media_type(media_type: str) -> PoseFormat | None:
    """The served format of ``media_type``, or ``None``."""
    return next((f for f in POSE_FORMATS.values() if f.served and media_type in f.media_types), None)


#: No bound but the file's: what a person's own files get.
UNLIMITED = Limits()


def read_bytes(data: bytes, fmt: PoseFormat, limits: Limits = UNLIMITED, where: str = "") -> PoseTable:
    """The pose table in ``data``; ``where`` names it in errors (``""``: a request body)."""
    return fmt.read(data, where, limits)


def read_path(path: str | Path, limits: Limits = UNLIMITED) -> PoseTable:
    """The pose table in the file ``path`` (its format from the suffix)."""
    fmt = format_of_path(path)
    data = read_regular(path, MAX_FILE_BYTES, str(path), error=PoseError)
    return fmt.read(data, str(path), limits)


def write_as(table: PoseTable, update: Update, fmt: PoseFormat, pretty: bool = False) -> Encoded:
    return fmt.write(table, update, pretty)


def select(table: PoseTable, obj_id: int | None) -> NDArray[np.bool_]:
    """The rows of object ``obj_id``: those naming it and those naming none.

    With ``obj_id`` ``None``, every row, provided the rows name one object at most.
    """
    rows = table.object_ids()
    if rows.odd.any():
        odd = int(np.argmax(rows.odd))
        raise PoseError(table.locate(odd), "obj_id must be a whole number", index=odd)
    ids, named = rows.ids, rows.named
    found = sorted(set(ids[named].tolist()))
    if obj_id is None:
        if len(found) > 1:
            raise PoseError(table.where or "poses", f"records name several objects {found}; name the object "
                                                    "(obj_id)")
        return np.ones(table.size, dtype=bool)
    if found and obj_id not in found:
        raise PoseError(table.where or "poses", f"no record has obj_id {obj_id} (found {found})")
    return ~named | (ids == obj_id)


def _located(table: PoseTable, exc: PoseError, rows: NDArray[np.bool_] | None) -> PoseError:
    """``exc`` naming the table's row (its index counted within ``rows`` when given)."""
    if exc.index is None:
        if table.where and not exc.where.startswith(table.where):
            return type(exc)(f"{table.where}: {exc.where}", exc.what)
        return exc
    row = int(np.flatnonzero(rows)[exc.index]) if rows is not None else exc.index
    return type(exc)(table.locate(row), exc.what, row)


def convert_rows(table: PoseTable, report: HasPoseFrame | PoseFrame, operation: str, rows: NDArray[np.bool_],
                 update: Update, *, frame: str = "principal", reference: ArrayLike | None = None) -> None:
    """Convert the poses of ``rows`` with ``report`` into ``update``."""
    if not rows.any():
        return
    try:
        rotation, translation = table.poses(rows)
    except PoseError as exc:
        raise _located(table, exc, None) from None
    try:
        out = convert(report, operation, rotation, translation, frame=frame, reference=reference)
    except PoseError as exc:
        raise _located(table, exc, rows) from None
    update.record(rows, out)


def convert_table(table: PoseTable, report: HasPoseFrame | PoseFrame, operation: str, *, obj_id: int | None = None,
                  frame: str = "principal", reference: ArrayLike | None = None,
                  rows: NDArray[np.bool_] | None = None) -> Update:
    """:func:`pimech.labels.convert` on the rows of ``obj_id`` (see :func:`select`), or
    on ``rows`` when a caller has selected them already.

    ``reference`` (``R_ref`` of canonical labels) may come from the caller or
    from the table itself (a JSON body's ``reference``), not from both.
    """
    if reference is not None and table.reference is not None:
        raise OptionError("reference", "given twice: by the caller and in the poses")
    given: Any = reference if reference is not None else table.reference
    check_operation(operation, frame, given)
    update = Update.nothing(table.size, symmetry=operation == "canonicalize")
    chosen = select(table, obj_id) if rows is None else rows
    convert_rows(table, report, operation, chosen, update, frame=frame, reference=given)
    return update
