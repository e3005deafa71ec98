"""RFC 9457 problem details for every error the service returns.

Each failure of the layers below maps to one status here (and only here):
bad input 400/413/415/422, an unknown object 404, a busy or broken backend
503 with ``Retry-After``. Anything unexpected becomes a 500 problem with an
opaque ``error_id`` that is logged with its traceback — never a plain-text
500 and never a reset connection.
"""

from __future__ import annotations

import logging
import uuid
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect

from pimech.errors import BudgetError, FormatError, MalformedPoses, PimechError, PoseError, TooLarge
from pimech.hashing import OBJECT_ID_PATTERN
from pimech.io import FORMATS
from pimech.labels import REFERENCE_PATTERN

from ..analysis import CacheUnavailable
from ..middleware import REQUEST_ID
from ..workers import OverCeiling, QueueFull, TaskTimeout, WorkerCrashed

PROBLEM = "application/problem+json"
log = logging.getLogger("pimech.service")


class Problem(Exception):
    """An error response: ``status``, a ``detail`` sentence and extensions."""

    def __init__(self, status: int, detail: str, *, headers: dict[str, str] | None = None,
                 **extensions: Any) -> None:
        self.status = status
        self.detail = detail
        self.headers = headers or {}
        self.extensions = extensions
        super().__init__(detail)


class BodiesBusy(Exception):
    """The bodies being received already hold the service's body memory (HTTP 503)."""


def problem_response(status: int, detail: str, headers: dict[str, str] | None = None,
                     **extensions: Any) -> JSONResponse:
    title = HTTPStatus(status).phrase
    body = {"type": f"https://pimech.dev/problems/{title.lower().replace(' ', '-')}",
            "title": title, "status": status, "detail": detail, **extensions}
    rid = REQUEST_ID.get()
    if rid is not None:  # the id the answer's X-Request-ID header carries too
        body.setdefault("request_id", rid)
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


def respond(problem: Problem, retry_after_s: int) -> JSONResponse:
    """The response of ``problem``; every 503 says when to retry (one place for ``Retry-After``)."""
    headers = dict(problem.headers)
    if problem.status == 503:
        headers.setdefault("Retry-After", str(retry_after_s))
    return problem_response(problem.status, problem.detail, headers, **problem.extensions)


def as_problem(exc: BaseException) -> Problem | None:
    """The problem for an exception of the layers below, or ``None`` if unexpected."""
    if isinstance(exc, Problem):
        return exc
    if isinstance(exc, MalformedPoses):
        return Problem(400, str(exc))
    if isinstance(exc, TooLarge):
        return Problem(413, str(exc), limit=exc.limit)
    if isinstance(exc, FormatError):
        return Problem(415, str(exc), supported_formats=list(FORMATS))
    if isinstance(exc, PoseError):
        return Problem(422, str(exc), index=exc.index)
    if isinstance(exc, BudgetError):
        return Problem(422, str(exc))
    if isinstance(exc, PimechError):
        return Problem(422, str(exc))
    if isinstance(exc, TaskTimeout):
        return Problem(422, f"the analysis exceeded its budget of {exc.seconds:g} s and was stopped",
                       limit=exc.seconds)
    if isinstance(exc, OverCeiling):
        return Problem(413, f"{exc}, which each worker of this service is held to (worker_memory_mb); the "
                            "worker was replaced", limit=exc.limit_mb)
    if isinstance(exc, BodiesBusy):
        return Problem(503, "the service is receiving too many uploads at once; retry later")
    if isinstance(exc, QueueFull):
        return Problem(503, "the analysis queue is full; retry later")
    if isinstance(exc, WorkerCrashed):
        return Problem(503, "the analysis worker stopped (out of memory?); retry later")
    if isinstance(exc, CacheUnavailable):
        return Problem(503, f"the report cache is unavailable ({exc})")
    if isinstance(exc, RecursionError):
        return Problem(400, "the body is nested too deeply")
    if isinstance(exc, MemoryError):
        return Problem(413, "the request needs more memory than the service has")
    return None


class LastResort:
    """Pure ASGI middleware inside Starlette's error middleware: an unexpected
    exception becomes a 500 problem here, so the server never answers plain
    text nor drops a keep-alive connection."""

    def __init__(self, app: Any, telemetry: Any, retry_after_s: int) -> None:
        self.app, self.telemetry, self.retry_after_s = app, telemetry, retry_after_s

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = [False]

        async def tracking_send(message: Any) -> None:
            if message["type"] == "http.response.start":
                started[0] = True
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except ClientDisconnect:
            # The client left mid-body: nobody to answer, nothing wrong here.
            self.telemetry.disconnects.inc()
            log.info("client left during %s %s", scope.get("method"), scope.get("path"))
        except Exception as exc:
            problem = as_problem(exc)
            if problem is None:
                error_id = uuid.uuid4().hex[:12]
                log.exception("unexpected error %s on %s %s", error_id, scope.get("method"), scope.get("path"))
                self.telemetry.errors.inc()
                problem = Problem(500, f"an unexpected error occurred (error id {error_id})", error_id=error_id)
            if started[0]:  # too late for a response: the status is already sent
                return
            await respond(problem, self.retry_after_s)(scope, receive, send)


#: What a parameter's pattern asks for, in words (a regular expression is no answer to a person).
PATTERN_WORDS = {REFERENCE_PATTERN: "must be 9 numbers (a rotation, row-major), separated by commas",
                 OBJECT_ID_PATTERN: "must be an object id (32 hex digits)"}


def _message(error: Any) -> str:
    pattern = (error.get("ctx") or {}).get("pattern")
    return PATTERN_WORDS.get(pattern, str(error.get("msg", ""))) if pattern else str(error.get("msg", ""))


def install(app: FastAPI, telemetry: Any, retry_after_s: int) -> None:
    for kind in (Problem, PimechError, QueueFull, TaskTimeout, WorkerCrashed, OverCeiling, CacheUnavailable,
                 BodiesBusy):
        @app.exception_handler(kind)
        async def _known(request: Request, exc: Exception) -> JSONResponse:
            p = as_problem(exc)
            assert p is not None
            return respond(p, retry_after_s)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
        return problem_response(exc.status_code, detail, dict(exc.headers or {}))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"loc": list(e.get("loc", ())), "msg": _message(e)} for e in exc.errors()]
        first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
        where = ".".join(str(x) for x in first["loc"])
        status = 400 if any(e.get("type") == "json_invalid" for e in exc.errors()) else 422
        return problem_response(status, f"{where}: {first['msg']}", errors=errors)

    app.add_middleware(LastResort, telemetry=telemetry, retry_after_s=retry_after_s)
