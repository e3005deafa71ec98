"""``pimech models-info``: the BOP models_info.json of a folder of models."""

from __future__ import annotations

import argparse

from ..datasets.collection import models_info
from ..datasets.engine import open_engine
from . import BatchFailed
from .common import cache_of, options_of, overrides_of, report_failures, report_review, write_json


def run(args: argparse.Namespace) -> None:
    engine = open_engine(args.jobs, args.scheduler)
    try:
        info, result = models_info(args.models_dir, options_of(args), engine=engine, cache=cache_of(args),
                                   keep_going=args.keep_going, progress=True, overrides=overrides_of(args))
    finally:
        engine.close()
    write_json(info, args.output)
    report_review(result.flagged(), args.review_out)
    report_failures(result.failures)
    if result.failures:
        raise BatchFailed(f"{len(result.failures)} of {len(result.failures) + len(result.reports)} models failed")
