"""OpenAPI fragments the routes share: bodies and error responses."""

from __future__ import annotations

from typing import Any

from pimech.io import FORMATS, MEDIA_TYPES
from pimech.poseio import POSE_FORMATS

BINARY = {"schema": {"type": "string", "format": "binary"}}
NPY = POSE_FORMATS["npy"].media_type
ARROW = POSE_FORMATS["arrow-stream"].media_type


def numbers(n: int) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}


BOP_SYMMETRIES = {
    "type": "object",
    "description": "A BOP models_info.json entry (model units and frame): given symmetries replace detection.",
    "properties": {"symmetries_discrete": {"type": "array", "items": numbers(16)},
                   "symmetries_continuous": {"type": "array", "items": {
                       "type": "object", "required": ["axis"],
                       "properties": {"axis": numbers(3), "offset": numbers(3)}}}},
}

UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": "A model file as the raw body with its media type (or application/octet-stream and "
                       f"?format=, one of {', '.join(FORMATS)}), a multipart field 'file' (and optionally "
                       "'symmetries', a BOP entry as JSON), or JSON {\"points\": [[x, y, z], ...], "
                       "\"symmetries\": {...}}.",
        "content": {
            **{m: BINARY for m in sorted(MEDIA_TYPES)},
            "application/octet-stream": BINARY,
            "multipart/form-data": {"schema": {"type": "object", "required": ["file"], "properties": {
                "file": {"type": "string", "format": "binary"},
                "symmetries": {"type": "string", "description": "JSON: a BOP models_info.json entry"}}}},
            "application/json": {"schema": {"type": "object", "required": ["points"], "properties": {
                "points": {"type": "array", "items": numbers(3)}, "symmetries": BOP_SYMMETRIES}}},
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

POSE_RECORD = {"type": "object", "required": ["cam_R_m2c", "cam_t_m2c"],
               "properties": {"cam_R_m2c": numbers(9), "cam_t_m2c": numbers(3)}}
POSES_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": {
                "type": "object", "required": ["poses"],
                "properties": {"poses": {"type": "array", "items": POSE_RECORD}, "reference": numbers(9)}}},
            NPY: {"schema": {"type": "string", "format": "binary",
                             "description": "float (N, 12): R row-major then t; canonicalize answers "
                                            "(N, 14) with the symmetry index and angle (deg)"}},
            ARROW: {"schema": {"type": "string", "format": "binary",
                               "description": "Arrow IPC stream: cam_R_m2c (fixed-size list of 9 float64), "
                                              "cam_t_m2c (3 float64) and any other columns, kept; "
                                              "canonicalize adds sym_index and sym_angle_deg"}},
        },
    }
}
POSE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {"application/json": {}, NPY: {}, ARROW: {}}}, **PROBLEM_RESPONSES, **AUTH_RESPONSES}
