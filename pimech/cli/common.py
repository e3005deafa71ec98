"""What the commands share at run time: the cache, the options of a command, batch
failures and review lists, writing outputs, and the service's settings as flags."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..bop import object_number
from ..cache import CacheError, default_cache_url, open_cache
from ..errors import OptionError, PimechError
from ..files import write_atomic
from ..option_table import option_fields
from ..options import AnalysisOptions
from ..symmetry.given import GivenSymmetries


def cache_of(args: argparse.Namespace) -> Any:
    """The report cache of a command, or ``None``; an unusable default cache is a warning, not an error."""
    url = getattr(args, "cache", None)
    if url == "off":
        return None
    try:
        cache = open_cache(url or default_cache_url())
        cache.ping()
        return cache
    except CacheError as exc:
        if url:  # asked for explicitly: an error
            raise OptionError("--cache", str(exc)) from None
        sys.stderr.write(f"pimech: warning: working without a report cache ({exc})\n")
        return None


def options_of(args: argparse.Namespace, model: str | None = None) -> AnalysisOptions:
    """The analysis options of a command; for one ``model``, with its entry of ``--symmetries``."""
    values = {f.name: getattr(args, f.name, None) for f in option_fields()}
    given = getattr(args, "symmetries", None)
    if given is not None and model:
        obj_id = args.obj_id if args.obj_id is not None else object_number(model)
        values["symmetries"] = GivenSymmetries.from_file(given, obj_id, Path(model).stem)
    return AnalysisOptions.from_kwargs(**values)


def overrides_of(args: argparse.Namespace) -> dict[str, Any] | None:
    """A person's choices for a folder of models (``--symmetries``), by obj id or file stem."""
    return None if args.symmetries is None else GivenSymmetries.table_from_file(args.symmetries)


def report_failures(failures: list[tuple[str, str]]) -> None:
    for path, message in failures:
        sys.stderr.write(f"pimech: failed: {message if message.startswith(path) else f'{path}: {message}'}\n")


def report_review(flagged: list[dict[str, Any]], review_out: str | None) -> None:
    """Say which models need review (a flag is not an error) and, on request, write the list."""
    if flagged:
        names = ", ".join(f"{Path(m['file']).name} ({m['group']}; or "
                          f"{', '.join(a['group'] for a in m['alternatives'])})" for m in flagged)
        sys.stderr.write(f"pimech: {len(flagged)} models need review: {names}\n")
    if review_out:
        write_json(flagged, review_out)


def write_bytes(data: bytes | bytearray, output: str | None) -> None:
    if output:
        try:
            write_atomic(Path(output), data)
        except OSError as exc:
            raise PimechError(output, f"cannot write file ({exc.strerror or exc})") from None
    else:
        sys.stdout.buffer.write(data)
        sys.stdout.flush()


def write_json(data: Any, output: str | None) -> None:
    write_bytes((json.dumps(data, indent=2) + "\n").encode(), output)
