"""RFC 9457 problem details for every error the service returns."""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from pimech.errors import FormatError, PimechError, PoseError

PROBLEM = "application/problem+json"


class Problem(Exception):
    """An error response: ``status``, a ``detail`` sentence and extensions."""

    def __init__(self, status: int, detail: str, *, headers: dict[str, str] | None = None,
                 **extensions: Any) -> None:
        self.status = status
        self.detail = detail
        self.headers = headers or {}
        self.extensions = extensions
        super().__init__(detail)


def problem_response(status: int, detail: str, headers: dict[str, str] | None = None,
                     **extensions: Any) -> JSONResponse:
    title = HTTPStatus(status).phrase
    body = {"type": f"https://pimech.dev/problems/{title.lower().replace(' ', '-')}",
            "title": title, "status": status, "detail": detail, **extensions}
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


def from_pimech_error(exc: PimechError) -> Problem:
    if isinstance(exc, FormatError):
        from pimech.io import FORMATS

        return Problem(415, str(exc), supported_formats=list(FORMATS))
    if isinstance(exc, PoseError):
        return Problem(422, str(exc), index=exc.index)
    return Problem(422, str(exc))


def install(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return problem_response(exc.status, exc.detail, exc.headers, **exc.extensions)

    @app.exception_handler(PimechError)
    async def _pimech(request: Request, exc: PimechError) -> JSONResponse:
        p = from_pimech_error(exc)
        return problem_response(p.status, p.detail, **p.extensions)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
        return problem_response(exc.status_code, detail, dict(exc.headers or {}))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", ""))} for e in exc.errors()]
        first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
        where = ".".join(str(x) for x in first["loc"])
        status = 400 if any(e.get("type") == "json_invalid" for e in exc.errors()) else 422
        return problem_response(status, f"{where}: {first['msg']}", errors=errors)
