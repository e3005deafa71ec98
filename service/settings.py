"""Service settings: flags of ``pimech serve`` and ``PIMECH_*`` environment variables."""

from __future__ import annotations

import os

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every limit and connection of the service."""

    model_config = SettingsConfigDict(env_prefix="PIMECH_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = 8000
    #: ``sqlite:///path/to/file`` (default: a file that survives restarts) or
    #: ``redis://host:port/db`` (shared by replicas).
    cache: str = "sqlite:///var/pimech-cache.sqlite3"
    max_upload_mb: float = Field(256.0, gt=0)
    max_poses: int = Field(1_000_000, gt=0)
    #: Analysis worker processes (spawned: Open3D is not fork-safe).
    workers: int = Field(default_factory=lambda: max(1, min(4, os.cpu_count() or 1)), gt=0)
    #: Analyses waiting beyond the running ones before new ones get 503.
    max_queue: int = Field(8, ge=0)
    #: A replica's claim on an object expires after this, so a crashed
    #: replica cannot block an object forever.
    claim_ttl_s: float = Field(300.0, gt=0)
    #: Seconds a client is told to wait when the analysis queue is full.
    retry_after_s: int = Field(5, gt=0)

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)
