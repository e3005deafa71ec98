"""``pimech poses``: a pose file converted with a model's report."""

from __future__ import annotations

import argparse
from typing import Any

from .. import poseio
from ..bop import object_number
from ..errors import OptionError
from ..labels import parse_reference
from ..operations import FRAMES
from ..process import collection_paused
from ..report import lookup
from . import loaded
from .common import cache_of, options_of, write_bytes


def run(args: argparse.Namespace) -> None:
    """read → :func:`pimech.poseio.convert_table` → write, in the input's format (or the output's,
    within the same family: a Parquet table may be written as an Arrow file)."""
    obj_id = args.obj_id if args.obj_id is not None else object_number(args.model)
    source = poseio.format_of_path(args.input)
    target = poseio.format_of_path(args.output, "output") if args.output else source
    if target.family != source.family:
        raise OptionError("output", f"a {source.name} input is written as {source.family}: give an output ending "
                                    f"in {', '.join(_suffixes(source.family))}")
    if target.family != "records" and not args.output:
        raise OptionError("output", f"a {source.name} table is written to a file: give one ending in "
                                    f"{', '.join(_suffixes(source.family))}")
    options, cache = options_of(args, args.model), cache_of(args)
    # A JSON file's records are a tree of containers, nothing to collect; an analysis is not.
    with collection_paused():
        table = poseio.read_path(args.input)
        rows = poseio.select(table, obj_id)  # before the analysis: a wrong object id costs nothing
    report = lookup(args.model, options, cache)
    if report is None:  # not cached: only now is the analysis engine loaded
        report = loaded("analyze", "analyze")(args.model, options=options, cache=cache)
    with collection_paused():
        update = poseio.convert_table(table, report, args.operation, rows=rows,
                                      frame=getattr(args, "frame", FRAMES[0]), reference=_reference(args))
        write_bytes(poseio.write_as(table, update, target, pretty=True), args.output)


def _reference(args: argparse.Namespace) -> Any:
    text = getattr(args, "reference", None)
    return None if text is None else parse_reference(text)


def _suffixes(family: str) -> list[str]:
    return [s for f in poseio.POSE_FORMATS.values() if f.family == family for s in f.suffixes]
