"""``pimech bop audit``: a dataset's published symmetries against pimech's."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..datasets.audit import VERDICT_TEXT, audit
from ..datasets.engine import open_engine
from ..errors import OptionError
from ..io import load
from ..view.review import review_entry, write_review
from . import BatchFailed
from .common import cache_of, options_of, report_failures, write_json


def _audit_inputs(args: argparse.Namespace) -> tuple[Path, Path]:
    """``(models_info.json, models folder)`` of ``bop audit``."""
    if (args.dataset_dir is None) == (args.models_info is None):
        raise OptionError("bop audit", "give a DATASET_DIR or --models-info FILE (one of them)")
    if args.dataset_dir is not None:
        if args.models is not None:
            raise OptionError("--models", "goes with --models-info, not with a DATASET_DIR")
        models = Path(args.dataset_dir) / "models"
        return models / "models_info.json", models
    info = Path(args.models_info)
    return info, Path(args.models) if args.models else info.parent


def run(args: argparse.Namespace) -> None:
    info, models = _audit_inputs(args)
    engine = open_engine(args.jobs, args.scheduler)
    try:
        found = audit(info, models, options_of(args), engine, cache_of(args), progress=True)
    finally:
        engine.close()
    report_failures(found.failures)
    write_json(found.to_dict(), args.out)
    if args.html:
        entries = []
        for f in found.disagreements():
            entry = review_entry(found.reports[f["obj_id"]], load(f["file"]), f["file"],
                                 published=(f["published"], f["published_symmetries"]))
            entry["reason"] = f"{VERDICT_TEXT[f['verdict']]} (published {f['published']}); {entry['reason']}"
            entries.append(entry)
        write_review(entries, args.html, f"audit: {len(entries)} of {len(found.findings)} objects disagree with "
                                         f"{info.name}; choose a group for each, then save the choices")
    sys.stderr.write(f"pimech: {found.line()}\n")
    if found.failures:
        raise BatchFailed(f"{len(found.failures)} models failed")
    if args.strict and found.disagreements():
        raise BatchFailed(f"{len(found.disagreements())} objects disagree with the published annotation")
