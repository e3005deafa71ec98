"""ASGI middleware of the service (the last-resort error middleware lives with the problems)."""

from __future__ import annotations

import contextvars
import logging
import re
import time
import uuid
from typing import Any

from .telemetry import Telemetry

#: The request id of the request being answered (problem bodies and logs read it).
REQUEST_ID: contextvars.ContextVar[str | None] = contextvars.ContextVar("pimech_request_id", default=None)
#: A client's ``X-Request-ID`` is kept when it is a short safe token; anything else is replaced.
SAFE_REQUEST_ID = re.compile(r"[A-Za-z0-9._-]{1,64}")


def new_request_id() -> str:
    return uuid.uuid4().hex


def request_id_of(headers: list[tuple[bytes, bytes]]) -> str:
    """The client's ``X-Request-ID`` when it is a short safe token, else a new one."""
    for name, value in headers:
        if name.lower() == b"x-request-id":
            text = value.decode("latin-1")
            return text if SAFE_REQUEST_ID.fullmatch(text) else new_request_id()
    return new_request_id()


def adding_header(send: Any, name: bytes, value: bytes) -> Any:
    """``send`` that appends one header to the response's start."""

    async def send_wrapper(message: Any) -> None:
        if message["type"] == "http.response.start":
            message["headers"] = [*message.get("headers", []), (name, value)]
        await send(message)

    return send_wrapper


class RequestIdMiddleware:
    """Every request gets an id (the client's, if safe): echoed as ``X-Request-ID`` on every
    response and set for the problem bodies written while it is answered."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid = request_id_of(scope.get("headers", []))
        token = REQUEST_ID.set(rid)
        try:
            await self.app(scope, receive, adding_header(send, b"x-request-id", rid.encode()))
        finally:
            REQUEST_ID.reset(token)


#: One access line per request where the log format asks for it (route templates, never paths).
access_log = logging.getLogger("pimech.access")


class LatencyMiddleware:
    """Pure ASGI (no per-request task): observes the latency histogram, and with ``log_access``
    writes one access line per request (:mod:`pimech_service.core.logs`)."""

    def __init__(self, app: Any, telemetry: Telemetry, log_access: bool = False) -> None:
        self.app, self.telemetry, self.log_access = app, telemetry, log_access

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start, status = time.perf_counter(), [500]

        async def send_wrapper(message: Any) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        await self.app(scope, receive, send_wrapper)
        route = scope.get("route")
        path = getattr(route, "path", "unmatched")
        seconds = time.perf_counter() - start
        self.telemetry.requests.labels(path, scope["method"], str(status[0])).observe(seconds)
        if self.log_access:
            fields = {"method": scope["method"], "route": path, "status": status[0], "duration_s": round(seconds, 6)}
            object_id = scope.get("path_params", {}).get("object_id")
            if object_id is not None:
                fields["object_id"] = object_id
            holder = scope.get("state", {}).get("token_name")
            if holder is not None:  # the token's name, never the token
                fields["token_name"] = holder
            access_log.info("%s %s %d", scope["method"], path, status[0], extra=fields)


class NoSniff:
    """Every response says its media type is meant (``X-Content-Type-Options: nosniff``)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        await self.app(scope, receive, adding_header(send, b"x-content-type-options", b"nosniff"))


class PrivateAnswers:
    """With tokens on, what ``/v1`` answers is for its caller alone: ``public`` caching becomes
    ``private`` and every answer varies with the credentials, so neither a shared cache nor a
    browser hands one caller's 200 to another (ETags and 304s are kept)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or not scope["path"].startswith("/v1/"):
            await self.app(scope, receive, send)
            return

        async def send_wrapper(message: Any) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v.replace(b"public", b"private") if k.lower() == b"cache-control" else v)
                           for k, v in message.get("headers", [])]
                message["headers"] = [*headers, (b"vary", b"Authorization, Cookie")]
            await send(message)

        await self.app(scope, receive, send_wrapper)
