"""Reading request bodies within their limits, and telling the upload forms apart."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

import msgspec
from fastapi import Request

from pimech.io import FORMATS, LOADERS, MEDIA_TYPES
from pimech.io.assets import MAX_ASSETS, clean_name

from ..tasks import Upload
from .problems import BodiesBusy, Problem

#: Media types that carry a file of any format (``?format=`` or a multipart filename says which).
GENERIC_TYPES = ("application/octet-stream", "text/plain")
JSON = "application/json"
MULTIPART = "multipart/form-data"
#: Every media type an upload may declare (from the loader table).
UPLOAD_TYPES = sorted({*MEDIA_TYPES, *GENERIC_TYPES, JSON, MULTIPART})
#: The parts of a multipart upload: the model, and optionally its given symmetries and the files it
#: refers to (one ``asset`` part each, named by its filename).
UPLOAD_PARTS = ("file", "symmetries", "asset")
MAX_PARTS = 2 + MAX_ASSETS


def media_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


class BodyMemory:
    """The bytes held by request bodies still being received, across all requests.

    Buffers grow as bytes arrive (a declared ``Content-Length`` reserves
    nothing), and all of them together stay under ``limit``: past it a new
    chunk gets a 503, so idle or slow uploads cannot add up to the process's
    memory.
    """

    def __init__(self, limit: int, gauge: Any = None) -> None:
        self.limit, self.held, self.gauge = limit, 0, gauge

    def take(self, n: int) -> None:
        if self.held + n > self.limit:
            raise BodiesBusy()
        self._set(self.held + n)

    def give(self, n: int) -> None:
        self._set(self.held - n)

    def _set(self, held: int) -> None:
        self.held = held
        if self.gauge is not None:
            self.gauge.set(held)


async def read_limited(request: Request, settings: Any, limit: int | None = None) -> bytes:
    """The whole body, within its limits.

    413 as soon as it exceeds ``limit`` (default ``max_upload_bytes``); 408 when the client sends
    nothing for ``body_timeout_s`` or the whole body takes longer than
    ``body_deadline_s``; 503 when bodies being received hold the service's
    body memory. A client that leaves raises ``ClientDisconnect`` with the
    buffer already freed (a traceback would keep it alive until the cyclic GC).
    """
    limit = settings.max_upload_bytes if limit is None else limit
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise Problem(413, f"body of {declared} bytes exceeds the limit of {limit} bytes", limit=limit)
    memory: BodyMemory = request.app.state.body_memory
    # Chunks are kept as they come and joined once: a growing bytearray copies all it holds each
    # time it outgrows its allocation (about eight times the body in all).
    chunks: list[bytes] = []
    taken = 0
    loop = asyncio.get_running_loop()
    deadline = loop.time() + settings.body_deadline_s
    # One timer for the whole body, moved on as each chunk arrives (a wait_for per chunk would
    # make a task and a timer of its own for each, a few hundred per megabyte).
    wait, by_deadline = _next_wait(loop.time(), deadline, settings.body_timeout_s)
    try:
        async with asyncio.timeout_at(wait) as window:
            async for chunk in request.stream():
                if taken + len(chunk) > limit:
                    raise Problem(413, f"body exceeds the limit of {limit} bytes", limit=limit)
                memory.take(len(chunk))
                taken += len(chunk)
                chunks.append(chunk)
                wait, by_deadline = _next_wait(loop.time(), deadline, settings.body_timeout_s)
                window.reschedule(wait)
        return chunks[0] if len(chunks) == 1 else b"".join(chunks)
    except TimeoutError:
        raise Problem(408, f"the request body took longer than {settings.body_deadline_s:g} s" if by_deadline
                      else f"the request body stalled for {settings.body_timeout_s:g} s") from None
    finally:
        chunks.clear()  # freed now, whoever still holds the frame (a traceback does)
        memory.give(taken)


def _next_wait(now: float, deadline: float, timeout_s: float) -> tuple[float, bool]:
    """When the wait for the next chunk ends, and whether the whole body's deadline ends it (which
    limit bounded the wait decides the message, not the clock afterwards: the loop's timers may
    fire up to its clock resolution early)."""
    return min(now + timeout_s, deadline), deadline <= now + timeout_s


def check_format(fmt: str | None) -> str | None:
    """A declared ``?format=``: one of the loader table's, else 415."""
    if fmt is None:
        return None
    fmt = fmt.lower()
    if fmt not in LOADERS:
        raise Problem(415, f"unsupported format {fmt!r}; supported: {', '.join(FORMATS)}",
                      supported_formats=list(FORMATS))
    return fmt


@dataclass
class Part:
    name: str
    filename: str | None
    data: bytes


def parse_multipart(content_type: str, body: bytes) -> list[Part]:
    """The parts of a multipart body (runs in a thread: it is Python per byte run)."""
    from python_multipart.multipart import MultipartParser, parse_options_header

    _, params = parse_options_header(content_type.encode("latin-1"))
    boundary = params.get(b"boundary")
    if not boundary:
        raise Problem(400, "multipart body without a boundary")
    parts: list[Part] = []
    state: dict[str, Any] = {}

    def on_part_begin() -> None:
        state.update(headers={}, field=b"", value=b"", data=[])

    def on_header_field(data: bytes, start: int, end: int) -> None:
        state["field"] += data[start:end]

    def on_header_value(data: bytes, start: int, end: int) -> None:
        state["value"] += data[start:end]

    def on_header_end() -> None:
        state["headers"][state["field"].lower()] = state["value"]
        state["field"], state["value"] = b"", b""

    def on_part_data(data: bytes, start: int, end: int) -> None:
        state["data"].append(data[start:end])

    def on_part_end() -> None:
        if len(parts) >= MAX_PARTS:
            raise Problem(400, f"multipart body has more than {MAX_PARTS} parts")
        _, disp = parse_options_header(state["headers"].get(b"content-disposition", b""))
        name = disp.get(b"name", b"").decode("utf-8", "replace")
        filename = disp.get(b"filename")
        parts.append(Part(name, None if filename is None else filename.decode("utf-8", "replace"),
                          b"".join(state["data"])))

    callbacks: Any = {"on_part_begin": on_part_begin, "on_header_field": on_header_field,
                      "on_header_value": on_header_value, "on_header_end": on_header_end,
                      "on_part_data": on_part_data, "on_part_end": on_part_end}
    parser = MultipartParser(boundary, callbacks)
    try:
        parser.write(body)
        parser.finalize()
    except Problem:
        raise
    except Exception as exc:
        raise Problem(400, f"malformed multipart body ({str(exc)[:80]})") from None
    return parts


def _json_part(data: bytes, what: str) -> Any:
    try:
        return msgspec.json.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError):
        raise Problem(400, f"the {what} part is not valid JSON") from None


#: A symmetries part is one BOP entry: 240 transforms of 16 numbers fit in 100 KB.
MAX_SYMMETRIES_BYTES = 1 << 20


def _multipart_upload(content_type: str, body: bytes, fmt: str | None) -> Upload:
    """The ``file`` [+ ``symmetries``, + ``asset`` parts] of a multipart body (runs in a thread: parsing is
    Python per run)."""
    parts = parse_multipart(content_type, body)
    unknown = [p.name for p in parts if p.name not in UPLOAD_PARTS]
    if unknown:
        raise Problem(400, f"multipart body has a part {unknown[0][:40]!r}; an upload holds only "
                           f"{' and '.join(repr(n) for n in UPLOAD_PARTS)}")
    files = [p for p in parts if p.name == "file"]
    if len(files) != 1:
        raise Problem(400, f"multipart body needs exactly one part named 'file' (found {len(files)})")
    given = None
    sym = [p for p in parts if p.name == "symmetries"]
    if len(sym) > 1:
        raise Problem(400, "multipart body has more than one 'symmetries' part")
    if sym:
        if len(sym[0].data) > MAX_SYMMETRIES_BYTES:
            raise Problem(413, f"the symmetries part exceeds {MAX_SYMMETRIES_BYTES} bytes (one BOP entry is "
                               "far smaller)", limit=MAX_SYMMETRIES_BYTES)
        given = _json_part(sym[0].data, "symmetries")
    upload = files[0]
    assets = _assets([p for p in parts if p.name == "asset"])
    if fmt is None and upload.filename and "." in upload.filename:
        suffix = upload.filename.rsplit(".", 1)[-1].lower()
        fmt = suffix if suffix in LOADERS else None
    if fmt is None:
        raise Problem(415, "cannot tell the format of the 'file' part; pass ?format= or a filename "
                           f"with one of {', '.join(FORMATS)}", supported_formats=list(FORMATS))
    return Upload("file", upload.data, fmt, given, assets)


def _assets(parts: list[Part]) -> dict[str, bytes]:
    """The ``asset`` parts by their filenames (each a plain name inside the model's directory, once)."""
    out: dict[str, bytes] = {}
    for part in parts:
        name = clean_name(part.filename or "")
        if name is None:  # 422, as an unusable file: the body itself is well formed
            raise Problem(422, f"an 'asset' part needs a filename inside the model's directory, got "
                               f"{(part.filename or '')[:60]!r}")
        if name in out:
            raise Problem(422, f"two 'asset' parts are named {name[:60]!r}")
        out[name] = part.data
    return out


async def model_upload(request: Request, body: bytes, fmt: str | None) -> Upload:
    """The upload in any accepted form (raw body, multipart ``file`` [+ ``symmetries``], JSON points)."""
    kind = media_type(request)
    fmt = check_format(fmt)
    if kind == MULTIPART:
        return await asyncio.to_thread(_multipart_upload, request.headers["content-type"], body, fmt)
    if kind == JSON:
        return Upload("points", body)
    if kind in MEDIA_TYPES or kind in GENERIC_TYPES:
        declared = fmt or MEDIA_TYPES.get(kind)
        if declared is None:
            raise Problem(415, f"{kind} needs ?format= (one of {', '.join(FORMATS)})",
                          supported_formats=list(FORMATS))
        return Upload("file", body, declared)
    raise Problem(415, f"unsupported media type {kind or '(none)'!r}", supported_media_types=UPLOAD_TYPES,
                  supported_formats=list(FORMATS))
