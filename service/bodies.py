"""Reading request bodies within the size limit, and the upload forms."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import Request

from pimech.io import FORMATS

from .problems import Problem

#: Media types of model uploads and the format each declares.
MEDIA_FORMATS: dict[str, str | None] = {
    "model/ply": "ply", "application/ply": "ply", "model/obj": "obj", "model/stl": "stl",
    "model/x.stl-binary": "stl", "model/x.stl-ascii": "stl", "model/gltf-binary": "glb",
    "model/gltf+json": "gltf", "model/x-off": "off", "application/x-npy": "npy",
    "application/octet-stream": None, "text/plain": None,
}


def media_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


async def read_limited(request: Request, limit: int) -> bytes:
    """The whole body, refused with 413 as soon as it exceeds ``limit`` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise Problem(413, f"body of {declared} bytes exceeds the limit of {limit} bytes", limit=limit)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise Problem(413, f"body exceeds the limit of {limit} bytes", limit=limit)
        chunks.append(chunk)
    return b"".join(chunks)


async def model_upload(request: Request, body: bytes, fmt: str | None) -> tuple[Any, str | None, str]:
    """``(bytes or (n, 3) points, format, name)`` from any accepted upload form."""
    kind = media_type(request)
    if kind == "multipart/form-data":
        from starlette.formparsers import MultiPartException, MultiPartParser

        async def stream():  # the body is already read (within the limit)
            yield body

        try:
            form = await MultiPartParser(request.headers, stream()).parse()
        except MultiPartException as exc:
            raise Problem(400, f"malformed multipart body: {exc.message}") from None
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise Problem(400, "multipart body needs a file field named 'file'")
        data = await upload.read()
        name = upload.filename or "upload"
        suffix = name.rsplit(".", 1)[-1].lower() if "." in name else None
        return data, fmt or (suffix if suffix in FORMATS else None), name
    if kind == "application/json":
        import json

        try:
            doc = json.loads(body)
        except (ValueError, UnicodeDecodeError):
            raise Problem(400, "body is not valid JSON") from None
        if not isinstance(doc, dict) or "points" not in doc:
            raise Problem(422, 'JSON upload must be {"points": [[x, y, z], ...]}')
        try:
            points = np.asarray(doc["points"], dtype=np.float64)
        except (TypeError, ValueError):
            raise Problem(422, "points must be a list of [x, y, z] numbers") from None
        return points, None, "<points>"
    if kind in MEDIA_FORMATS:
        declared = MEDIA_FORMATS[kind]
        if fmt is None and declared is None:
            raise Problem(415, f"{kind} needs ?format= (one of {', '.join(FORMATS)})",
                          supported_formats=list(FORMATS))
        return body, fmt or declared, "<upload>"
    raise Problem(415, f"unsupported media type {kind or '(none)'!r}",
                  supported_media_types=sorted(MEDIA_FORMATS) + ["multipart/form-data",
                                                                 "application/json"],
                  supported_formats=list(FORMATS))
