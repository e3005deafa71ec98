"""A bare ASGI app that answers a request with its own body: the floor of moving a body in and
out through uvicorn's httptools protocol, with no framework, routing or work (for
:mod:`benchmarks.e2e`). Its process keeps its heap as pimech's processes do
(:func:`pimech.process.keep_heap`): the floor of a service set up as well.

    python -m uvicorn benchmarks.echo:app --http httptools --port 8010
"""

from __future__ import annotations

from typing import Any

from pimech.process import keep_heap

keep_heap()


async def app(scope: dict[str, Any], receive: Any, send: Any) -> None:
    if scope["type"] != "http":
        return
    chunks: list[bytes] = []
    more = True
    while more:
        message = await receive()
        chunks.append(message.get("body", b""))
        more = message.get("more_body", False)
    body = b"".join(chunks)
    headers = [(b"content-type", b"application/octet-stream"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": 200, "headers": headers})
    await send({"type": "http.response.body", "body": body})
