"""Pose rows as NPY: a float ``(N, 12)`` array of rows ``[R row-major, t]``.

Canonical labels are written ``(N, 14)``: the symmetry index and angle (deg)
appended. NPY rows name no object: every row is the model's.
"""

from __future__ import annotations

import io

import numpy as np
from numpy.typing import NDArray

from ..errors import GeometryError, MalformedPoses, PoseError, TooLarge
from ..io.clouds import npy_header
from ._table import Limits, ObjectIds, PoseTable, Update


class NpyTable(PoseTable):
    def __init__(self, rows: NDArray[np.float64], where: str) -> None:
        self.rows, self.where, self.size = rows, where, len(rows)

    def object_ids(self) -> ObjectIds:
        return ObjectIds.none(self.size)

    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        chosen = self.rows[rows]
        return chosen[:, :9].reshape(-1, 3, 3), chosen[:, 9:]


def read(data: bytes, where: str, limits: Limits) -> NpyTable:
    """The rows, their count checked against ``limits.poses`` from the header alone."""
    name = where or "poses"
    try:
        shape, dtype, _ = npy_header(data, name)
    except GeometryError:
        raise MalformedPoses(name, "not a valid .npy array") from None
    if len(shape) != 2 or shape[1] != 12 or dtype.kind != "f":
        raise PoseError(name, f"NPY poses must be float (N, 12) rows [R row-major, t], got {dtype} {shape}")
    if limits.poses is not None and shape[0] > limits.poses:
        raise TooLarge(name, f"{shape[0]} poses exceed the limit of {limits.poses}", limit=limits.poses)
    try:
        rows = np.load(io.BytesIO(data), allow_pickle=False).astype(np.float64, copy=False)
    except MemoryError:  # a memory ceiling: the shape was admitted against the bytes present
        raise
    except Exception as exc:  # numpy's reader raises anything from ValueError to EOFError
        raise MalformedPoses(name, f"not a valid .npy array ({str(exc)[:80]})") from None
    return NpyTable(rows, where)


def write(table: PoseTable, update: Update, pretty: bool = False) -> bytes:
    cols = [update.rotation.reshape(-1, 9), update.translation.reshape(-1, 3)]
    if update.sym_index is not None and update.sym_angle_deg is not None:
        cols += [update.sym_index.reshape(-1, 1).astype(np.float64), update.sym_angle_deg.reshape(-1, 1)]
    if not update.rows.all() and isinstance(table, NpyTable):  # unconverted rows as they were
        keep = ~update.rows
        cols[0][keep], cols[1][keep] = table.rows[keep, :9], table.rows[keep, 9:]
    buf = io.BytesIO()
    np.save(buf, np.concatenate(cols, axis=1))
    return buf.getvalue()
