"""``/v1/objects/{id}/poses/...``: batch pose conversion, JSON, NPY or Arrow, and the errors
of estimated poses against ground truths (Arrow).

Every body is parsed, converted and serialised off the event loop by
:func:`pimech_service.tasks.convert_poses` (see :class:`Converter`).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from enum import Enum
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import StreamingResponse

from pimech.labels import REFERENCE_PATTERN, parse_reference
from pimech.operations import FRAMES
from pimech.poseio import Limits
from pimech.store import MAX_ERROR_POINTS, points_key

from ...tasks import SERVED_TYPES
from ..access import ReadAccess
from ..bodies import media_type, read_limited
from ..deps import AnalyzerDep, ObjectId, SettingsDep, TelemetryDep, report_object
from ..docs import ARROW, ERRORS_BODY, ERRORS_RESPONSES, POSE_RESPONSES, poses_body
from ..problems import Problem

router = APIRouter(prefix="/v1/objects/{object_id}/poses", tags=["poses"], dependencies=[ReadAccess])
STREAM_CHUNK = 1 << 20

Frame = Enum("Frame", {f: f for f in FRAMES}, type=str)  # type: ignore[misc]
Reference = Annotated[str | None, Query(
    pattern=REFERENCE_PATTERN,
    description="R_ref of the canonical labels: 9 numbers, row-major, comma-separated (default identity); a JSON "
                "body may carry it as \"reference\" instead",
    examples=["1,0,0,0,1,0,0,0,1"])]


async def _handle(operation: str, object_id: str, request: Request, settings: Any, telemetry: Any,
                  frame: str = FRAMES[0], reference: str | None = None) -> Response:
    state = request.app.state
    report = await report_object(state, object_id)
    kind = media_type(request) or SERVED_TYPES[0]
    if kind not in SERVED_TYPES:
        raise Problem(415, f"poses must be one of {', '.join(SERVED_TYPES)}", supported_media_types=SERVED_TYPES)
    if operation == "canonicalize" and report.symmetry is None:
        raise Problem(422, f"object {object_id} was analysed without symmetry detection")
    ref = None if reference is None else parse_reference(reference)
    body = await read_limited(request, settings)
    limits = Limits(poses=settings.max_poses, decoded_bytes=settings.max_upload_bytes)
    # The pipeline needs the frame and the group alone (less to send to a pose process).
    out, out_type, count = await state.converter.run(kind, body, report.pose_frame, operation, frame, ref, limits)
    telemetry.poses.labels(operation).inc(count)
    if len(out) <= STREAM_CHUNK:
        return Response(bytes(out), media_type=out_type)

    async def slices() -> AsyncIterator[memoryview]:
        # A large answer goes out a slice at a time, so the event loop serves
        # other requests between slices instead of copying it in one go.
        view = memoryview(out)  # slices of it, never copies
        for start in range(0, len(view), STREAM_CHUNK):
            yield view[start:start + STREAM_CHUNK]

    return StreamingResponse(slices(), media_type=out_type, headers={"Content-Length": str(len(out))})


@router.post("/to-principal", operation_id="poses_to_principal", responses=POSE_RESPONSES,
             openapi_extra=poses_body(reference=False))
async def poses_to_principal(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep) -> Response:
    """Model-frame poses into the PA frame: ``R V``, ``t + R c``."""
    return await _handle("to-principal", object_id, request, settings, telemetry)


@router.post("/to-original", operation_id="poses_to_original", responses=POSE_RESPONSES,
             openapi_extra=poses_body(reference=False))
async def poses_to_original(object_id: ObjectId, request: Request, settings: SettingsDep,
                            telemetry: TelemetryDep) -> Response:
    """PA-frame poses back into the model frame: ``R_pa Vᵀ``, ``t_pa − R c``."""
    return await _handle("to-original", object_id, request, settings, telemetry)


@router.post("/canonicalize", operation_id="poses_canonicalize", responses=POSE_RESPONSES,
             openapi_extra=poses_body(reference=True))
async def poses_canonicalize(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep, frame: Frame = Frame[FRAMES[0]],
                             reference: Reference = None) -> Response:
    """Model-frame labels to canonical labels (PA frame, or ``frame=model``), with the
    applied symmetry (``sym_index`` into ``symmetry.discrete``, ``sym_angle_deg``)."""
    return await _handle("canonicalize", object_id, request, settings, telemetry, frame.value, reference)


@router.post("/errors", operation_id="poses_errors", responses=ERRORS_RESPONSES, openapi_extra=ERRORS_BODY)
async def poses_errors(object_id: ObjectId, request: Request, settings: SettingsDep, analyzer: AnalyzerDep,
                       telemetry: TelemetryDep) -> Response:
    """MSSD (mm) and MSPD (px) of each estimate (``R``, ``t``) against its ground truth
    (``cam_R_m2c``, ``cam_t_m2c``; the camera ``cam_K`` for MSPD), minimised over the object's
    symmetries (a continuous one exactly), on the object's vertices: the table with ``mssd``
    and ``mspd`` added."""
    state = request.app.state
    report = await report_object(state, object_id)
    if media_type(request) != ARROW:
        raise Problem(415, f"pose errors are read from {ARROW}", supported_media_types=[ARROW])
    if report.symmetry is None:
        raise Problem(422, f"object {object_id} was analysed without symmetry detection")
    points = await state.cache.get(points_key(object_id))
    if points is None:
        raise Problem(409, f"object {object_id} has no stored vertices: it has more than {MAX_ERROR_POINTS}, or was "
                           "analysed before they were kept (upload the model again to store them)")
    body = await read_limited(request, settings)
    limits = Limits(poses=settings.max_poses, decoded_bytes=settings.max_upload_bytes)
    out, count = await analyzer.pose_errors(body, points, report.bop_symmetries(), limits)
    telemetry.poses.labels("errors").inc(count)
    return Response(bytes(out), media_type=ARROW)
