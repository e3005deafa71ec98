"""The BOP format: a model's ``models_info.json`` entry and a folder's ``obj_NNNNNN`` files.

A leaf: orchestration over folders lives in :mod:`pimech.datasets`."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from .errors import PimechError
from .formats import FORMATS


def object_number(model_path: str | Path) -> int | None:
    """BOP object id from a file name like ``obj_000012.ply`` (12), else ``None``."""
    m = re.search(r"obj_0*(\d+)", Path(model_path).stem)
    return int(m.group(1)) if m else None


def model_info(report: Any) -> dict[str, Any]:
    """One object's entry, as BOP's ``models_info.json`` stores it."""
    info: dict[str, Any] = {"diameter": report.diameter}
    for axis, lo, size in zip("xyz", report.bbox_min, report.bbox_size, strict=True):
        info[f"min_{axis}"] = float(lo)
        info[f"size_{axis}"] = float(size)
    if report.symmetry is not None:
        bop = report.bop_symmetries()
        if bop["symmetries_discrete"]:
            info["symmetries_discrete"] = bop["symmetries_discrete"]
        if bop["symmetries_continuous"]:
            info["symmetries_continuous"] = bop["symmetries_continuous"]
    return info


def model_files(models_dir: str | Path) -> list[tuple[int, Path]]:
    """``(obj_id, path)`` of the ``obj_NNNNNN.<format>`` files of a folder, by id."""
    folder = Path(models_dir)
    if not folder.is_dir():
        raise PimechError(str(folder), "is not a folder")
    found: dict[int, Path] = {}
    for path in sorted(folder.iterdir()):
        number = object_number(path)
        if number is None or path.suffix.lower().lstrip(".") not in FORMATS:
            continue
        if number in found:
            raise PimechError(str(path), f"object {number} also in {found[number].name}")
        found[number] = path
    if not found:
        raise PimechError(str(folder), "holds no obj_NNNNNN model files")
    return sorted(found.items())
