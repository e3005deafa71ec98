"""``/v1/objects``: upload a model (analysed once, cached), fetch its report."""

from __future__ import annotations

import time
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from pimech.errors import OptionError
from pimech.io import FORMATS
from pimech.options import AnalysisOptions

from ...analysis import with_disconnect
from ...workers import TaskTimeout
from ..access import ReadAccess, WriteAccess
from ..bodies import model_upload, read_limited
from ..deps import (
    WARNING_HEADER,
    AnalyzerDep,
    ObjectId,
    OptionValues,
    SettingsDep,
    TelemetryDep,
    cached_report,
    etag_matches,
    report_headers,
)
from ..docs import AUTH_RESPONSES, PROBLEM_RESPONSES, UPLOAD_BODY, WRITE_RESPONSES
from ..problems import Problem

router = APIRouter(prefix="/v1/objects", tags=["objects"])


class AlternativeModel(BaseModel):
    """A group a person should consider for a flagged model (``docs/conventions.md`` §4, close calls)."""

    model_config = ConfigDict(extra="allow")
    group: str
    order: int | None
    kind: Literal["detail", "near_miss", "under_claim", "geometry"] = Field(
        description="'geometry': the group of the shape alone, where its colour resolves more (it does not "
                    "flag the model)")
    margin: float | None
    outside: float | None
    mean: float | None
    depth: float | None
    reason: str
    symmetries: dict[str, Any] = Field(description="its BOP entry (model frame), ready to be given back")


class SymmetryModel(BaseModel):
    """The symmetry decision; more keys may appear (``axes``, ``rule``, ``given``)."""

    model_config = ConfigDict(extra="allow")
    group: str
    order: int | None
    convention: Literal["appearance", "geometry"] = Field(
        description="whether the decision saw the model's colour (docs/conventions.md, symmetry as the camera "
                    "sees it)")
    source: Literal["detected", "given"]
    review: bool = Field(description="a decision that changes the group was a close call: the group is the "
                                     "conservative one, the alternatives are for a person to decide")
    alternatives: list[AlternativeModel]
    reason: str = Field(description="one sentence on the decision")
    discrete: list[list[list[float]]]
    continuous_axes: list[list[float]]


class ReportModel(BaseModel):
    """The JSON report (``docs/conventions.md``); more keys may appear."""

    model_config = ConfigDict(extra="allow")
    object_id: str
    kind: str
    inertia: str
    centroid: list[float]
    origin: list[float]
    principal_moments: list[float]
    rotation: list[list[float]]
    diameter: float
    symmetry: SymmetryModel | None = None
    bop: dict[str, Any] | None = None


#: Where given symmetries carried keys another tool wrote, the answer names them (they were read past).
WARNED = {WARNING_HEADER: {"description": "keys of the given symmetries that were ignored (another tool's)",
                           "schema": {"type": "string"}}}


#: What takes the ``object_id`` that an upload answers with (OpenAPI links, for clients and stateful tests).
OBJECT_OPERATIONS = ("get_object", "get_bop_entry", "get_preview", "view_object", "poses_to_principal",
                     "poses_to_original", "poses_canonicalize", "poses_errors")
LINKS = {op: {"operationId": op, "parameters": {"object_id": "$response.body#/object_id"},
              "description": f"{op} of the uploaded object"} for op in OBJECT_OPERATIONS}


@router.post("", operation_id="create_object", status_code=201, response_model=ReportModel,
             responses={200: {"model": ReportModel, "description": "Already analysed (cached)", "headers": WARNED,
                              "links": LINKS},
                        201: {"description": "Analysed", "headers": WARNED, "links": LINKS}, **PROBLEM_RESPONSES,
                        **WRITE_RESPONSES},
             openapi_extra=UPLOAD_BODY, dependencies=[WriteAccess])
async def create_object(
    request: Request, settings: SettingsDep, analyzer: AnalyzerDep, telemetry: TelemetryDep,
    options: OptionValues,
    format: Annotated[str | None, Query(description="format of a raw or multipart body",
                                        json_schema_extra={"enum": list(FORMATS)})] = None,
) -> Response:
    """Upload a model; analyse it unless its report is cached."""
    body = await read_limited(request, settings)
    upload = await model_upload(request, body, format)
    try:
        AnalysisOptions.from_kwargs(**options)  # refuse bad options before any work
    except OptionError as exc:
        raise Problem(422, str(exc)) from None
    started = time.perf_counter()
    try:
        ident = await with_disconnect(request.is_disconnected, analyzer.identify(upload, options))
        report, computed = await with_disconnect(request.is_disconnected, analyzer.report(ident))
    except Exception as exc:
        if isinstance(exc, TaskTimeout):
            telemetry.timeouts.inc()
        raise
    if computed:
        telemetry.analyses.inc()
        telemetry.analysis_seconds.observe(time.perf_counter() - started)
    else:
        telemetry.cache_hits.inc()
    request.app.state.reports.put(ident.object_id, report)
    headers = report_headers(ident.object_id)
    given = ident.options.symmetries
    if given is not None and given.ignored:  # another tool's keys: read past, and said so
        headers[WARNING_HEADER] = f"symmetries: ignored {', '.join(repr(k) for k in dict.fromkeys(given.ignored))}"
    return Response(report, status_code=201 if computed else 200, media_type="application/json", headers=headers)


@router.get("/{object_id}", operation_id="get_object", response_model=ReportModel,
            responses={304: {"description": "Not modified"}, **PROBLEM_RESPONSES, **AUTH_RESPONSES},
            dependencies=[ReadAccess])
async def get_object(object_id: ObjectId, request: Request) -> Response:
    """The report of an analysed object (strong ETag; ``If-None-Match`` answers 304)."""
    # The hot path of annotation tools: state is read directly rather than
    # through dependencies, which cost more than the lookup itself.
    state = request.app.state
    report = await cached_report(state, object_id)  # 404 first: '*' never matches what does not exist
    headers = report_headers(object_id)
    if etag_matches(request.headers.get("if-none-match"), object_id):
        return Response(status_code=304, headers=headers)
    state.telemetry.cache_hits.inc()
    return Response(report, media_type="application/json", headers=headers)
