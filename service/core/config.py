"""Service settings, declared from :mod:`pimech_service.core.setting_table`: the flags of ``pimech serve``
and the ``PIMECH_*`` environment variables."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from pimech.process import MAIN_PROCESS_MB, default_ceiling_mb

from .setting_table import SETTINGS

_BY_NAME = {s.name: s for s in SETTINGS}


def declared(name: str) -> Any:
    """The pydantic field of the setting ``name``, from its entry in the table."""
    setting = _BY_NAME[name]
    default = setting.default
    if callable(default):
        return Field(default_factory=default, description=setting.description, gt=setting.above,
                     ge=setting.at_least)
    return Field(default, description=setting.description, gt=setting.above, ge=setting.at_least)


class Settings(BaseSettings):
    """Every limit and connection of the service."""

    model_config = SettingsConfigDict(env_prefix="PIMECH_", extra="ignore")

    host: str = declared("host")
    port: int = declared("port")
    cache: str = declared("cache")
    cache_max_mb: float | None = declared("cache_max_mb")
    cache_max_age_days: float | None = declared("cache_max_age_days")
    max_upload_mb: float = declared("max_upload_mb")
    max_poses: int = declared("max_poses")
    workers: int = declared("workers")
    max_queue: int = declared("max_queue")
    analysis_timeout_s: float = declared("analysis_timeout_s")
    claim_ttl_s: float = declared("claim_ttl_s")
    body_timeout_s: float = declared("body_timeout_s")
    body_deadline_s: float = declared("body_deadline_s")
    header_timeout_s: float = declared("header_timeout_s")
    max_connections: int = declared("max_connections")
    max_body_memory_mb: float = declared("max_body_memory_mb")
    pose_processes: int = declared("pose_processes")
    worker_memory_mb: float | None = declared("worker_memory_mb")
    retry_after_s: int = declared("retry_after_s")
    log_format: Literal["text", "json"] = declared("log_format")
    tokens_file: str | None = declared("tokens_file")
    cors_origins: Annotated[list[str], NoDecode] = declared("cors_origins")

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
    def worker_memory_limit_mb(self) -> float:
        """Each worker's memory ceiling: the setting, or its share (:func:`pimech.process.default_ceiling_mb`)."""
        if self.worker_memory_mb is not None:
            return self.worker_memory_mb
        return default_ceiling_mb(self.workers + self.pose_processes, MAIN_PROCESS_MB + self.max_body_memory_mb)

    @property
    def cache_max_bytes(self) -> int | None:
        return None if self.cache_max_mb is None else int(self.cache_max_mb * 1024 * 1024)

    @property
    def cache_max_age_s(self) -> float | None:
        return None if self.cache_max_age_days is None else self.cache_max_age_days * 86400.0


def _kind(annotation: Any) -> tuple[type, bool, tuple[str, ...] | None]:
    """A field's flag type, whether it may be ``None``, and its choices."""
    args = [a for a in get_args(annotation) if a is not type(None)]
    if get_origin(annotation) is Literal:
        return str, False, get_args(annotation)
    if get_origin(annotation) is Annotated or get_origin(annotation) is list:
        return list, False, None
    return (args[0] if args else annotation), type(None) in get_args(annotation), None


def _check_table() -> None:
    """The class declares exactly the table's settings, in its order, of its types and choices."""
    here = [(name, *_kind(f.annotation)) for name, f in Settings.model_fields.items()]
    table = [(s.name, s.kind, s.optional, s.choices) for s in SETTINGS]
    if here != table:
        raise TypeError(f"Settings declares {here}, the settings table {table}")


_check_table()
