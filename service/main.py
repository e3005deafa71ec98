"""The pimech HTTP service: ``create_app()`` (run it with :func:`pimech_service.server.serve`)."""

from __future__ import annotations

import asyncio
import logging
import signal
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from pimech import __version__
from pimech.cache import open_cache
from pimech.poseio import load_kernels

from .analysis import Analyzer, AsyncCache
from .api import problems
from .api.access import SignInFirst
from .api.bodies import BodyMemory
from .api.deps import LRU
from .api.routes import health, objects, poses, session, views
from .core.config import Settings
from .core.security import TokenStore
from .middleware import LatencyMiddleware, NoSniff, PrivateAnswers, RequestIdMiddleware
from .telemetry import Telemetry
from .workers import Converter

log = logging.getLogger("pimech.service")

#: What a page of an allowed origin may send, and read back (RFC 9110 names); preflights are
#: cached by the browser for ten minutes.
CORS_METHODS = ["GET", "POST"]
CORS_HEADERS = ["Content-Type", "Authorization", "If-None-Match", "X-Request-ID"]
CORS_EXPOSED = ["ETag", "Location", "Retry-After", "X-Request-ID", "Pimech-Warning", "WWW-Authenticate"]
CORS_MAX_AGE_S = 600


def open_settings_cache(settings: Settings) -> AsyncCache:
    """The configured cache, reached once (a clear error now beats a 500 per request)."""
    cache = open_cache(settings.cache, max_bytes=settings.cache_max_bytes, max_age_s=settings.cache_max_age_s)
    cache.ping()
    return AsyncCache(cache)


def reload_on_hangup(tokens: TokenStore) -> bool:
    """Read the tokens file again on ``SIGHUP`` (off the event loop); ``False`` where signals
    cannot be handled here (not the main thread, or not POSIX)."""
    loop = asyncio.get_running_loop()
    try:
        loop.add_signal_handler(signal.SIGHUP, lambda: loop.run_in_executor(None, tokens.reload))
    except (ValueError, RuntimeError, NotImplementedError, AttributeError):
        return False
    return True


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service's app; a bad tokens file raises :class:`~pimech.tokens.TokenFileError` here."""
    settings = settings or Settings()
    telemetry = Telemetry()
    tokens = TokenStore(settings.tokens_file, lambda result: telemetry.token_reloads.labels(result).inc())

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        cache = await asyncio.to_thread(open_settings_cache, settings)
        analyzer = Analyzer(settings, cache)
        app.state.cache, app.state.analyzer = cache, analyzer
        app.state.converter = Converter(settings.pose_processes, settings.max_queue, settings.worker_memory_limit_mb)
        # A server lives long: its compiled conversions load while the analysis workers start,
        # so that from the first request every batch of poses takes the same (compiled) path.
        await asyncio.gather(analyzer.start(), asyncio.to_thread(load_kernels))
        hangup = tokens.enabled and reload_on_hangup(tokens)
        if not tokens.enabled:
            log.warning("no tokens file: anyone who reaches this port can upload models (see --tokens-file)")
        elif not hangup:
            log.warning("SIGHUP cannot be handled here: restart to read the tokens file again")
        try:
            yield
        finally:
            if hangup:
                asyncio.get_running_loop().remove_signal_handler(signal.SIGHUP)
            app.state.converter.stop()
            await analyzer.stop()
            cache.sync.close()

    app = FastAPI(title="pimech", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Principal frames, symmetry groups and canonical pose labels of 3D models.")
    app.state.settings, app.state.telemetry, app.state.tokens = settings, telemetry, tokens
    app.state.reports, app.state.objects = LRU(), LRU()
    app.state.body_memory = BodyMemory(settings.max_body_memory_bytes, telemetry.body_bytes)
    problems.install(app, telemetry, settings.retry_after_s)
    app.include_router(objects.router)
    app.include_router(poses.router)
    app.include_router(health.router)
    app.include_router(views.router)  # also /docs and /redoc, with their assets served here
    app.include_router(session.router)
    app.add_exception_handler(SignInFirst, session.sign_in_redirect)
    app.add_middleware(NoSniff)
    if tokens.enabled:
        app.add_middleware(PrivateAnswers)
    app.add_middleware(LatencyMiddleware, telemetry=telemetry, log_access=settings.log_format == "json")
    if settings.cors_origins:  # outside the app: problems and 304s carry the headers too
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=CORS_METHODS,
                           allow_headers=CORS_HEADERS, expose_headers=CORS_EXPOSED, max_age=CORS_MAX_AGE_S)
    app.add_middleware(RequestIdMiddleware)  # outermost: every answer, preflights included, has its id
    return app
