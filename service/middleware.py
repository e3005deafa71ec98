"""ASGI middleware of the service (the last-resort error middleware lives with the problems)."""

from __future__ import annotations

import time
from typing import Any

from .telemetry import Telemetry


class LatencyMiddleware:
    """Pure ASGI (no per-request task): observes the latency histogram."""

    def __init__(self, app: Any, telemetry: Telemetry) -> None:
        self.app, self.telemetry = app, telemetry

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
        self.telemetry.requests.labels(path, scope["method"], str(status[0])).observe(time.perf_counter() - start)


class NoSniff:
    """Every response says its media type is meant (``X-Content-Type-Options: nosniff``)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_wrapper(message: Any) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), (b"x-content-type-options", b"nosniff")]
            await send(message)

        await self.app(scope, receive, send_wrapper)
