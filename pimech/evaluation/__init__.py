"""Scoring pose estimates as BOP does: ``pimech bop eval`` and :func:`evaluate`.

A results file (BOP19's CSV, :mod:`.results`) is scored on a dataset's own
files (:mod:`.dataset`) with bop_toolkit's targets, matching and scores: BOP19's
6D localisation recalls (:mod:`.scoring`) or BOP 2024/2025's 6D detection mAP
(:mod:`.detection`). Symmetric errors are minimised over the continuous
symmetry itself (:mod:`pimech.metrics`), not over a sampled set, unless
``discretize`` asks for the toolkit's samples (to compare with its numbers);
VSD renders the models by raycasting against the test images' depth (:mod:`.vsd`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..analysis import analyze
from ..datasets.engine import Engine
from ..error_table import (
    ERRORS,
    MAX_ESTIMATES_PER_IMAGE,
    MAX_ESTIMATES_PER_IMAGE_BY_DATASET,
    PROTOCOLS,
    SYMMETRY_SOURCES,
    VISIB_GT_MIN,
    VSD_DELTA,
)
from ..errors import OptionError
from ..metrics import Symmetries
from ..symmetry.given import GivenSymmetries
from .dataset import EvalDataset, read_id_map
from .detection import DetectionScores, score_detection
from .results import Estimates, read_results, time_per_image
from .scoring import EVALUATION_PRELOAD, Scores, score

__all__ = [
    "ERRORS",
    "EVALUATION_PRELOAD",
    "PROTOCOLS",
    "SYMMETRY_SOURCES",
    "VISIB_GT_MIN",
    "DetectionScores",
    "Estimates",
    "EvalDataset",
    "Scores",
    "evaluate",
    "read_results",
]


def symmetry_source(dataset: EvalDataset, source: str, discretize: float | None, cache: Any = None
                    ) -> Callable[[int], Symmetries]:
    """Per object id, its symmetries: from the dataset's ``models_info.json``
    (``"models_info"``), from pimech's analysis of its model (``"detected"``, through
    ``cache``), or from a file of entries in that format."""
    if discretize is not None and not 0 < discretize < 1:
        raise OptionError("discretize", f"must be a fraction of the diameter in (0, 1), not {discretize:g}")
    if source == "detected":
        def entry_of(obj: int) -> Any:
            return analyze(dataset.analysis_path(obj), cache=cache).bop_symmetries()
        where = "pimech's analysis"
    else:
        if source == "models_info":
            entries, where = dataset.models_info, str(dataset.models_dir / "models_info.json")
        elif Path(source).is_file():
            entries, where = read_id_map(Path(source), "object"), source
        else:
            raise OptionError("symmetries", f"{source} is neither {' nor '.join(SYMMETRY_SOURCES)} nor a file")

        def entry_of(obj: int) -> Any:
            return entries.get(obj, {})
    found: dict[int, Symmetries] = {}

    def of(obj: int) -> Symmetries:
        if obj not in found:
            entry = entry_of(obj)
            GivenSymmetries.from_entry(entry, f"{where}: object {obj}")  # validated, named
            found[obj] = Symmetries.discretized(entry, discretize) if discretize else Symmetries.from_bop(entry)
        return found[obj]

    return of


def evaluate(results: str | Path | Sequence[str | Path], dataset: str | Path | EvalDataset, *, split: str = "test",
             protocol: str | None = None, errors: Sequence[str] | None = None, symmetries: str = "models_info",
             discretize: float | None = None, visib_gt_min: float | None = None, vsd_delta: float = VSD_DELTA,
             progress: bool = False, cache: Any = None, engine: Engine | None = None
             ) -> list[Scores | DetectionScores]:
    """The scores of each results file on ``dataset`` (each file on its own, as bop_toolkit
    scores them) by ``protocol`` (:data:`~pimech.error_table.PROTOCOLS`; default: BOP24 where
    the dataset holds only ``test_targets_bop24.json``, else BOP19); ``scores.to_dict()`` has
    the toolkit's names, ``scores.pairs`` every (estimate, ground truth) pair's errors. BOP19
    scores ``errors`` (default: all of :data:`~pimech.error_table.ERRORS`); BOP24 always its
    three. ``visib_gt_min`` defaults to the protocol's (BOP19: ``-1``, each target's inst_count
    most visible ground truths; BOP24: 0.1). The errors are computed on ``engine``
    (:func:`pimech.datasets.engine.open_engine` with ``preload=EVALUATION_PRELOAD``; default: in
    this process)."""
    if not vsd_delta > 0:
        raise OptionError("vsd-delta", f"must be a positive distance in mm, not {vsd_delta:g}")
    data = dataset if isinstance(dataset, EvalDataset) else EvalDataset(dataset, split)
    protocol = protocol or data.default_protocol
    if protocol not in PROTOCOLS:
        raise OptionError("protocol", f"{protocol} is none of {', '.join(PROTOCOLS)}")
    kinds = _errors_of(protocol, errors)
    if visib_gt_min is None:
        visib_gt_min = PROTOCOLS[protocol].visib_gt_min
    of = symmetry_source(data, symmetries, discretize, cache)
    files = [results] if isinstance(results, str | Path) else list(results)
    out: list[Scores | DetectionScores] = []
    for path in files:
        estimates = read_results(path)
        if protocol == "bop24":
            out.append(score_detection(estimates, data, of, _cap(Path(path), data), visib_gt_min,
                                       time_per_image(estimates), progress, engine))
        else:
            out.append(score(estimates, data, kinds, of, visib_gt_min, time_per_image(estimates), vsd_delta,
                             progress, engine))
    return out


def _errors_of(protocol: str, errors: Sequence[str] | None) -> list[str]:
    if protocol == "bop24":
        if errors is not None:
            raise OptionError("errors", "bop24 scores its own errors (mssd, mssd_mm, mspd): give no errors")
        return []
    unknown = [e for e in errors or ERRORS if e not in ERRORS]
    if unknown or (errors is not None and not errors):
        raise OptionError("errors", f"{unknown[0] if unknown else 'nothing'} is not an error pimech scores "
                                    f"({', '.join(ERRORS)})")
    return list(errors or ERRORS)


def _cap(results: Path, dataset: EvalDataset) -> int:
    """Estimates an image (``max_num_estimates_per_image``), by the dataset that the results
    file names (``METHOD_DATASET-SPLIT.csv``, as the toolkit reads it), else the folder's name."""
    named = results.name.split(".")[0].split("_")
    name = named[1].split("-")[0] if len(named) > 1 else dataset.root.name
    return MAX_ESTIMATES_PER_IMAGE_BY_DATASET.get(name, MAX_ESTIMATES_PER_IMAGE)


def scores_document(scores: Sequence[Scores | DetectionScores]) -> dict[str, Any]:
    """The JSON of ``pimech bop eval``: one entry per results file, by its name."""
    return {s.name: s.to_dict() for s in scores}
