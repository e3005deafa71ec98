"""Service settings: flags of ``pimech serve`` and ``PIMECH_*`` environment variables."""

from __future__ import annotations

import os

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from pimech.cache import default_cache_url


class Settings(BaseSettings):
    """Every limit and connection of the service."""

    model_config = SettingsConfigDict(env_prefix="PIMECH_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = 8000
    #: ``sqlite:///path/to/file`` (default: the CLI's own file, so the two share
    #: one cache) or ``redis://host:port/db`` (shared by replicas and batch jobs).
    cache: str = Field(default_factory=default_cache_url)
    #: Reports kept at most (oldest dropped first; SQLite) and at most this old (both backends).
    cache_max_mb: float | None = Field(1024.0, gt=0)
    cache_max_age_days: float | None = Field(None, gt=0)
    max_upload_mb: float = Field(256.0, gt=0)
    max_poses: int = Field(1_000_000, gt=0)
    #: Analysis worker processes (spawned: Open3D is not fork-safe).
    workers: int = Field(default_factory=lambda: max(1, min(4, os.cpu_count() or 1)), gt=0)
    #: Tasks waiting beyond the running ones before new ones get 503.
    max_queue: int = Field(8, ge=0)
    #: Wall time one analysis (or one upload's parsing) may take; past it the
    #: worker is stopped, the client gets a 422 problem and nothing is cached.
    analysis_timeout_s: float = Field(60.0, gt=0)
    #: A replica's claim on an object lives this long unless renewed (every
    #: third of it, while the replica computes): a dead replica blocks an
    #: object for at most this long.
    claim_ttl_s: float = Field(10.0, gt=0)
    #: A request body that sends nothing for this long is answered 408.
    body_timeout_s: float = Field(30.0, gt=0)
    #: A whole request body must arrive within this (a byte every few seconds
    #: would otherwise hold a connection and its buffer for ever).
    body_deadline_s: float = Field(600.0, gt=0)
    #: A request's headers must arrive within this, or the connection is closed.
    header_timeout_s: float = Field(10.0, gt=0)
    #: Open connections at most; past it new requests get 503 (uvicorn's limit).
    max_connections: int = Field(256, gt=0)
    #: Memory all request bodies being received may hold together (at least one
    #: largest upload); past it a new chunk gets 503.
    max_body_memory_mb: float = Field(512.0, gt=0)
    #: Processes that convert large pose batches (parsing and serialising them
    #: there, off this process's event loop and GIL).
    pose_processes: int = Field(1, gt=0)
    #: Seconds a client is told to wait when the service is busy.
    retry_after_s: int = Field(5, gt=0)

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
