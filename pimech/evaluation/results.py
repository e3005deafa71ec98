"""BOP19 results files: ``scene_id,im_id,obj_id,score,R,t,time``, one estimate per line.

``R`` is 9 numbers (row-major) and ``t`` 3 (mm), each field's numbers separated
by spaces, as bop_toolkit's ``inout.load_bop_results`` reads them; a first line
that starts with ``scene_id`` is the header. The whole file is parsed by one
numpy call; only a file that it refuses is walked line by line, to name the
first bad line.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import PoseError
from ..files import read_regular

#: A results file is read whole (BOP's largest are tens of MB).
MAX_RESULTS_BYTES = 1 << 30
#: The fields of a line, and how many numbers each holds.
FIELDS = (("scene_id", 1), ("im_id", 1), ("obj_id", 1), ("score", 1), ("R", 9), ("t", 3), ("time", 1))
_COLUMNS = sum(n for _, n in FIELDS)
#: How far ``R`` may be from a rotation (largest entry of ``RᵀR − I``): results are written
#: with 6–8 significant digits; anything further is no rotation.
ROTATION_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Estimates:
    """The estimates of one results file, in file order (``N`` rows)."""

    name: str
    scene_id: NDArray[np.int64]
    im_id: NDArray[np.int64]
    obj_id: NDArray[np.int64]
    score: NDArray[np.float64]
    rotation: NDArray[np.float64]  # (N, 3, 3)
    translation: NDArray[np.float64]  # (N, 3)
    time: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.score)


def read_results(path: str | Path) -> Estimates:
    """The estimates of the results file ``path``; a :class:`~pimech.errors.PoseError` names
    its first bad line."""
    where = str(path)
    data = read_regular(path, MAX_RESULTS_BYTES, where, error=PoseError)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise PoseError(where, "is not a BOP results file (not ASCII text)") from None
    lines = text.splitlines()
    first = 1 if lines and lines[0].lstrip().startswith("scene_id") else 0
    table = _parse(lines[first:], where, first)
    return _estimates(table, Path(path).name, where, first)


def _parse(lines: list[str], where: str, offset: int) -> NDArray[np.float64]:
    """``(N, 17)`` numbers of the lines (blank ones skipped)."""
    body = "\n".join(lines).replace(",", " ")
    if not body.strip():  # no estimate (numpy would warn of an empty input)
        return np.zeros((0, _COLUMNS))
    try:
        table = np.loadtxt(io.StringIO(body), dtype=np.float64, ndmin=2)
    except ValueError:
        table = None
    if table is not None and (table.size == 0 or table.shape[1] == _COLUMNS):
        return table.reshape(-1, _COLUMNS)
    for number, line in enumerate(lines, start=offset + 1):
        if line.strip():
            _check_line(line, f"{where}: line {number}")
    raise PoseError(where, "is not a BOP results file")  # pragma: no cover - every line passed


def _check_line(line: str, where: str) -> None:
    fields = line.split(",")
    if len(fields) != len(FIELDS):
        raise PoseError(where, f"needs {len(FIELDS)} comma-separated fields "
                               f"({','.join(name for name, _ in FIELDS)}), found {len(fields)}")
    for (name, count), field in zip(FIELDS, fields, strict=True):
        values = field.split()
        if len(values) != count:
            raise PoseError(where, f"{name} needs {count} number{'s' if count > 1 else ''}, found {len(values)}")
        for value in values:
            try:
                float(value)
            except ValueError:
                raise PoseError(where, f"{name} holds {value[:20]!r}, not a number") from None


def _estimates(table: NDArray[np.float64], name: str, where: str, offset: int) -> Estimates:
    ids = table[:, :3]
    whole = np.isfinite(ids) & (ids == np.round(ids)) & (ids >= 0) & (ids < 2**31)
    numbers = table[:, 3:]
    rotation = table[:, 4:13].reshape(-1, 3, 3)
    gram = np.abs(np.swapaxes(rotation, 1, 2) @ rotation - np.eye(3)).max(axis=(1, 2)) if len(table) else \
        np.zeros(0)
    bad = ~whole.all(axis=1) | ~np.isfinite(numbers).all(axis=1) | (gram > ROTATION_TOLERANCE) | \
        (np.linalg.det(rotation) <= 0 if len(table) else np.zeros(0, bool))
    if bad.any():
        row = int(np.argmax(bad))
        what = ("scene_id, im_id and obj_id must be whole numbers" if not whole[row].all() else
                "every number must be finite" if not np.isfinite(numbers[row]).all() else
                "R is not a rotation")
        raise PoseError(f"{where}: estimate {row + 1} (line {row + 1 + offset})", what, index=row)
    return Estimates(name, ids[:, 0].astype(np.int64), ids[:, 1].astype(np.int64), ids[:, 2].astype(np.int64),
                     table[:, 3].copy(), np.ascontiguousarray(rotation), np.ascontiguousarray(table[:, 13:16]),
                     table[:, 16].copy())


def time_per_image(estimates: Estimates) -> float:
    """BOP's average time per image: every estimate of an image must give the same time
    (within 1 ms); ``-1`` where a time is negative (not given)."""
    if not len(estimates) or (estimates.time < 0).any():
        return -1.0
    images = estimates.scene_id.astype(np.int64) * (1 << 32) + estimates.im_id
    keys, first = np.unique(images, return_index=True)
    per_image = estimates.time[first]
    spread = np.abs(estimates.time - per_image[np.searchsorted(keys, images)])
    if (spread > 0.001).any():
        row = int(np.argmax(spread > 0.001))
        raise PoseError(f"{estimates.name}: estimate {row + 1}",
                        f"its time differs from another estimate's in scene {estimates.scene_id[row]}, "
                        f"image {estimates.im_id[row]} (BOP gives one time per image)", index=row)
    return float(per_image.mean())
