"""The service's settings: each one's name, type, default, bounds and what it sets.

Standard library only, so that ``pimech serve --help`` lists them without
loading pydantic; :class:`pimech_service.core.config.Settings` declares its
fields from this table (and checks at import that it declares exactly these),
and the ``serve`` flags and ``PIMECH_*`` variables are built from it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pimech.cache import default_cache_url
from pimech.process import MAIN_PROCESS_MB, MIN_CEILING_MB, default_ceiling_mb, machine_memory_mb


@dataclass(frozen=True)
class Setting:
    """One setting.

    ``kind`` is the type of its flag (``list``: a repeatable one); ``default`` a value, or a
    function of no arguments for a default that depends on the machine; a number is bounded by
    ``above`` (strictly) or ``at_least``; ``optional`` settings may be unset (``None``); ``derived``
    says how an unset one's value follows from the others.
    """

    name: str
    kind: type
    default: Any | Callable[[], Any]
    description: str
    above: float | None = None
    at_least: float | None = None
    optional: bool = False
    choices: tuple[str, ...] | None = None
    derived: str | None = None

    def machine_default(self) -> Any:
        """The default on this machine."""
        return self.default() if callable(self.default) else self.default


#: Defaults that another setting's default is derived from.
_BODY_MEMORY_MB = 512.0
_POSE_PROCESSES = 1


def _default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def _default_ceiling() -> int:
    """The workers' memory ceiling with every other setting at its default."""
    return default_ceiling_mb(_default_workers() + _POSE_PROCESSES, MAIN_PROCESS_MB + _BODY_MEMORY_MB)


#: Every limit and connection of the service, in the order ``pimech serve --help`` lists them.
SETTINGS: tuple[Setting, ...] = (
    Setting("host", str, "127.0.0.1", "address to listen on"),
    Setting("port", int, 8000, "port to listen on"),
    Setting("cache", str, default_cache_url,
            "report cache: sqlite:///path (the CLI's own file by default, so the two share one) or "
            "redis://host:port/db (shared by replicas and batch jobs)"),
    Setting("cache_max_mb", float, 1024.0, "reports kept at most, in MB (oldest dropped first; SQLite)",
            above=0, optional=True),
    Setting("cache_max_age_days", float, None, "reports kept at most this many days (both backends)",
            above=0, optional=True),
    Setting("max_upload_mb", float, 256.0, "largest model upload, in MB (decoded)", above=0),
    Setting("max_poses", int, 1_000_000, "most poses in one request", above=0),
    Setting("workers", int, _default_workers, "analysis worker processes (spawned: Open3D is not fork-safe)",
            above=0),
    Setting("max_queue", int, 8, "analyses waiting beyond the running ones before new ones get 503", at_least=0),
    Setting("analysis_timeout_s", float, 60.0,
            "seconds one analysis (or one upload's parsing) may take; past it the worker is stopped, the "
            "client gets 422 and nothing is cached", above=0),
    Setting("claim_ttl_s", float, 10.0,
            "seconds a replica's claim on an object lives unless renewed (a dead replica blocks an object "
            "at most this long)", above=0),
    Setting("body_timeout_s", float, 30.0, "seconds a request body may send nothing before it is answered 408",
            above=0),
    Setting("body_deadline_s", float, 600.0, "seconds a whole request body must arrive within", above=0),
    Setting("header_timeout_s", float, 10.0,
            "seconds a request's headers must arrive within, or the connection is closed", above=0),
    Setting("max_connections", int, 256, "open connections at most; past it new requests get 503", above=0),
    Setting("max_body_memory_mb", float, _BODY_MEMORY_MB,
            "MB all request bodies being received may hold together (at least one largest upload); past it "
            "a new chunk gets 503", above=0),
    Setting("pose_processes", int, _POSE_PROCESSES,
            "processes that parse, convert and serialise large pose batches, off the event loop", above=0),
    Setting("worker_memory_mb", float, None,
            "each analysis worker's and pose process's memory ceiling in MB, enforced by the operating system "
            "(RLIMIT_DATA); a request that needs more gets 413 and its worker is replaced",
            at_least=MIN_CEILING_MB, optional=True,
            derived=f"(machine memory - {MAIN_PROCESS_MB} - max_body_memory_mb) / (workers + pose_processes), at "
                    f"least {MIN_CEILING_MB}, so that all of them and the main process fit the machine: "
                    f"{_default_ceiling()} MB of this machine's {machine_memory_mb()} with the other defaults"),
    Setting("retry_after_s", int, 5,
            "seconds a client is told to wait (Retry-After) when the service is busy", above=0),
    Setting("log_format", str, "text",
            "log lines: uvicorn's text, or one JSON object per line with the request id and, per request, "
            "method, route, status and duration", choices=("text", "json")),
    Setting("tokens_file", str, None,
            "tokens file (`pimech token new` writes it): with it every /v1 route needs a bearer token, "
            "uploads a write one; read again on SIGHUP (default none: open to all)", optional=True),
    Setting("cors_origins", list, list,
            "an origin (scheme://host[:port]) whose pages may call the service from a browser; repeat the "
            "flag, or separate them by commas in the variable (default none: no cross-origin access)"),
)
