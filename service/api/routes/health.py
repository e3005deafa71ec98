"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from ...analysis import CacheUnavailable
from ..deps import AnalyzerDep, CacheDep, TelemetryDep
from ..problems import Problem

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz")
async def healthz() -> dict[str, str]:
    """The process is alive (the event loop answers)."""
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz", responses={503: {"description": "Not ready"}})
async def readyz(analyzer: AnalyzerDep, cache: CacheDep) -> dict[str, str]:
    """Workers are started and the cache can be written."""
    if not analyzer.ready:
        raise Problem(503, "analysis workers are starting")
    try:
        await cache.writable()
    except CacheUnavailable as exc:
        raise Problem(503, f"the cache cannot be written ({exc})") from None
    return {"status": "ready"}


@router.get("/metrics", operation_id="metrics", response_class=Response)
async def metrics(telemetry: TelemetryDep) -> Response:
    """Prometheus text exposition."""
    return Response(generate_latest(telemetry.registry), media_type=CONTENT_TYPE_LATEST)
