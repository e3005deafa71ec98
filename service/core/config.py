"""Service settings: flags of ``pimech serve`` and ``PIMECH_*`` environment variables."""

from __future__ import annotations

import os
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from pimech.cache import default_cache_url


class Settings(BaseSettings):
    """Every limit and connection of the service."""

    model_config = SettingsConfigDict(env_prefix="PIMECH_", extra="ignore")

    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(8000, description="port to listen on")
    cache: str = Field(default_factory=default_cache_url,
                       description="report cache: sqlite:///path (the CLI's own file by default, so the two share "
                                   "one) or redis://host:port/db (shared by replicas and batch jobs)")
    cache_max_mb: float | None = Field(1024.0, gt=0, description="reports kept at most, in MB (oldest dropped "
                                                                   "first; SQLite)")
    cache_max_age_days: float | None = Field(None, gt=0, description="reports kept at most this many days (both "
                                                                       "backends)")
    max_upload_mb: float = Field(256.0, gt=0, description="largest model upload, in MB (decoded)")
    max_poses: int = Field(1_000_000, gt=0, description="most poses in one request")
    workers: int = Field(default_factory=lambda: max(1, min(4, os.cpu_count() or 1)), gt=0,
                         description="analysis worker processes (spawned: Open3D is not fork-safe)")
    max_queue: int = Field(8, ge=0, description="analyses waiting beyond the running ones before new ones get 503")
    analysis_timeout_s: float = Field(60.0, gt=0, description="seconds one analysis (or one upload's parsing) may "
                                                                "take; past it the worker is stopped, the client "
                                                                "gets 422 and nothing is cached")
    claim_ttl_s: float = Field(10.0, gt=0, description="seconds a replica's claim on an object lives unless renewed "
                                                         "(a dead replica blocks an object at most this long)")
    body_timeout_s: float = Field(30.0, gt=0, description="seconds a request body may send nothing before it is "
                                                            "answered 408")
    body_deadline_s: float = Field(600.0, gt=0, description="seconds a whole request body must arrive within")
    header_timeout_s: float = Field(10.0, gt=0, description="seconds a request's headers must arrive within, or the "
                                                              "connection is closed")
    max_connections: int = Field(256, gt=0, description="open connections at most; past it new requests get 503")
    max_body_memory_mb: float = Field(512.0, gt=0, description="MB all request bodies being received may hold "
                                                                 "together (at least one largest upload); past it a "
                                                                 "new chunk gets 503")
    pose_processes: int = Field(1, gt=0, description="processes that parse, convert and serialise large pose "
                                                       "batches, off the event loop")
    retry_after_s: int = Field(5, gt=0, description="seconds a client is told to wait (Retry-After) when the service "
                                                      "is busy")
    log_format: Literal["text", "json"] = Field("text", description="log lines: uvicorn's text, or one JSON "
                                                                    "object per line with the request id and, per "
                                                                    "request, method, route, status and duration")
    tokens_file: str | None = Field(None, description="tokens file (`pimech token new` writes it): with it every "
                                                       "/v1 route needs a bearer token, uploads a write one; read "
                                                       "again on SIGHUP (default none: open to all)")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="an origin (scheme://host[:port]) whose pages may call the service from a "
                                          "browser; repeat the flag, or separate them by commas in the variable "
                                          "(default none: no cross-origin access)")

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _origins(cls, value: object) -> object:
        """A comma-separated variable, or a list; each an origin without path, ``*`` refused."""
        items = [v.strip() for v in value.split(",")] if isinstance(value, str) else value
        if not isinstance(items, list):
            return items
        origins = [o.rstrip("/") for o in items if isinstance(o, str) and o.strip()]
        for origin in origins:
            scheme, _, rest = origin.partition("://")
            if scheme not in ("http", "https") or not rest or "/" in rest or "*" in origin:
                raise ValueError(f"{origin!r} is not an origin (scheme://host[:port], no path, no wildcard)")
        return origins

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def max_body_memory_bytes(self) -> int:
        return max(int(self.max_body_memory_mb * 1024 * 1024), self.max_upload_bytes)

    @property
    def cache_max_bytes(self) -> int | None:
        return None if self.cache_max_mb is None else int(self.cache_max_mb * 1024 * 1024)

    @property
    def cache_max_age_s(self) -> float | None:
        return None if self.cache_max_age_days is None else self.cache_max_age_days * 86400.0
