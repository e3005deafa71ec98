"""The service's log lines: uvicorn's text, or one JSON object per line for a platform.

A JSON line holds ``time`` (UTC, ISO 8601), ``level``, ``logger``,
``message``, the ``request_id`` of the request being answered, and for an
access line its ``method``, ``route`` (the path template, never the path:
no client data), ``status``, ``duration_s``, the ``object_id`` where the
route names one and the ``token_name`` of the caller's token where the service
has tokens. No body, header, query or token is ever logged.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

from uvicorn.config import LOGGING_CONFIG

from ..middleware import REQUEST_ID

#: The fields an access line adds (:class:`~pimech_service.middleware.LatencyMiddleware`).
ACCESS_FIELDS = ("method", "route", "status", "duration_s", "object_id", "token_name")


class JsonFormatter(logging.Formatter):
    """One JSON object per record, on one line."""

    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(), "logger": record.name, "message": record.getMessage(),
            "request_id": getattr(record, "request_id", None) or REQUEST_ID.get()}
        for name in ACCESS_FIELDS:
            if hasattr(record, name):
                line[name] = getattr(record, name)
        if record.exc_info:
            line["error"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def uvicorn_log_config(log_format: str) -> dict[str, Any]:
    """uvicorn's ``log_config``: its own for text, every logger through :class:`JsonFormatter` for JSON."""
    if log_format == "text":
        return LOGGING_CONFIG
    handler = {"class": "logging.StreamHandler", "formatter": "json", "stream": "ext://sys.stderr"}
    return {"version": 1, "disable_existing_loggers": False,
            "formatters": {"json": {"()": f"{__name__}.JsonFormatter"}},
            "handlers": {"default": handler},
            "loggers": {name: {"handlers": ["default"], "level": "INFO", "propagate": False}
                        for name in ("uvicorn", "uvicorn.error", "uvicorn.access", "pimech")}}
