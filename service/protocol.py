"""uvicorn's httptools protocol with a deadline on request headers and a connection limit.

uvicorn cancels its keep-alive timer on every byte received, so headers
dripped a byte at a time would hold a connection for ever. Here each request's
headers must be complete within ``header_timeout_s`` of the connection opening
(or of the previous response): otherwise the client gets a 408 and the
connection is closed. A connection past ``max_connections`` gets a 503
problem with ``Retry-After`` and is closed (uvicorn's own limit answers plain
text).
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from .middleware import new_request_id


def _problem(status: int, title: str, detail: str, headers: str = "") -> bytes:
    """A whole RFC 9457 response, written before (or instead of) the application, with a
    request id of its own (the request's headers, and any id in them, never arrived whole)."""
    rid = new_request_id()
    body = json.dumps({"type": f"https://pimech.dev/problems/{title.lower().replace(' ', '-')}", "title": title,
                       "status": status, "detail": detail, "request_id": rid}).encode()
    head = (f"HTTP/1.1 {status} {title}\r\ncontent-type: application/problem+json\r\nconnection: close\r\n"
            f"x-request-id: {rid}\r\n{headers}content-length: {len(body)}\r\n\r\n")
    return head.encode() + body


LATE = (408, "Request Timeout", "the request headers did not arrive in time")


class HeaderDeadlineProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol (a C parser: request bodies are never parsed in Python) whose
    request headers have a deadline, whose connections have a limit, and whose malformed requests
    are answered with a problem."""

    header_timeout_s = 10.0
    max_connections: int | None = None
    busy: tuple[int, str, str, str] = (503, "Service Unavailable", "too many connections; retry later", "")
    _header_timer: asyncio.TimerHandle | None = None
    #: Between the connection's opening (or the last response) and a request's complete headers.
    _awaiting_headers = True

    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        # uvicorn's count: this connection included, as its own limit_concurrency counts.
        if self.max_connections is not None and len(self.connections) >= self.max_connections:
            transport.write(_problem(*self.busy))
            transport.close()
            return
        self._arm()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def on_headers_complete(self) -> None:
        self._disarm()  # the headers are in: the body has its own limits
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # A pipelined request whose headers came in already is answered next: nothing to wait for.
        if not self.transport.is_closing() and (self.cycle is None or self.cycle.response_complete):
            self._arm()

    def send_400_response(self, msg: str) -> None:
        self.transport.write(_problem(400, "Bad Request", msg.rstrip(".").lower()))
        self.transport.close()

    def _arm(self) -> None:
        self._disarm()
        self._awaiting_headers = True
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._headers_late)

    def _disarm(self) -> None:
        self._awaiting_headers = False
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_late(self) -> None:
        self._header_timer = None
        if self._awaiting_headers and not self.transport.is_closing():
            self.transport.write(_problem(*LATE))
            self.transport.close()


def protocol_with(header_timeout_s: float, max_connections: int | None = None,
                  retry_after_s: int = 5) -> type[HeaderDeadlineProtocol]:
    """The protocol class with these limits (uvicorn instantiates the class itself)."""
    busy = (503, "Service Unavailable", "too many connections; retry later", f"retry-after: {retry_after_s}\r\n")
    return type("HeaderDeadlineProtocol", (HeaderDeadlineProtocol,),
                {"header_timeout_s": header_timeout_s, "max_connections": max_connections, "busy": busy})
