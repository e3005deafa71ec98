"""``/v1/objects/{id}/poses/...``: batch pose conversion, JSON, NPY or Arrow.

Every body is parsed, converted (:func:`pimech.labels.convert`, the one pose
pipeline) and serialised in a bounded thread pool, never on the event loop;
the pose-count limit is checked before anything is materialised: from the
NPY header, from the Arrow batches read so far, or from a count of the
rotation keys in a JSON body.
"""

from __future__ import annotations

import asyncio
import io
from enum import Enum
from typing import Any

import numpy as np
import orjson
from fastapi import APIRouter, Request, Response

from pimech.errors import GeometryError, PoseError
from pimech.labels import FRAMES, convert
from pimech.posefile import ROTATION_KEY, TRANSLATION_KEY, pose_arrays
from pimech.report import Report

from ..bodies import JSON, media_type, read_limited
from ..deps import ObjectId, SettingsDep, TelemetryDep, report_object
from ..docs import ARROW, NPY, POSE_RESPONSES, POSES_BODY
from ..problems import Problem

router = APIRouter(prefix="/v1/objects/{object_id}/poses", tags=["poses"])
POSE_TYPES = [JSON, NPY, ARROW]

Frame = Enum("Frame", {f: f for f in FRAMES}, type=str)  # type: ignore[misc]


def _json_body(body: bytes) -> Any:
    try:
        return orjson.loads(body)
    except orjson.JSONDecodeError:
        import json

        try:  # orjson refuses NaN/Infinity and nesting past 1024; the stdlib reads NaN, validation names it
            return json.loads(body)
        except RecursionError:
            raise Problem(400, "the body is nested too deeply") from None
        except (ValueError, UnicodeDecodeError):
            raise Problem(400, "body is not valid JSON") from None


def _convert(kind: str, body: bytes, report: Report, operation: str, frame: str, limit: int
             ) -> tuple[bytes, str, int]:
    """Parse, convert and serialise one pose body (runs in a worker thread)."""
    if kind == NPY:
        from pimech.io.clouds import npy_header

        try:
            shape, dtype, _ = npy_header(body, "poses")
        except GeometryError:
            raise Problem(400, "body is not a valid .npy array") from None
        if len(shape) != 2 or shape[1] != 12 or dtype.kind != "f":
            raise Problem(422, f"NPY poses must be float (N, 12) rows [R row-major, t], got {dtype} {shape}")
        if shape[0] > limit:
            raise Problem(413, f"{shape[0]} poses exceed the limit of {limit}", limit=limit)
        arr = np.load(io.BytesIO(body), allow_pickle=False).astype(np.float64, copy=False)
        out = convert(report, operation, arr[:, :9].reshape(-1, 3, 3), arr[:, 9:], frame=frame)
        buf = io.BytesIO()
        np.save(buf, out.table())
        return buf.getvalue(), NPY, len(arr)
    if kind == ARROW:
        from pimech import arrow

        try:
            table = arrow.read_stream(body, limit)
        except PoseError as exc:
            if exc.what.startswith("more than"):
                raise Problem(413, f"more than {limit} poses exceed the limit", limit=limit) from None
            raise
        rot, tra = arrow.poses_of(table)
        out = convert(report, operation, rot, tra, frame=frame)
        result = arrow.with_poses(table, out.rotation, out.translation, out.sym_index, out.sym_angle_deg)
        return arrow.write_stream(result), ARROW, table.num_rows
    count = body.count(f'"{ROTATION_KEY}"'.encode())
    if count > limit:  # refused before the parse
        raise Problem(413, f"{count} poses exceed the limit of {limit}", limit=limit)
    doc = _json_body(body)
    if not isinstance(doc, dict) or not isinstance(doc.get("poses"), list):
        raise Problem(422, 'body must be {"poses": [{"cam_R_m2c": [9], "cam_t_m2c": [3]}, ...]}')
    records = doc["poses"]
    if len(records) > limit:
        raise Problem(413, f"{len(records)} poses exceed the limit of {limit}", limit=limit)
    rot, tra = pose_arrays(records, "poses", check_booleans=b"true" in body or b"false" in body)
    out = convert(report, operation, rot, tra, frame=frame, reference=doc.get("reference"))
    # Rows of C-contiguous arrays: orjson writes them without Python floats.
    r_rows, t_rows = np.ascontiguousarray(out.rotation.reshape(-1, 9)), np.ascontiguousarray(out.translation)
    if out.sym_index is not None and out.sym_angle_deg is not None:
        idx, ang = out.sym_index.reshape(-1).tolist(), out.sym_angle_deg.reshape(-1).tolist()
        converted = [{**rec, ROTATION_KEY: rr, TRANSLATION_KEY: tt, "sym_index": k, "sym_angle_deg": a}
                     for rec, rr, tt, k, a in zip(records, r_rows, t_rows, idx, ang, strict=True)]
    else:
        converted = [{**rec, ROTATION_KEY: rr, TRANSLATION_KEY: tt}
                     for rec, rr, tt in zip(records, r_rows, t_rows, strict=True)]
    return orjson.dumps({"poses": converted}, option=orjson.OPT_SERIALIZE_NUMPY), JSON, len(records)


async def _handle(operation: str, object_id: str, request: Request, settings: Any, telemetry: Any,
                  frame: str = FRAMES[0]) -> Response:
    state = request.app.state
    report = await report_object(state, object_id)
    kind = media_type(request) or JSON
    if kind not in POSE_TYPES:
        raise Problem(415, f"poses must be one of {', '.join(POSE_TYPES)}", supported_media_types=POSE_TYPES)
    if operation == "canonicalize" and report.symmetry is None:
        raise Problem(422, f"object {object_id} was analysed without symmetry detection")
    body = await read_limited(request, settings.max_upload_bytes, settings.body_timeout_s)
    slots: asyncio.Semaphore = state.pose_slots
    if slots.locked():
        raise Problem(503, "every pose converter is busy; retry later",
                      headers={"Retry-After": str(settings.retry_after_s)})
    async with slots:
        out, out_type, count = await asyncio.to_thread(_convert, kind, body, report, operation, frame,
                                                       settings.max_poses)
    telemetry.poses.labels(operation).inc(count)
    return Response(out, media_type=out_type)


@router.post("/to-principal", operation_id="poses_to_principal", responses=POSE_RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_to_principal(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep) -> Response:
    """Model-frame poses into the PA frame: ``R V``, ``t + R c``."""
    return await _handle("to-principal", object_id, request, settings, telemetry)


@router.post("/to-original", operation_id="poses_to_original", responses=POSE_RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_to_original(object_id: ObjectId, request: Request, settings: SettingsDep,
                            telemetry: TelemetryDep) -> Response:
    """PA-frame poses back into the model frame: ``R_pa Vᵀ``, ``t_pa − R c``."""
    return await _handle("to-original", object_id, request, settings, telemetry)


@router.post("/canonicalize", operation_id="poses_canonicalize", responses=POSE_RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_canonicalize(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep, frame: Frame = Frame[FRAMES[0]]) -> Response:
    """Model-frame labels to canonical labels (PA frame, or ``frame=model``), with the
    applied symmetry (``sym_index`` into ``symmetry.discrete``, ``sym_angle_deg``)."""
    return await _handle("canonicalize", object_id, request, settings, telemetry, frame.value)
