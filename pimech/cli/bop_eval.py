"""``pimech bop eval``: BOP19 or BOP 2024/2025 scores of results files on a dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..datasets.engine import open_engine
from ..datasets.outputs import refuse_inside
from ..error_table import VSD_TAUS
from ..errors import OptionError
from ..evaluation import EVALUATION_PRELOAD, DetectionScores, Scores, evaluate, scores_document
from .common import cache_of, write_json


def run(args: argparse.Namespace) -> None:
    if len(args.paths) < 2:
        raise OptionError("bop eval", "give one or more results files, then the dataset folder")
    *results, dataset = args.paths
    for output in (args.out, args.errors_table):
        if output:
            refuse_inside(Path(output), [Path(dataset)])
    errors = None if args.errors is None else [e.strip() for e in args.errors.split(",") if e.strip()]
    engine = open_engine(args.jobs, args.scheduler, EVALUATION_PRELOAD)
    try:
        scores = evaluate(results, dataset, split=args.split, protocol=args.protocol, errors=errors,
                          symmetries=args.symmetries,
                          discretize=args.discretize, visib_gt_min=args.visib_gt_min, vsd_delta=args.vsd_delta,
                          progress=True, cache=cache_of(args) if args.symmetries == "detected" else None,
                          engine=engine)
    finally:
        engine.close()
    if args.errors_table:
        _write_table(scores, args.errors_table)
    write_json(scores_document(scores), args.out)
    for s in scores:
        sys.stderr.write(f"pimech: {s.name}: {s.summary()}\n")


def _write_table(scores: list[Scores | DetectionScores], path: str) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise OptionError("errors-table", "Parquet needs pyarrow (pip install 'pimech[arrow]')") from None
    tables = []
    for s in scores:
        p = s.pairs
        columns = {"results": [s.name] * len(p.estimate), "estimate": p.estimate, "scene_id": p.scene_id,
                   "im_id": p.im_id, "obj_id": p.obj_id, "gt_id": p.gt_id, "valid": p.valid,
                   **{column: values for name, v in p.errors.items() for column, values in _columns(name, v)}}
        tables.append(pa.table(columns))
    pq.write_table(pa.concat_tables(tables), path)


def _columns(name: str, values: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """An error's columns: one, or VSD's one per tolerance (``vsd_tau0.05`` ...)."""
    if values.ndim == 1:
        return [(name, values)]
    return [(f"{name}_tau{tau:g}", values[:, i]) for i, tau in enumerate(VSD_TAUS)]
