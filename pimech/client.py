"""A Python client of the pimech service (``pip install 'pimech[client]'``).

>>> with Client("http://127.0.0.1:8000", token=os.environ.get("PIMECH_TOKEN")) as c:
...     report = c.upload("obj_000001.ply")
...     out = c.poses(report["object_id"], "canonicalize", rotations, translations)
...     out["cam_R_m2c"].shape, out["sym_index"].shape
((100000, 3, 3), (100000,))

Poses go both ways as Arrow IPC streams, read into numpy without a copy per
pose. Every pimech operation can be sent again safely (an upload is stored by
its content, a conversion changes nothing), so a request that met a
connection error is retried, and a 503 is retried after its ``Retry-After``,
all within one bounded wait. Every problem the service answers raises the
:class:`ProblemError` subclass of its status, carrying its status, title and
detail.
"""

from __future__ import annotations

import io
import json
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pyarrow as pa
from numpy.typing import ArrayLike, NDArray

from .io import LOADERS, gather
from .operations import OPERATIONS
from .poseio import ERROR_COLUMNS, ROTATION_KEY, SYM_ANGLE, SYM_INDEX, TRANSLATION_KEY

log = logging.getLogger("pimech.client")
ARROW_STREAM = "application/vnd.apache.arrow.stream"
NPY = "application/x-npy"


class ProblemError(Exception):
    """An RFC 9457 problem answered by the service."""

    def __init__(self, status: int, title: str, detail: str, body: Mapping[str, Any] | None = None) -> None:
        self.status, self.title, self.detail = status, title, detail
        self.body: dict[str, Any] = dict(body or {})
        self.request_id: str | None = self.body.get("request_id")
        super().__init__(f"{status} {title}: {detail}")


class BadRequest(ProblemError):
    """400: the body is malformed (not JSON, not Arrow, a multipart without its file)."""


class Unauthorized(ProblemError):
    """401: no token, or one the service does not know."""


class Forbidden(ProblemError):
    """403: a read token on an upload."""


class NotFound(ProblemError):
    """404: no such object (upload its model first)."""


class RequestTimeout(ProblemError):
    """408: the body stalled on its way."""


class TooLarge(ProblemError):
    """413: past the service's upload or pose limits (``body["limit"]``)."""


class UnsupportedMedia(ProblemError):
    """415: a model in a format the service does not read."""


class Unprocessable(ProblemError):
    """422: unusable geometry, options or poses (``body["index"]`` names the first bad pose)."""


class ServiceUnavailable(ProblemError):
    """503: still busy when the client's wait ran out."""


class ServiceUnreachable(ConnectionError):
    """No answer at all: every attempt met a connection error."""


PROBLEMS: dict[int, type[ProblemError]] = {400: BadRequest, 401: Unauthorized, 403: Forbidden, 404: NotFound,
                                          408: RequestTimeout, 413: TooLarge, 415: UnsupportedMedia,
                                          422: Unprocessable, 503: ServiceUnavailable}
#: A connection error worth another attempt (nothing was answered).
TRANSIENT = (httpx.ConnectError, httpx.RemoteProtocolError, httpx.ReadError, httpx.WriteError,
             httpx.ConnectTimeout, httpx.PoolTimeout)
#: Suffix -> the media type an upload of that format declares (from the loader table).
MODEL_TYPES = {name: fmt.media_types[0] for name, fmt in LOADERS.items() if fmt.media_types}


def problem_of(response: httpx.Response) -> ProblemError:
    """The exception of an error response (a problem body, or whatever a proxy answered)."""
    try:
        body = response.json()
    except ValueError:
        body = {}
    if not isinstance(body, dict):
        body = {}
    kind = PROBLEMS.get(response.status_code, ProblemError)
    return kind(response.status_code, str(body.get("title", response.reason_phrase)),
                str(body.get("detail", response.text[:200])), body)


def _npy(array: NDArray[Any]) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def model_body(model: Any, media_type: str | None = None) -> tuple[str, bytes, str]:
    """``(filename, bytes, media type)`` of a model: a path, bytes with a media type, a trimesh
    (anything with ``export``) or an ``(N, 3)`` array of points."""
    if isinstance(model, (str, os.PathLike)):
        path = Path(model)
        suffix = path.suffix.lower().lstrip(".")
        return path.name, path.read_bytes(), media_type or MODEL_TYPES.get(suffix, "application/octet-stream")
    if isinstance(model, (bytes, bytearray, memoryview)):
        if media_type is None:
            raise ValueError("model bytes need their media type (media_type='model/ply', ...)")
        suffix = next((s for s, m in MODEL_TYPES.items() if m == media_type), "bin")
        return f"model.{suffix}", bytes(model), media_type
    if hasattr(model, "export"):  # a trimesh Trimesh or PointCloud
        return "model.ply", model.export(file_type="ply"), "model/ply"
    points = np.asarray(model, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"an array model must be (N, 3) points, got shape {points.shape}")
    return "points.npy", _npy(points), NPY


def poses_stream(rotations: ArrayLike, translations: ArrayLike) -> bytes:
    """An Arrow IPC stream of ``cam_R_m2c`` (9 float64) and ``cam_t_m2c`` (3 float64) per pose."""
    r, t = _fixed(rotations, 9), _fixed(translations, 3)
    if len(r) != len(t):
        raise ValueError(f"{len(r)} rotations but {len(t)} translations")
    return _stream_bytes(pa.table({ROTATION_KEY: r, TRANSLATION_KEY: t}))


def _stream_bytes(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def _fixed(values: ArrayLike, width: int, rows: int | None = None) -> pa.FixedSizeListArray:
    """A column of ``width`` float64 per row (``rows``: one value broadcast to that many)."""
    flat = np.asarray(values, dtype=np.float64).reshape(-1, width)
    if rows is not None and len(flat) == 1:
        flat = np.broadcast_to(flat, (rows, width))
    return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(flat).reshape(-1)), width)


def errors_stream(est_rotations: ArrayLike, est_translations: ArrayLike, gt_rotations: ArrayLike,
                  gt_translations: ArrayLike, camera: ArrayLike | None = None) -> bytes:
    """An Arrow IPC stream of ``R``, ``t`` (the estimates), ``cam_R_m2c``, ``cam_t_m2c`` (the
    ground truths) and, given a camera ((3, 3), or (N, 3, 3)), ``cam_K``."""
    columns = {ERROR_COLUMNS.rotation: _fixed(est_rotations, 9), ERROR_COLUMNS.translation: _fixed(est_translations, 3),
               ROTATION_KEY: _fixed(gt_rotations, 9), TRANSLATION_KEY: _fixed(gt_translations, 3)}
    rows = {len(c) for c in columns.values()}
    if len(rows) != 1:
        raise ValueError(f"estimates and ground truths differ in number: {sorted(rows)}")
    if camera is not None:
        columns[ERROR_COLUMNS.camera] = _fixed(camera, 9, rows.pop())
    return _stream_bytes(pa.table(columns))


def _column(table: pa.Table, name: str, width: int) -> NDArray[np.float64]:
    values = table.column(name).combine_chunks()
    flat = values.flatten() if width > 1 else values
    return flat.to_numpy(zero_copy_only=False).reshape((-1, width) if width > 1 else (-1,))


def poses_of(data: bytes) -> dict[str, NDArray[Any]]:
    """The arrays of an Arrow answer: ``cam_R_m2c`` (N, 3, 3), ``cam_t_m2c`` (N, 3), and the
    symmetry columns where there are some."""
    table = pa.ipc.open_stream(data).read_all()
    out: dict[str, NDArray[Any]] = {ROTATION_KEY: _column(table, ROTATION_KEY, 9).reshape(-1, 3, 3),
                                    TRANSLATION_KEY: _column(table, TRANSLATION_KEY, 3)}
    for name in (SYM_INDEX, SYM_ANGLE):
        if name in table.column_names:
            out[name] = table.column(name).to_numpy()
    return out


class Client:
    """The service at ``base_url``.

    Parameters
    ----------
    base_url : str
        e.g. ``"http://127.0.0.1:8000"``.
    token : str, optional
        A token of the service's tokens file, sent as ``Authorization: Bearer``.
    timeout : float
        Seconds one request may take (an upload's analysis included).
    max_wait_s : float
        Seconds all retries of one call may wait together (503s and connection errors).
    attempts : int
        Tries of one call on connection errors.
    """

    def __init__(self, base_url: str, token: str | None = None, timeout: float = 120.0, max_wait_s: float = 60.0,
                 attempts: int = 4) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout)
        self.max_wait_s, self.attempts = max_wait_s, attempts

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """One call, retried; the answer of a success, or the problem raised."""
        waited, failures = 0.0, 0
        while True:
            try:
                response = self.http.request(method, path, **kwargs)
            except TRANSIENT as exc:
                failures += 1
                pause = min(0.25 * 2 ** (failures - 1), 5.0)
                if failures >= self.attempts or waited + pause > self.max_wait_s:
                    raise ServiceUnreachable(f"{method} {path}: no answer after {failures} attempts ({exc})") \
                        from exc
                log.info("retrying %s %s after a connection error (%s)", method, path, type(exc).__name__)
            else:
                if response.status_code < 400:
                    return response
                pause = self._retry_after(response)
                if response.status_code != 503 or waited + pause > self.max_wait_s:
                    raise problem_of(response)
                log.info("retrying %s %s in %.3g s: the service is busy (503)", method, path, pause)
            time.sleep(pause)
            waited += pause

    @staticmethod
    def _retry_after(response: httpx.Response) -> float:
        value = response.headers.get("retry-after", "1")
        return float(value) if value.isdigit() else 1.0

    def upload(self, model: Any, symmetries: Mapping[str, Any] | None = None, *, media_type: str | None = None,
               assets: Mapping[str, bytes] | None = None, **options: Any) -> dict[str, Any]:
        """Upload a model (analysed once, cached) and return its report.

        ``symmetries`` is a BOP ``models_info.json`` entry that replaces
        detection; ``assets`` the files the model refers to, by the name it
        uses (an OBJ's MTL and textures; for a model file, those beside it
        are sent unless given); ``options`` are analysis options
        (``tolerance=0.01``, ``convention="geometry"``).
        """
        name, data, kind = model_body(model, media_type)
        if assets is None and isinstance(model, (str, os.PathLike)):
            assets = gather(data, Path(model).suffix.lower().lstrip("."), Path(model).parent)
        params = {k: (str(v).lower() if isinstance(v, bool) else v) for k, v in options.items()}
        if symmetries is None and not assets:
            response = self.request("POST", "/v1/objects", content=data, params=params,
                                    headers={"Content-Type": kind})
        else:
            files: list[tuple[str, tuple[str | None, bytes | str, str]]] = [("file", (name, data, kind))]
            if symmetries is not None:
                files.append(("symmetries", (None, json.dumps(symmetries), "application/json")))
            files += [("asset", (n, b, "application/octet-stream")) for n, b in (assets or {}).items()]
            response = self.request("POST", "/v1/objects", files=files, params=params)
        result: dict[str, Any] = response.json()
        return result

    def report(self, object_id: str) -> dict[str, Any]:
        result: dict[str, Any] = self.request("GET", f"/v1/objects/{object_id}").json()
        return result

    def bop_entry(self, object_id: str) -> dict[str, Any]:
        """The object's ``models_info.json`` entry (model frame)."""
        result: dict[str, Any] = self.request("GET", f"/v1/objects/{object_id}/bop").json()
        return result

    def errors(self, object_id: str, est_rotations: ArrayLike, est_translations: ArrayLike,
               gt_rotations: ArrayLike, gt_translations: ArrayLike,
               camera: ArrayLike | None = None) -> dict[str, NDArray[np.float64]]:
        """MSSD (mm) of each estimate ``(N, 3, 3)``, ``(N, 3)`` against its ground truth, and
        with a ``camera`` K ((3, 3) for all, or (N, 3, 3)) MSPD (px), minimised over the object's
        symmetries, on its vertices.

        Returns ``mssd`` ``(N,)`` and, with a camera, ``mspd`` ``(N,)``.
        """
        response = self.request("POST", f"/v1/objects/{object_id}/poses/errors",
                                content=errors_stream(est_rotations, est_translations, gt_rotations,
                                                      gt_translations, camera),
                                headers={"Content-Type": ARROW_STREAM, "Accept": ARROW_STREAM})
        table = pa.ipc.open_stream(response.content).read_all()
        return {name: table.column(name).to_numpy() for name in (ERROR_COLUMNS.mssd, ERROR_COLUMNS.mspd)
                if name in table.column_names}

    def poses(self, object_id: str, operation: str, rotations: ArrayLike, translations: ArrayLike,
              reference: ArrayLike | None = None, frame: str | None = None) -> dict[str, NDArray[Any]]:
        """Convert ``(N, 3, 3)`` rotations and ``(N, 3)`` translations with ``operation``
        (``to-principal``, ``to-original`` or ``canonicalize``).

        Returns ``cam_R_m2c`` ``(N, 3, 3)`` and ``cam_t_m2c`` ``(N, 3)``, and for
        ``canonicalize`` ``sym_index`` ``(N,)`` and ``sym_angle_deg`` ``(N,)``.
        ``reference`` (``R_ref``) and ``frame`` are canonicalize's.
        """
        if operation not in OPERATIONS:
            raise ValueError(f"operation must be one of {', '.join(OPERATIONS)}, got {operation!r}")
        params: dict[str, str] = {}
        if reference is not None:
            params["reference"] = ",".join(repr(float(x)) for x in np.asarray(reference, dtype=np.float64).ravel())
        if frame is not None:
            params["frame"] = frame
        response = self.request("POST", f"/v1/objects/{object_id}/poses/{operation}", params=params,
                                content=poses_stream(rotations, translations),
                                headers={"Content-Type": ARROW_STREAM, "Accept": ARROW_STREAM})
        return poses_of(response.content)
