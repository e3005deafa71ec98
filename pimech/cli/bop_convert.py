"""``pimech bop convert``: every scene_gt.json of a dataset in another frame, or canonical.

Models already in the report cache are never analysed again, and then the
analysis itself is never loaded (:mod:`pimech.datasets.analysis_task`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..datasets.bop_convert import convert_dataset
from . import BatchFailed
from .common import cache_of, options_of, overrides_of, report_review
from .flags import LABELS


def run(args: argparse.Namespace) -> None:
    operation = LABELS.get(args.to, args.to)
    summary = convert_dataset(Path(args.dataset_dir), Path(args.output_dir), operation, args.frame, args.split,
                              Path(args.models) if args.models else None, options_of(args), args.jobs,
                              args.scheduler, cache_of(args), args.resume, progress=not args.quiet,
                              overrides=overrides_of(args))
    for failure in summary.failures:
        sys.stderr.write(f"pimech: failed: {failure}\n")
    sys.stdout.write(summary.line() + "\n")
    report_review(summary.flagged, args.review_out)
    if summary.failures:
        raise BatchFailed(f"{len(summary.failures)} failures")
