"""BOP ``models_info.json`` for a folder of models."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from .errors import PimechError
from .io import FORMATS
from .options import AnalysisOptions
from .posefile import object_number
from .report import analyze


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


def models_info(models_dir: str | Path, progress: bool = False, options: AnalysisOptions | None = None
                ) -> dict[str, Any]:
    """``{"<obj_id>": {...}}`` for every model of a folder (see :func:`model_info`)."""
    files = model_files(models_dir)
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(files), unit="model", file=sys.stderr, leave=False, disable=None)
        except ImportError:
            bar = None
    out: dict[str, Any] = {}
    try:
        for number, path in files:
            if bar is not None:
                bar.set_postfix_str(path.name)
            out[str(number)] = model_info(analyze(path, options=options))
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    return out
