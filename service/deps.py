"""``Annotated`` dependencies shared by the routers.

They are ``async``: FastAPI runs plain functions in a thread pool, which costs
more than these lookups.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .analysis import Analyzer
from .cache import Cache
from .settings import Settings
from .telemetry import Telemetry


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_cache(request: Request) -> Cache:
    return request.app.state.cache


async def get_analyzer(request: Request) -> Analyzer:
    return request.app.state.analyzer


async def get_telemetry(request: Request) -> Telemetry:
    return request.app.state.telemetry


SettingsDep = Annotated[Settings, Depends(get_settings)]
CacheDep = Annotated[Cache, Depends(get_cache)]
AnalyzerDep = Annotated[Analyzer, Depends(get_analyzer)]
TelemetryDep = Annotated[Telemetry, Depends(get_telemetry)]
