"""The pimech HTTP service: ``create_app()`` and ``serve()``."""

from __future__ import annotations

import asyncio
import ctypes
import logging
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from pydantic import ValidationError

from pimech import __version__
from pimech.cache import CacheError, open_cache

from .analysis import Analyzer, AsyncCache
from .api import problems
from .api.bodies import BodyMemory
from .api.deps import LRU
from .api.routes import health, objects, poses, views
from .core.config import Settings
from .middleware import LatencyMiddleware, NoSniff
from .protocol import protocol_with
from .telemetry import Telemetry
from .workers import Converter

log = logging.getLogger("pimech.service")
#: mallopt's parameter number for the mmap threshold (glibc's malloc.h).
M_MMAP_THRESHOLD = -3


def open_settings_cache(settings: Settings) -> AsyncCache:
    """The configured cache, reached once (a clear error now beats a 500 per request)."""
    cache = open_cache(settings.cache, max_bytes=settings.cache_max_bytes, max_age_s=settings.cache_max_age_s)
    cache.ping()
    return AsyncCache(cache)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    telemetry = Telemetry()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        cache = await asyncio.to_thread(open_settings_cache, settings)
        analyzer = Analyzer(settings, cache)
        app.state.cache, app.state.analyzer = cache, analyzer
        app.state.converter = Converter(settings.pose_processes, settings.max_queue)
        await analyzer.start()
        try:
            yield
        finally:
            app.state.converter.stop()
            await analyzer.stop()
            cache.sync.close()

    app = FastAPI(title="pimech", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Principal frames, symmetry groups and canonical pose labels of 3D models.")
    app.state.settings, app.state.telemetry = settings, telemetry
    app.state.reports, app.state.objects = LRU(), LRU()
    app.state.body_memory = BodyMemory(settings.max_body_memory_bytes, telemetry.body_bytes)
    problems.install(app, telemetry, settings.retry_after_s)
    app.include_router(objects.router)
    app.include_router(poses.router)
    app.include_router(health.router)
    app.include_router(views.router)  # also /docs and /redoc, with their assets served here
    app.add_middleware(NoSniff)
    app.add_middleware(LatencyMiddleware, telemetry=telemetry)
    return app


def return_freed_memory() -> None:
    """Make glibc give large freed blocks back to the system at once.

    Request bodies are large, short-lived buffers. glibc raises its mmap
    threshold each time such a block is freed, so later bodies come from the
    heap, and an aborted upload's memory stays resident after it is freed. A
    fixed threshold keeps every block over 1 MB in its own mapping, unmapped
    when freed. Elsewhere than glibc this does nothing.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(M_MMAP_THRESHOLD, 1 << 20)
    except (OSError, AttributeError):
        pass


def serve(**overrides: Any) -> None:
    """Run one uvicorn process (scale with replicas, not with uvicorn workers).

    ``overrides`` are settings (``port=8001``) over the ``PIMECH_*`` variables.
    """
    import uvicorn

    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(x) for x in first.get("loc", ())) or "settings"
        sys.stderr.write(f"pimech: cannot start: {where}: {first.get('msg', 'invalid')}\n")
        raise SystemExit(2) from None
    return_freed_memory()
    try:
        open_settings_cache(settings).sync.close()
    except CacheError as exc:
        sys.stderr.write(f"pimech: cannot start: {exc}\n")
        raise SystemExit(2) from None
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info",
                access_log=False, timeout_graceful_shutdown=8,
                http=protocol_with(settings.header_timeout_s, settings.max_connections, settings.retry_after_s))
