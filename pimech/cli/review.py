"""``pimech review``: one offline page of the models whose symmetry is a close call."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..datasets.collection import analyze_collection
from ..datasets.engine import open_engine
from ..errors import OptionError
from ..io import FORMATS, load
from ..view.review import review_entry, write_review
from . import BatchFailed
from .common import cache_of, options_of, report_failures


def _model_paths(items: list[str]) -> list[Path]:
    """Model files named, and the model files of folders named (sorted), each once."""
    out: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            out += sorted(p for p in item.iterdir() if p.is_file() and p.suffix.lower().lstrip(".") in FORMATS)
        elif item.exists():
            out.append(item)
        else:
            raise OptionError(str(item), "no such file or folder")
    unique = list(dict.fromkeys(out))
    if not unique:
        raise OptionError(items[0], "holds no model files")
    return unique


def run(args: argparse.Namespace) -> None:
    paths = _model_paths(args.models)
    engine = open_engine(args.jobs, args.scheduler)
    try:
        result = analyze_collection(list(enumerate(paths)), options_of(args), engine, cache_of(args), keep_going=True,
                                    progress=True)
    finally:
        engine.close()
    report_failures(result.failures)
    flagged = {m["obj_id"] for m in result.flagged()}  # the index into paths, here
    shown = [(paths[i], r) for i, r in sorted(result.reports.items()) if args.all or i in flagged]
    write_review([review_entry(r, load(path), path) for path, r in shown], args.out)
    sys.stdout.write(f"{len(flagged)} of {len(result.reports)} models flagged for review; {len(shown)} on "
                     f"{args.out}\n")
    if result.failures:
        raise BatchFailed(f"{len(result.failures)} of {len(paths)} models failed")
