"""OpenAPI fragments the routes share: bodies and error responses."""

from __future__ import annotations

from typing import Any

from pimech import thresholds
from pimech.geometry import MAX_VERTICES, MIN_POINTS
from pimech.io import FORMATS, MEDIA_TYPES
from pimech.io.assets import MAX_ASSETS
from pimech.poseio import ERROR_COLUMNS, POSE_FORMATS, ROTATION_KEY, TRANSLATION_KEY
from pimech.symmetry.given import MAX_CONTINUOUS, MAX_COORDINATE

BINARY = {"schema": {"type": "string", "format": "binary"}}
NPY = POSE_FORMATS["npy"].media_type
ARROW = POSE_FORMATS["arrow-stream"].media_type


def numbers(n: int, bound: float | None = None) -> dict[str, Any]:
    """``n`` JSON numbers (never booleans or strings: the parsers refuse both), within ``±bound``."""
    item: dict[str, Any] = {"type": "number"}
    if bound is not None:
        item.update(minimum=-bound, maximum=bound)
    return {"type": "array", "items": item, "minItems": n, "maxItems": n}


def flat_or_rows(rows: int, cols: int, bound: float | None = None) -> dict[str, Any]:
    """A ``rows × cols`` matrix, row-major: flat, or as a list of rows (both are read)."""
    nested = {"type": "array", "items": numbers(cols, bound), "minItems": rows, "maxItems": rows}
    return {"oneOf": [numbers(rows * cols, bound), nested]}


BOP_SYMMETRIES = {
    "type": "object",
    "description": "A BOP models_info.json entry (model units and frame): given symmetries replace detection. "
                   "Keys of other tools are ignored (and named in Pimech-Warning); a misspelt key is refused.",
    "properties": {
        "symmetries_discrete": {"type": "array", "maxItems": thresholds.given_max_order,
                                "items": flat_or_rows(4, 4, MAX_COORDINATE),
                                "description": "4x4 rigid transforms, row-major (a proper rotation, last row "
                                               "0 0 0 1)"},
        "symmetries_continuous": {"type": "array", "maxItems": MAX_CONTINUOUS, "items": {
            "type": "object", "required": ["axis"],
            "properties": {"axis": numbers(3, MAX_COORDINATE), "offset": numbers(3, MAX_COORDINATE)}}}},
}

UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": "A model file as the raw body with its media type (or application/octet-stream and "
                       f"?format=, one of {', '.join(FORMATS)}), a multipart field 'file' (and optionally "
                       "'symmetries', a BOP entry as JSON, and 'asset' parts: the files the model refers to, "
                       "an OBJ's MTL and textures, a PLY's TextureFile, each named by its filename as the "
                       "model names it), or JSON {\"points\": [[x, y, z], ...], "
                       "\"symmetries\": {...}}. A file's format and geometry cannot be written as a schema: "
                       "an unreadable file is 415, an unusable one (fewer than 4 distinct points, all on a "
                       "line) 422.",
        "content": {
            **{m: BINARY for m in sorted(MEDIA_TYPES)},
            "application/octet-stream": BINARY,
            "multipart/form-data": {
                "schema": {"type": "object", "required": ["file"], "additionalProperties": False, "properties": {
                    "file": {"type": "string", "format": "binary"}, "symmetries": BOP_SYMMETRIES,
                    "asset": {"type": "array", "maxItems": MAX_ASSETS,
                              "items": {"type": "string", "format": "binary"}}}},
                "encoding": {"symmetries": {"contentType": "application/json"},
                             "asset": {"contentType": "application/octet-stream"}}},
            "application/json": {"schema": {"type": "object", "required": ["points"], "properties": {
                "points": {"type": "array", "items": numbers(3), "minItems": MIN_POINTS, "maxItems": MAX_VERTICES},
                "symmetries": BOP_SYMMETRIES}}},
        },
    }
}

PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"description": text, "content": {"application/problem+json": {}}}
    for code, text in ((400, "Malformed request"), (404, "Unknown object"), (408, "Request body stalled"),
                       (413, "Too large"), (415, "Unsupported media type or format"),
                       (422, "Unusable geometry, options or poses, or the analysis budget exceeded"),
                       (503, "Busy: the analysis queue is full, a worker is restarting, or the cache is "
                             "unavailable"))
}

CHALLENGE = {"WWW-Authenticate": {"description": "Bearer challenge (RFC 6750)", "schema": {"type": "string"}}}
#: What ``/v1`` answers when the service runs with tokens (``--tokens-file``).
AUTH_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"description": "No token, or one the service does not know (only with --tokens-file)",
          "content": {"application/problem+json": {}},
          "headers": CHALLENGE},
}
WRITE_RESPONSES: dict[int | str, dict[str, Any]] = {
    **AUTH_RESPONSES,
    403: {"description": "A read token, or a page session writing from another site (only with --tokens-file)",
          "content": {"application/problem+json": {}},
          "headers": CHALLENGE},
}

INT64 = {"type": "integer", "minimum": -(1 << 63), "maximum": (1 << 63) - 1}
POSE_RECORD = {"type": "object", "required": [ROTATION_KEY, TRANSLATION_KEY],
               "description": "a BOP pose record; its other members are written back as they came",
               "properties": {ROTATION_KEY: flat_or_rows(3, 3), TRANSLATION_KEY: flat_or_rows(3, 1),
                              "obj_id": INT64}}
RECORDS = {"type": "array", "items": POSE_RECORD}


def poses_json(reference: bool) -> dict[str, Any]:
    """A JSON pose body: a list of records, a scene_gt.json mapping, or ``{"poses": [...]}`` (with
    canonicalize's ``reference``)."""
    members: dict[str, Any] = {"poses": RECORDS}
    if reference:
        members["reference"] = {**flat_or_rows(3, 3), "description": "R_ref (default identity)"}
    body = {"type": "object", "required": ["poses"], "properties": members, "additionalProperties": False}
    scene = {"type": "object", "propertyNames": {"not": {"const": "poses"}}, "additionalProperties": RECORDS,
             "description": "scene_gt.json: image id -> records"}
    return {"anyOf": [RECORDS, body, scene],
            "description": "Records naming more than one obj_id, and rotations that are not proper rotations, "
                           "are refused (422): no schema says so."}


def poses_body(reference: bool) -> dict[str, Any]:
    return {"requestBody": {"required": True, "content": {
        "application/json": {"schema": poses_json(reference)},
        NPY: {"schema": {"type": "string", "format": "binary",
                         "description": "float (N, 12): R row-major then t; canonicalize answers "
                                        "(N, 14) with the symmetry index and angle (deg)"}},
        ARROW: {"schema": {"type": "string", "format": "binary",
                           "description": "Arrow IPC stream: cam_R_m2c (fixed-size list of 9 float64), "
                                          "cam_t_m2c (3 float64) and any other columns, kept; "
                                          "canonicalize adds sym_index and sym_angle_deg"}},
    }}}


POSE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {"application/json": {}, NPY: {}, ARROW: {}}}, **PROBLEM_RESPONSES, **AUTH_RESPONSES}


ERRORS_BODY = {"requestBody": {"required": True, "content": {
    ARROW: {"schema": {"type": "string", "format": "binary",
                       "description": f"Arrow IPC stream, one row per (estimate, ground truth): the ground truth in "
                                      f"{ROTATION_KEY} (fixed-size list of 9 float64, row-major) and "
                                      f"{TRANSLATION_KEY} (3), the estimate in {ERROR_COLUMNS.rotation} (9) and "
                                      f"{ERROR_COLUMNS.translation} (3), for MSPD the camera in "
                                      f"{ERROR_COLUMNS.camera} (9), and any other columns, kept; the answer adds "
                                      f"{ERROR_COLUMNS.mssd} (mm) and, with a camera, {ERROR_COLUMNS.mspd} (px)"}},
}}}
ERRORS_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {ARROW: {}}}, **PROBLEM_RESPONSES, **AUTH_RESPONSES,
    409: {"description": "The object's vertices are not stored (too many, or analysed before they were kept: "
                         "upload it again)", "content": {"application/problem+json": {}}}}
