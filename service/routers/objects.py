"""``/v1/objects``: upload a model (analysed once, cached), fetch its report."""

from __future__ import annotations

import asyncio
import time
from enum import Enum
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request, Response
from pydantic import BaseModel, ConfigDict

from pimech.errors import PimechError
from pimech.hashing import object_id as make_object_id
from pimech.io import load, load_bytes
from pimech.report import analysis_options

from ..analysis import AnalysisFailed, QueueFull
from ..bodies import model_upload, read_limited
from ..deps import AnalyzerDep, SettingsDep, TelemetryDep
from ..problems import Problem, from_pimech_error

router = APIRouter(prefix="/v1/objects", tags=["objects"])

ObjectId = Annotated[str, Path(pattern="^[0-9a-f]{32}$", description="32 hex digits")]


class Inertia(str, Enum):
    surface = "surface"
    volume = "volume"
    vertices = "vertices"
    points = "points"


class Format(str, Enum):
    ply = "ply"
    obj = "obj"
    stl = "stl"
    off = "off"
    glb = "glb"
    gltf = "gltf"
    pcd = "pcd"
    xyz = "xyz"
    npy = "npy"


class ReportModel(BaseModel):
    """The JSON report (SPEC.md §4); more keys may appear."""

    model_config = ConfigDict(extra="allow")
    object_id: str
    kind: str
    inertia: str
    centroid: list[float]
    principal_moments: list[float]
    rotation: list[list[float]]
    diameter: float
    symmetry: dict[str, Any] | None = None
    bop: dict[str, Any] | None = None


def cached_report(state: Any, object_id: str) -> bytes:
    """The report JSON from the in-process LRU or the cache; 404 if unknown."""
    report = state.reports.get(object_id)
    if report is None:
        report = state.cache.get(object_id)
        if report is None:
            raise Problem(404, f"no object {object_id}; POST the model to /v1/objects first")
        state.reports.put(object_id, report)
    return bytes(report)


def report_headers(object_id: str) -> dict[str, str]:
    # A report never changes for its id: the id is a strong validator.
    return {"ETag": f'"{object_id}"', "Cache-Control": "public, max-age=31536000, immutable",
            "Location": f"/v1/objects/{object_id}"}


UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": "A model file as the raw body with its media type, a multipart field "
                       "'file', or JSON {\"points\": [[x, y, z], ...]}.",
        "content": {
            "model/ply": {"schema": {"type": "string", "format": "binary"}},
            "model/obj": {"schema": {"type": "string", "format": "binary"}},
            "model/stl": {"schema": {"type": "string", "format": "binary"}},
            "model/gltf-binary": {"schema": {"type": "string", "format": "binary"}},
            "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            "multipart/form-data": {"schema": {"type": "object", "required": ["file"], "properties": {
                "file": {"type": "string", "format": "binary"}}}},
            "application/json": {"schema": {"type": "object", "required": ["points"], "properties": {
                "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"},
                                                      "minItems": 3, "maxItems": 3}}}}},
        },
    }
}

PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"description": text, "content": {"application/problem+json": {}}}
    for code, text in ((400, "Malformed request"), (404, "Unknown object"), (413, "Too large"),
                       (415, "Unsupported media type or format"),
                       (422, "Unusable geometry, options or poses"), (503, "Analysis queue full"))
}


@router.post("", operation_id="create_object", status_code=201, response_model=ReportModel,
             responses={200: {"model": ReportModel, "description": "Already analysed (cached)"},
                        **PROBLEM_RESPONSES},
             openapi_extra=UPLOAD_BODY)
async def create_object(
    request: Request, settings: SettingsDep, analyzer: AnalyzerDep, telemetry: TelemetryDep,
    inertia: Inertia | None = None,
    symmetry: bool = True,
    tolerance: Annotated[float | None, Query(gt=0, lt=0.5)] = None,
    angle_step_deg: Annotated[float, Query(ge=0.1, le=90)] = 5.0,
    max_fold: Annotated[int, Query(ge=2, le=120)] = 24,
    format: Format | None = None,
) -> Response:
    """Upload a model; analyse it unless its report is cached."""
    body = await read_limited(request, settings.max_upload_bytes)
    data, fmt, name = await model_upload(request, body, format.value if format else None)
    try:
        if isinstance(data, bytes):
            if fmt is None:
                raise Problem(415, f"cannot tell the format of {name}; pass ?format=")
            geometry = await asyncio.to_thread(load_bytes, data, fmt, name)
        else:
            geometry = load(data, name=name)
        options = analysis_options(geometry, inertia.value if inertia else None, symmetry,
                                   tolerance, angle_step_deg, max_fold)
    except PimechError as exc:
        raise from_pimech_error(exc) from None
    oid = make_object_id(geometry, options)
    kwargs: dict[str, Any] = dict(options)
    started = time.perf_counter()
    try:
        report, computed = await analyzer.report(oid, geometry, kwargs)
    except QueueFull:
        raise Problem(503, "the analysis queue is full; retry later",
                      headers={"Retry-After": str(settings.retry_after_s)}) from None
    except AnalysisFailed as exc:
        raise from_pimech_error(exc.error) from None
    if computed:
        telemetry.analyses.inc()
        telemetry.analysis_seconds.observe(time.perf_counter() - started)
    else:
        telemetry.cache_hits.inc()
    return Response(report, status_code=201 if computed else 200, media_type="application/json",
                    headers=report_headers(oid))


@router.get("/{object_id}", operation_id="get_object", response_model=ReportModel,
            responses={304: {"description": "Not modified"}, **PROBLEM_RESPONSES})
async def get_object(object_id: ObjectId, request: Request) -> Response:
    """The report of an analysed object."""
    # The hot path of annotation tools: state is read directly rather than
    # through dependencies, which cost more than the lookup itself.
    state = request.app.state
    headers = report_headers(object_id)
    if request.headers.get("if-none-match") in (headers["ETag"], "*"):
        return Response(status_code=304, headers=headers)
    report = cached_report(state, object_id)
    state.telemetry.cache_hits.inc()
    return Response(report, media_type="application/json", headers=headers)
