"""``/v1/objects/{id}/poses/...``: batch pose conversion, JSON or NPY."""

from __future__ import annotations

import io
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
import orjson
from fastapi import APIRouter, Request, Response

from pimech import poses as pose_math
from pimech.canonical import canonicalize
from pimech.errors import PimechError

from ..bodies import media_type, read_limited
from ..deps import SettingsDep, TelemetryDep
from ..problems import Problem, from_pimech_error
from .objects import PROBLEM_RESPONSES, ObjectId, cached_report

router = APIRouter(prefix="/v1/objects/{object_id}/poses", tags=["poses"])

NPY = "application/x-npy"


class Frame(str, Enum):
    principal = "principal"
    model = "model"


@dataclass(frozen=True)
class ObjectFrame:
    rotation: np.ndarray
    centroid: np.ndarray
    discrete: list[np.ndarray] | None
    continuous: list[np.ndarray]


def object_frame(request: Request, object_id: str) -> ObjectFrame:
    frames = request.app.state.frames
    frame = frames.get(object_id)
    if frame is None:
        report = orjson.loads(cached_report(request.app.state, object_id))
        sym = report.get("symmetry")
        frame = ObjectFrame(np.asarray(report["rotation"], float), np.asarray(report["centroid"], float),
                            None if sym is None else [np.asarray(s, float) for s in sym["discrete"]],
                            [] if sym is None else [np.asarray(a, float) for a in sym["continuous_axes"]])
        frames.put(object_id, frame)
    return frame


def _json_poses(doc: Any, limit: int) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray]:
    if not isinstance(doc, dict) or not isinstance(doc.get("poses"), list):
        raise Problem(422, 'body must be {"poses": [{"cam_R_m2c": [9], "cam_t_m2c": [3]}, ...]}')
    records = doc["poses"]
    if len(records) > limit:
        raise Problem(413, f"{len(records)} poses exceed the limit of {limit}", limit=limit)
    try:
        rot = np.array([r["cam_R_m2c"] for r in records], dtype=np.float64).reshape(len(records), 9)
        tra = np.array([r["cam_t_m2c"] for r in records], dtype=np.float64).reshape(len(records), 3)
    except (TypeError, ValueError, KeyError):
        for i, r in enumerate(records):  # find the first bad record for the message
            try:
                np.asarray(r["cam_R_m2c"], dtype=np.float64).reshape(9)
                np.asarray(r["cam_t_m2c"], dtype=np.float64).reshape(3)
            except (TypeError, ValueError, KeyError):
                raise Problem(422, f"poses[{i}]: needs cam_R_m2c (9 numbers) and cam_t_m2c (3 numbers)",
                              index=i) from None
        raise Problem(422, "poses are malformed") from None
    return records, rot.reshape(-1, 3, 3), tra


def _npy_poses(body: bytes, limit: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        arr = np.load(io.BytesIO(body), allow_pickle=False)
    except (ValueError, OSError, EOFError):
        raise Problem(400, "body is not a valid .npy array") from None
    if arr.ndim != 2 or arr.shape[1] != 12 or not np.issubdtype(arr.dtype, np.floating):
        raise Problem(422, f"NPY poses must be float (N, 12) rows [R row-major, t], got {arr.dtype} "
                           f"{arr.shape}")
    if arr.shape[0] > limit:
        raise Problem(413, f"{arr.shape[0]} poses exceed the limit of {limit}", limit=limit)
    arr = arr.astype(np.float64, copy=False)
    return arr[:, :9].reshape(-1, 3, 3), arr[:, 9:]


async def _convert(operation: str, object_id: str, request: Request, settings: Any,
                   telemetry: Any, frame: Frame = Frame.principal) -> Response:
    body = await read_limited(request, settings.max_upload_bytes)
    obj = object_frame(request, object_id)
    binary = media_type(request) == NPY
    reference = None
    if binary:
        records = None
        rot, tra = _npy_poses(body, settings.max_poses)
    else:
        if media_type(request) not in ("application/json", ""):
            raise Problem(415, f"poses must be application/json or {NPY}",
                          supported_media_types=["application/json", NPY])
        try:
            doc = orjson.loads(body)
        except orjson.JSONDecodeError:
            try:  # orjson refuses NaN/Infinity; the stdlib reads them, validation then names the pose
                import json

                doc = json.loads(body)
            except (ValueError, UnicodeDecodeError):
                raise Problem(400, "body is not valid JSON") from None
        records, rot, tra = _json_poses(doc, settings.max_poses)
        reference = doc.get("reference")
    extra_cols: list[np.ndarray] = []
    try:
        if operation == "to-principal":
            r, t = pose_math.to_principal(rot, tra, obj.rotation, obj.centroid)
        elif operation == "to-original":
            r, t = pose_math.to_original(rot, tra, obj.rotation, obj.centroid)
        else:
            if obj.discrete is None:
                raise Problem(422, f"object {object_id} was analysed without symmetry detection")
            r_pa, t = pose_math.to_principal(rot, tra, obj.rotation, obj.centroid)
            if reference is not None:
                reference = np.asarray(reference, dtype=np.float64).reshape(3, 3)
            result = canonicalize(r_pa, obj.discrete, obj.continuous, reference, validate=False)
            r = result.rotation
            if frame == Frame.model:
                r, t = pose_math.to_original(r, t, obj.rotation, obj.centroid)
            extra_cols = [result.index.astype(np.float64), np.degrees(result.angle)]
    except PimechError as exc:
        raise from_pimech_error(exc) from None
    except ValueError:
        raise Problem(422, "reference must be 9 numbers (a rotation, row-major)") from None
    telemetry.poses.labels(operation).inc(len(rot))
    if binary:
        out = np.column_stack([r.reshape(-1, 9), t, *extra_cols])
        buf = io.BytesIO()
        np.save(buf, out)
        return Response(buf.getvalue(), media_type=NPY)
    assert records is not None
    # Rows of C-contiguous arrays: orjson writes them without Python floats.
    r_rows, t_rows = np.ascontiguousarray(r.reshape(-1, 9)), np.ascontiguousarray(t)
    if extra_cols:
        idx_list, ang_list = extra_cols[0].astype(int).tolist(), extra_cols[1].tolist()
        out_records = [{**rec, "cam_R_m2c": rr, "cam_t_m2c": tt, "sym_index": k, "sym_angle_deg": a}
                       for rec, rr, tt, k, a in zip(records, r_rows, t_rows, idx_list, ang_list,
                                                    strict=True)]
    else:
        out_records = [{**rec, "cam_R_m2c": rr, "cam_t_m2c": tt}
                       for rec, rr, tt in zip(records, r_rows, t_rows, strict=True)]
    return Response(orjson.dumps({"poses": out_records}, option=orjson.OPT_SERIALIZE_NUMPY),
                    media_type="application/json")


def _numbers(n: int) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}


POSE_RECORD = {"type": "object", "required": ["cam_R_m2c", "cam_t_m2c"],
               "properties": {"cam_R_m2c": _numbers(9), "cam_t_m2c": _numbers(3)}}
POSES_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": {
                "type": "object", "required": ["poses"],
                "properties": {"poses": {"type": "array", "items": POSE_RECORD},
                               "reference": _numbers(9)}}},
            NPY: {"schema": {"type": "string", "format": "binary",
                             "description": "float (N, 12): R row-major then t; canonicalize answers "
                                            "(N, 14) with the symmetry index and angle (deg)"}},
        },
    }
}
RESPONSES = {200: {"content": {NPY: {}}}, **PROBLEM_RESPONSES}


@router.post("/to-principal", operation_id="poses_to_principal", responses=RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_to_principal(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep) -> Response:
    """Model-frame poses into the PA frame: ``R V``, ``t + R c``."""
    return await _convert("to-principal", object_id, request, settings, telemetry)


@router.post("/to-original", operation_id="poses_to_original", responses=RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_to_original(object_id: ObjectId, request: Request, settings: SettingsDep,
                            telemetry: TelemetryDep) -> Response:
    """PA-frame poses back into the model frame: ``R_pa Vᵀ``, ``t_pa − R c``."""
    return await _convert("to-original", object_id, request, settings, telemetry)


@router.post("/canonicalize", operation_id="poses_canonicalize", responses=RESPONSES,
             openapi_extra=POSES_BODY)
async def poses_canonicalize(object_id: ObjectId, request: Request, settings: SettingsDep,
                             telemetry: TelemetryDep,
                             frame: Frame = Frame.principal) -> Response:
    """Model-frame labels to canonical labels (PA frame, or ``frame=model``), with the
    applied symmetry (``sym_index`` into ``symmetry.discrete``, ``sym_angle_deg``)."""
    return await _convert("canonicalize", object_id, request, settings, telemetry, frame)
