"""Running the service: one uvicorn process, its settings checked first."""

from __future__ import annotations

import ctypes
import sys
from typing import Any

import uvicorn
from pydantic import ValidationError

from pimech.cache import CacheError
from pimech.tokens import TokenFileError

from .core.config import Settings
from .core.logs import uvicorn_log_config
from .main import create_app, open_settings_cache
from .protocol import protocol_with

#: mallopt's parameter number for the mmap threshold (glibc's malloc.h).
M_MMAP_THRESHOLD = -3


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
    try:
        app = create_app(settings)
    except TokenFileError as exc:
        sys.stderr.write(f"pimech: cannot start: {exc}\n")
        raise SystemExit(2) from None
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info",
                access_log=False, timeout_graceful_shutdown=8, log_config=uvicorn_log_config(settings.log_format),
                http=protocol_with(settings.header_timeout_s, settings.max_connections, settings.retry_after_s))
