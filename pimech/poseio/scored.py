"""The errors of estimated poses against their ground truths, row by row, in an Arrow table:
what the service's ``/poses/errors`` answers.

The table has the ground truth in ``cam_R_m2c`` and ``cam_t_m2c`` (as a pose table, and
as BOP's ``scene_gt.json``), the estimate in ``R`` and ``t`` (BOP's results files' names)
and, for MSPD, the camera in ``cam_K`` (9 numbers, row-major, as ``scene_camera.json``).
The answer is the same table with ``mssd`` (mm) and, where there is a camera, ``mspd``
(px) added: the unnormalised errors of :mod:`pimech.metrics`, minimised over the object's
symmetries (continuous ones exactly).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import PoseError
from ..metrics import Symmetries, mspd, mssd
from ..poses import as_rotations, as_translations
from . import arrow
from ._table import ERROR_COLUMNS, ROTATION_KEY, TRANSLATION_KEY, Encoded, Limits


def _poses(table: Any, keys: tuple[str, str], where: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    rotation = as_rotations(arrow.numbers(table, keys[0], 9, where).reshape(-1, 3, 3), f"{where}: {keys[0]}")
    return rotation, as_translations(arrow.numbers(table, keys[1], 3, where), rotation.shape[:1], f"{where}: {keys[1]}")


def score_stream(data: bytes, points: NDArray[np.float64], symmetries: Symmetries, limits: Limits,
                 where: str = "poses") -> tuple[Encoded, int]:
    """The Arrow stream ``data`` with its rows' errors added, and its row count."""
    table = arrow.read_stream(data, where, limits).table
    gt_r, gt_t = _poses(table, (ROTATION_KEY, TRANSLATION_KEY), where)
    names = ERROR_COLUMNS
    est_r, est_t = _poses(table, (names.rotation, names.translation), where)
    columns = {names.mssd: mssd(est_r, est_t, gt_r, gt_t, points, symmetries)}
    if names.camera in table.column_names:
        camera = arrow.numbers(table, names.camera, 9, where).reshape(-1, 3, 3)
        bad = np.flatnonzero(~np.isfinite(camera).all(axis=(1, 2)))
        if bad.size:
            raise PoseError(f"{where}[{int(bad[0])}]", f"{names.camera} has a non-finite entry", index=int(bad[0]))
        columns[names.mspd] = mspd(est_r, est_t, gt_r, gt_t, camera, points, symmetries)
    return arrow.stream_of(arrow.with_columns(table, columns)), table.num_rows
