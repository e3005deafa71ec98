"""Model collections at scale: every model analysed once, in parallel, persisted.

Each model file's bytes travel to a worker (local process or Dask), which
loads, analyses and returns the report; the driver writes it into the report
cache as it arrives — under its object id (so the service serves it too) and
under an alias of the file's content and the options, so that a resumed run
skips a finished model without parsing it again. Failures are collected per
model.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..bop import model_files, model_info
from ..cache import ReportCache
from ..errors import PimechError
from ..io import load_bytes, read_file
from ..options import AnalysisOptions
from ..report import SHARED_SOURCE, Report, analyze_geometry
from ..symmetry.given import GivenSymmetries, override_for
from ..thresholds import ALGORITHM_VERSION
from ..view import PREVIEW_KEY, preview
from .engine import Engine, LocalEngine


def analyze_bytes(data: bytes, fmt: str, name: str, options: AnalysisOptions) -> tuple[str, bytes, bytes]:
    """Worker task: ``(object id, report JSON, preview)`` of one model file's bytes."""
    geometry = load_bytes(data, fmt, name)
    report = analyze_geometry(geometry, options)
    doc = report.to_dict()
    doc["source"] = SHARED_SOURCE
    return report.object_id, json.dumps(doc, separators=(",", ":")).encode(), preview(geometry, report)


def content_alias(data: bytes, fmt: str, options: AnalysisOptions) -> str:
    """The cache key that maps a file's content and the options to its object id."""
    h = hashlib.sha256()
    for part in (ALGORITHM_VERSION, json.dumps(options.key(), sort_keys=True), fmt):
        h.update(part.encode())
        h.update(b"\0")
    h.update(data)
    return f"alias-{h.hexdigest()[:40]}"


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
            except PimechError as exc:
                fail(path, str(exc))
                continue
            alias = content_alias(data, fmt, opts)
            if cache is not None:
                oid = cache.get(alias)
                body = cache.get(oid.decode()) if oid is not None else None
                if body is not None:
                    out.cached += 1
                    finish(number, body)
                    continue
            yield (number, path, alias), (data, fmt, str(path), opts)

    try:
        for (number, path, alias), result, error in engine.map_unordered(analyze_bytes, pending()):
            if error is not None:
                fail(path, _describe(error))
                continue
            oid, body, shown = result
            if cache is not None:  # persisted as it arrives: a killed run resumes from here
                cache.put(PREVIEW_KEY.format(object_id=oid), shown)
                cache.put(oid, body)
                cache.put(alias, oid.encode())
            out.computed += 1
            finish(number, body)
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
    return f"internal error ({type(error).__name__}: {str(error)[:200]})"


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
    engine = LocalEngine() if own else engine
    try:
        result = analyze_collection(files, options or AnalysisOptions(), engine, cache, keep_going, progress,
                                    overrides=overrides)
    finally:
        if own:
            engine.close()
    return {str(k): model_info(r) for k, r in sorted(result.reports.items())}, result
