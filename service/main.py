"""The pimech HTTP service: ``create_app()`` and ``serve()``."""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from pimech import __version__

from . import problems
from .analysis import Analyzer
from .cache import open_cache
from .routers import health, objects, poses
from .settings import Settings
from .telemetry import Telemetry


class LRU:
    """A small in-process LRU (reports are immutable, so never stale)."""

    def __init__(self, size: int = 256) -> None:
        self.size = size
        self._data: OrderedDict[str, Any] = OrderedDict()

    def get(self, key: str) -> Any:
        value = self._data.get(key)
        if value is not None:
            self._data.move_to_end(key)
        return value

    def put(self, key: str, value: Any) -> None:
        self._data[key] = value
        self._data.move_to_end(key)
        while len(self._data) > self.size:
            self._data.popitem(last=False)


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
        self.telemetry.requests.labels(path, scope["method"], str(status[0])).observe(
            time.perf_counter() - start)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    telemetry = Telemetry()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        cache = open_cache(settings.cache)
        analyzer = Analyzer(settings, cache)
        app.state.cache, app.state.analyzer = cache, analyzer
        await analyzer.start()
        try:
            yield
        finally:
            await analyzer.stop()
            cache.close()

    app = FastAPI(title="pimech", version=__version__, lifespan=lifespan,
                  description="Principal frames, symmetry groups and canonical pose labels of 3D models.")
    app.state.settings, app.state.telemetry = settings, telemetry
    app.state.reports, app.state.frames = LRU(), LRU()
    problems.install(app)
    app.include_router(objects.router)
    app.include_router(poses.router)
    app.include_router(health.router)
    app.add_middleware(LatencyMiddleware, telemetry=telemetry)
    return app


def serve(host: str | None = None, port: int | None = None, cache: str | None = None,
          max_upload_mb: float | None = None, max_poses: int | None = None,
          workers: int | None = None) -> None:
    """Run one uvicorn process (scale with replicas, not with uvicorn workers)."""
    import uvicorn

    given: dict[str, Any] = dict(host=host, port=port, cache=cache, max_upload_mb=max_upload_mb,
                                 max_poses=max_poses, workers=workers)
    settings = Settings(**{k: v for k, v in given.items() if v is not None})
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info",
                access_log=False)
