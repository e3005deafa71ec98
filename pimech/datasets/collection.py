"""Model collections at scale: every model analysed once, in parallel, persisted.

Each model file's bytes travel to a worker (local process or Dask), which
loads, analyses and returns the report; the driver writes it into the report
cache as it arrives — under its object id (so the service serves it too) and
under an alias of the file's content and the options, so that a resumed run
skips a finished model without parsing it again. Failures are collected per
model.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .. import store
from ..bop import model_files, model_info
from ..cache import ReportCache
from ..errors import PimechError, internal_error
from ..io import gather, read_file
from ..io.assets import missing
from ..options import AnalysisOptions
from ..process import memory_limit_mb
from ..report import Report
from ..symmetry.given import GivenSymmetries, override_for
from .engine import ANALYSIS_PRELOAD, Engine, LocalEngine, NamedTask

#: The worker task: loaded where a model is analysed, never by a run served from the cache.
ANALYZE_BYTES = NamedTask("pimech.datasets.analysis_task", "analyze_bytes")


@dataclass
class CollectionResult:
    """What a collection run produced."""

    reports: dict[int, Report] = field(default_factory=dict)
    failures: list[tuple[str, str]] = field(default_factory=list)
    computed: int = 0
    cached: int = 0
    seconds: float = 0.0
    paths: dict[int, str] = field(default_factory=dict)

    def flagged(self) -> list[dict[str, Any]]:
        """The models whose symmetry a person should review, with the alternatives (by obj id)."""
        out = []
        for number, report in sorted(self.reports.items()):
            sym = report.symmetry
            if sym is not None and sym.review:
                out.append({"obj_id": number, "file": self.paths.get(number, report.source),
                            "object_id": report.object_id, "group": sym.name, "reason": sym.reason,
                            "alternatives": sym.alternatives})
        return out


class StopOnFailure(PimechError):
    """The first model that failed, when the run does not keep going."""


def analyze_collection(files: list[tuple[int, Path]], options: AnalysisOptions, engine: Engine,
                       cache: ReportCache | None = None, keep_going: bool = False, progress: bool = False,
                       on_report: Callable[[int, Report], None] | None = None,
                       overrides: dict[str, GivenSymmetries] | None = None) -> CollectionResult:
    """Reports of ``(obj_id, path)`` models, from the cache or computed by ``engine``.

    Without ``keep_going`` the first failure raises :class:`StopOnFailure`;
    with it, failures are collected in the result and the others go on.
    ``overrides``: symmetries a person chose, by obj id or file stem
    (:func:`pimech.symmetry.given.override_for`); the other models are detected.
    """
    started = time.perf_counter()
    out = CollectionResult()
    bar = progress_bar(len(files), "model") if progress else None

    def finish(number: int, body: bytes) -> None:
        report = Report.from_dict(json.loads(body))
        out.reports[number] = report
        if on_report is not None:
            on_report(number, report)
        if bar is not None:
            bar.update()

    def fail(path: Path, message: str) -> None:
        out.failures.append((str(path), message))
        if bar is not None:
            bar.update()
        if not keep_going:
            raise StopOnFailure(str(path), message.removeprefix(f"{path}: "))

    def pending():
        for number, path in files:
            out.paths[number] = str(path)
            given = override_for(overrides, number, path.stem)
            opts = options if given is None else replace(options, symmetries=given)
            fmt = path.suffix.lower().lstrip(".")
            try:
                data = read_file(path)
                assets = gather(data, fmt, path.parent)
            except PimechError as exc:
                fail(path, str(exc))
                continue
            alias = store.alias_key(data, fmt, opts, assets)
            body = None if cache is None else store.get_by_alias(cache, alias)
            if body is not None:
                for problem in missing(data, fmt, assets)[:1]:  # as its analysis said when it was made
                    opts.colour_missing(str(path), problem)
                out.cached += 1
                finish(number, body)
                continue
            yield (number, path), (data, fmt, str(path), opts, alias, assets)

    try:
        for (number, path), entry, error in engine.map_unordered(ANALYZE_BYTES, pending()):
            if error is not None:
                fail(path, _describe(error))
                continue
            if cache is not None:  # persisted as it arrives: a killed run resumes from here
                store.put(cache, entry)
            out.computed += 1
            finish(number, entry.report)
    finally:
        if bar is not None:
            bar.close()
    out.seconds = time.perf_counter() - started
    return out


def _describe(error: BaseException | None) -> str:
    if error is None:
        return ""
    if isinstance(error, PimechError):
        return str(error)
    if isinstance(error, MemoryError) and memory_limit_mb() is not None:  # the workers' limit is this one's
        return f"needs more memory than the ceiling of {memory_limit_mb():g} MB"
    return internal_error(error)


def progress_bar(total: int, unit: str) -> Any:
    import sys

    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit=unit, file=sys.stderr, leave=False, disable=None, dynamic_ncols=True)


def models_info(models_dir: str | Path, options: AnalysisOptions | None = None, *, engine: Any = None,
                cache: Any = None, keep_going: bool = False, progress: bool = False,
                overrides: dict[str, Any] | None = None) -> tuple[dict[str, Any], Any]:
    """``({"<obj_id>": {...}}, run result)`` for every model of a folder (see :func:`model_info`).

    Models run on ``engine`` (default: one local process per core), their
    reports persisted in ``cache`` as they arrive; the entries are ordered by
    object number, whatever the engine.
    """
    files = model_files(models_dir)
    own = engine is None
    engine = LocalEngine(preload=ANALYSIS_PRELOAD) if own else engine
    try:
        result = analyze_collection(files, options or AnalysisOptions(), engine, cache, keep_going, progress,
                                    overrides=overrides)
    finally:
        if own:
            engine.close()
    return {str(k): model_info(r) for k, r in sorted(result.reports.items())}, result
