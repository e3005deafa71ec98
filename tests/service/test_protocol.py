"""The contract service/protocol.py relies on in uvicorn's private ``HttpToolsProtocol``.

The subclass overrides five methods and reads four attributes of uvicorn's class; pyproject.toml
bounds uvicorn's version, and this test says what a newer one must keep for the bound to be raised
(the behaviour itself is tested end to end: header deadlines, connection limits, 400 problems).
"""

from __future__ import annotations

import asyncio
import inspect

from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
from uvicorn.server import ServerState

from pimech_service.protocol import HeaderDeadlineProtocol, protocol_with

#: Each overridden method and the parameters (after self) the override takes.
OVERRIDDEN = {"connection_made": ["transport"], "connection_lost": ["exc"], "on_headers_complete": [],
              "on_response_complete": [], "send_400_response": ["msg"]}


def test_overridden_methods_exist_with_the_same_parameters():
    for name, params in OVERRIDDEN.items():
        theirs = getattr(HttpToolsProtocol, name)
        assert list(inspect.signature(theirs).parameters)[1:] == params, name
        assert getattr(HeaderDeadlineProtocol, name) is not theirs, name


class _Transport(asyncio.Transport):
    """Just enough of a socket transport for a protocol to take a connection."""

    def __init__(self) -> None:
        super().__init__()
        self.written, self.closed = b"", False

    def get_extra_info(self, name: str, default: object = None) -> object:
        return {"sockname": ("127.0.0.1", 8000), "peername": ("127.0.0.1", 50000)}.get(name, default)

    def write(self, data: bytes) -> None:  # type: ignore[override]
        self.written += bytes(data)

    def is_closing(self) -> bool:
        return self.closed

    def close(self) -> None:
        self.closed = True


def test_a_connection_has_what_the_subclass_reads_and_a_late_one_is_refused():
    loop = asyncio.new_event_loop()
    try:
        config = Config(app=lambda scope, receive, send: None, http="httptools")
        config.load()
        state = ServerState()
        make = protocol_with(1.0, 1)
        first, second = (make(config=config, server_state=state, app_state={}, _loop=loop) for _ in range(2))
        transport = _Transport()
        first.connection_made(transport)
        # What the subclass reads: uvicorn's connection set (this one counted), its transport, loop and cycle.
        assert first.connections is state.connections and first in state.connections
        assert first.transport is transport and first.loop is loop and first.cycle is None
        refused = _Transport()
        second.connection_made(refused)  # past max_connections: a 503 problem, closed
        assert refused.closed and refused.written.startswith(b"HTTP/1.1 503") and b"retry-after" in refused.written
        first.connection_lost(None)
        assert first not in state.connections
    finally:
        loop.close()
