"""BOP-style pose files: a list of ``{"cam_R_m2c": [9], "cam_t_m2c": [3], ...}``
records, or a ``scene_gt.json`` mapping ``{"<image id>": [records...]}``.

Only the two pose keys of the selected records change; every other key, and
every record of another object, is written back as it was read.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import PoseError

ROTATION_KEY = "cam_R_m2c"
TRANSLATION_KEY = "cam_t_m2c"


@dataclass
class PoseDocument:
    """A parsed pose file and the records whose poses are converted."""

    data: Any
    records: list[dict[str, Any]]
    where: str
    #: Whether the text may hold JSON booleans (then pose entries are checked for them).
    booleans: bool = True

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(N, 3, 3)`` rotations and ``(N, 3)`` translations of the selected records."""
        return pose_arrays(self.records, f"{self.where}: poses", self.booleans)

    def updated(self, rotations: NDArray[np.float64], translations: NDArray[np.float64],
                extra: list[dict[str, Any]] | None = None) -> Any:
        """A copy of the document with the selected poses replaced (others untouched)."""
        index = {id(rec): i for i, rec in enumerate(self.records)}

        def convert(rec: dict[str, Any]) -> dict[str, Any]:
            i = index.get(id(rec))
            if i is None:
                return rec
            new = dict(rec)
            new[ROTATION_KEY] = [float(x) for x in rotations[i].reshape(9)]
            new[TRANSLATION_KEY] = [float(x) for x in translations[i].reshape(3)]
            if extra is not None:
                new.update(extra[i])
            return new

        if isinstance(self.data, list):
            return [convert(rec) for rec in self.data]
        return {key: [convert(rec) for rec in group] for key, group in self.data.items()}


def pose_arrays(records: list[Any], where: str = "poses", check_booleans: bool = True
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(N, 3, 3)`` rotations and ``(N, 3)`` translations of BOP pose records.

    One vectorised conversion; only when it fails (or may have coerced a
    boolean) are the records walked, to name the first bad one. Strings and
    booleans are not numbers here.
    """
    n = len(records)
    try:
        rot = np.asarray([rec[ROTATION_KEY] for rec in records])
        tra = np.asarray([rec[TRANSLATION_KEY] for rec in records])
        ok = (rot.dtype.kind in "iuf" and tra.dtype.kind in "iuf" and rot.shape in ((n, 9), (n, 3, 3))
              and tra.shape in ((n, 3), (n, 3, 1)))
    except (TypeError, ValueError, KeyError, IndexError):
        ok = False
    if ok and check_booleans:
        # numpy turns True into 1 without a word; a boolean is never a pose entry.
        ok = not any(type(x) is bool for rec in records for key in (ROTATION_KEY, TRANSLATION_KEY)
                     for x in _flat(rec[key]))
    if not ok:
        for i, rec in enumerate(records):
            if not _record_ok(rec):
                raise PoseError(f"{where}[{i}]", f"needs {ROTATION_KEY} (9 numbers) and {TRANSLATION_KEY} "
                                                 "(3 numbers)", index=i)
        raise PoseError(where, "pose records are malformed")
    return rot.astype(np.float64).reshape(n, 3, 3), tra.astype(np.float64).reshape(n, 3)


def _flat(value: Any) -> list[Any]:
    if isinstance(value, list) and value and isinstance(value[0], list):
        return [x for row in value for x in (row if isinstance(row, list) else [row])]
    return value if isinstance(value, list) else [value]


def _record_ok(rec: Any) -> bool:
    if not isinstance(rec, dict):
        return False
    for key, size in ((ROTATION_KEY, 9), (TRANSLATION_KEY, 3)):
        values = _flat(rec.get(key))
        if len(values) != size or not all(type(x) in (int, float) for x in values):
            return False
    return True


def _select(data: Any, obj_id: int | None, where: str, collect_all: bool = False) -> list[dict]:
    if isinstance(data, list):
        groups = [data]
    elif isinstance(data, dict) and all(isinstance(v, list) for v in data.values()):
        groups = [data[k] for k in data]  # scene_gt.json: image id -> records
    else:
        raise PoseError(where, "expected a list of pose records or a scene_gt.json mapping")
    records: list[dict] = []
    for group in groups:
        for rec in group:
            if not isinstance(rec, dict):
                raise PoseError(where, "every pose record must be a JSON object")
            if collect_all or obj_id is None or rec.get("obj_id") == obj_id:
                records.append(rec)
    return records


def object_number(model_path: str | Path) -> int | None:
    """BOP object id from a file name like ``obj_000012.ply`` (12), else ``None``."""
    m = re.search(r"obj_0*(\d+)", Path(model_path).stem)
    return int(m.group(1)) if m else None


def read_pose_document(path: str | Path, obj_id: int | None = None) -> PoseDocument:
    """Read a pose file and select the records of ``obj_id``.

    Records without an ``obj_id`` key always belong to the model. When records
    carry ``obj_id`` keys and ``obj_id`` is ``None``, all records must name the
    same object.
    """
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PoseError(where, f"cannot read file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise PoseError(where, "not UTF-8 text") from None
    document = pose_document(parse_json(text, where), where, obj_id)
    document.booleans = "true" in text or "false" in text
    return document


def parse_json(text: str | bytes, where: str) -> Any:
    """JSON with one error phrasing (NaN and Infinity are read; validation names them)."""
    try:
        return json.loads(text)
    except RecursionError:
        raise PoseError(where, "JSON is nested too deeply") from None
    except json.JSONDecodeError as exc:
        raise PoseError(where, f"invalid JSON at line {exc.lineno} column {exc.colno}") from None
    except (ValueError, UnicodeDecodeError):
        raise PoseError(where, "not valid JSON text") from None


def pose_document(data: Any, where: str, obj_id: int | None = None) -> PoseDocument:
    everything = _select(data, None, where, collect_all=True)
    for i, rec in enumerate(everything):
        value = rec.get("obj_id", 0)
        if type(value) is not int:
            raise PoseError(f"{where}: records[{i}]", f"obj_id must be a whole number, got {str(value)[:40]}",
                            index=i)
    ids = {rec.get("obj_id") for rec in everything if "obj_id" in rec}
    if obj_id is not None and ids and obj_id not in ids:
        raise PoseError(where, f"no record has obj_id {obj_id} (found {sorted(map(str, ids))})")
    if obj_id is None and len(ids) > 1:
        raise PoseError(where, f"records name several objects {sorted(map(str, ids))}; name the object (obj_id)")
    selected = [r for r in everything if obj_id is None or r.get("obj_id", obj_id) == obj_id]
    return PoseDocument(data, selected, where)
