"""``Annotated`` dependencies and the helpers every route shares.

They are ``async``: FastAPI runs plain functions in a thread pool, which costs
more than these lookups. The analysis-option query parameters are generated
from :mod:`pimech.options`, so the HTTP API has exactly the library's options,
ranges and enums.
"""

from __future__ import annotations

import inspect
from collections import OrderedDict
from enum import Enum
from typing import Annotated, Any

import msgspec
from fastapi import Depends, Path, Query, Request

from pimech.hashing import OBJECT_ID_PATTERN
from pimech.option_table import option_fields
from pimech.report import Report

from ..analysis import Analyzer, AsyncCache
from ..core.config import Settings
from ..telemetry import Telemetry
from .problems import Problem

ObjectId = Annotated[str, Path(pattern=OBJECT_ID_PATTERN, description="32 hex digits")]


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_cache(request: Request) -> AsyncCache:
    return request.app.state.cache


async def get_analyzer(request: Request) -> Analyzer:
    return request.app.state.analyzer


async def get_telemetry(request: Request) -> Telemetry:
    return request.app.state.telemetry


SettingsDep = Annotated[Settings, Depends(get_settings)]
CacheDep = Annotated[AsyncCache, Depends(get_cache)]
AnalyzerDep = Annotated[Analyzer, Depends(get_analyzer)]
TelemetryDep = Annotated[Telemetry, Depends(get_telemetry)]


def _option_parameters() -> list[inspect.Parameter]:
    params = []
    for f in option_fields():
        spec = f.spec
        annotation: Any
        if spec.choices is not None:
            enum = Enum(f.name.title().replace("_", ""), {c: c for c in spec.choices}, type=str)  # type: ignore[misc]
            annotation = Annotated[enum | None, Query(description=spec.help)]
        elif f.kind is bool:
            annotation = Annotated[bool | None, Query(description=f"{spec.help} (default {f.default})")]
        else:
            bounds: dict[str, Any] = {("gt" if spec.open_low else "ge"): spec.low,
                                      ("lt" if spec.open_high else "le"): spec.high}
            annotation = Annotated[f.kind | None, Query(description=f"{spec.help} (default {f.default:g})",
                                                        **bounds)]
        params.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=None,
                                        annotation=annotation))
    return params


async def _option_values(**values: Any) -> dict[str, Any]:
    return {k: (v.value if isinstance(v, Enum) else v) for k, v in values.items() if v is not None}


_option_values.__signature__ = inspect.Signature(_option_parameters())  # type: ignore[attr-defined]
OptionValues = Annotated[dict[str, Any], Depends(_option_values)]


class LRU:
    """A small in-process LRU (reports are immutable, so never stale)."""

    def __init__(self, size: int = 256) -> None:
        self.size = size
        self._data: OrderedDict[str, Any] = OrderedDict()

    def get(self, key: str) -> Any:
        value = self._data.get(key)
        if value is not None:
            self._data.move_to_end(key)
        return value

    def put(self, key: str, value: Any) -> None:
        self._data[key] = value
        self._data.move_to_end(key)
        while len(self._data) > self.size:
            self._data.popitem(last=False)


async def cached_report(state: Any, object_id: str) -> bytes:
    """The report JSON from the in-process LRU or the cache; 404 if unknown."""
    report = state.reports.get(object_id)
    if report is None:
        report = await state.cache.get(object_id)
        if report is None:
            raise Problem(404, f"no object {object_id}; POST the model to /v1/objects first")
        state.reports.put(object_id, report)
    return bytes(report)


async def report_object(state: Any, object_id: str) -> Report:
    """The parsed :class:`~pimech.report.Report` (cached per process)."""
    report = state.objects.get(object_id)
    if report is None:
        report = Report.from_dict(msgspec.json.decode(await cached_report(state, object_id)))
        state.objects.put(object_id, report)
    return report


#: What an object's id names (its report, preview, page, BOP entry) never changes.
IMMUTABLE = {"Cache-Control": "public, max-age=31536000, immutable"}


#: The response header that names the keys of a given symmetry set that were read past (another tool's).
WARNING_HEADER = "Pimech-Warning"


def report_headers(object_id: str) -> dict[str, str]:
    # A report never changes for its id: the id is a strong validator.
    return {"ETag": f'"{object_id}"', **IMMUTABLE, "Location": f"/v1/objects/{object_id}"}


def etag_matches(header: str | None, object_id: str) -> bool:
    """``If-None-Match`` (RFC 9110): ``*`` or a list of tags, weak ones compared weakly."""
    if not header:
        return False
    for tag in header.split(","):
        tag = tag.strip()
        if tag == "*":
            return True
        if tag.startswith("W/"):
            tag = tag[2:]
        if tag == f'"{object_id}"':
            return True
    return False
