"""Analyses for the app: computed once per object within a process (single
flight) and across replicas (cache claims with a heartbeat), inside the
bounded worker pool and its time budget. No HTTP here: failures are the
exceptions of :mod:`pimech_service.workers` and :class:`CacheUnavailable`.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import uuid
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from pimech import store
from pimech.cache import CacheError, ReportCache
from pimech.poseio import Limits

from .core.config import Settings
from .tasks import Identified, Upload
from .workers import WorkerPool

T = TypeVar("T")


class CacheUnavailable(Exception):
    """The report cache cannot be reached or written."""


class AsyncCache:
    """The library's (blocking) cache, called off the event loop."""

    def __init__(self, cache: ReportCache) -> None:
        self.sync = cache

    async def _call(self, fn: Callable[..., T], *args: Any) -> T:
        try:
            return await asyncio.to_thread(fn, *args)
        except CacheError as exc:
            raise CacheUnavailable(str(exc)) from None

    async def get(self, key: str) -> bytes | None:
        return await self._call(self.sync.get, key)

    async def has(self, key: str) -> bool:
        return await self._call(self.sync.has, key)

    async def put(self, key: str, value: bytes) -> None:
        await self._call(self.sync.put, key, value)

    async def claim(self, key: str, owner: str, ttl_s: float) -> bool:
        return await self._call(self.sync.claim, key, owner, ttl_s)

    async def renew(self, key: str, owner: str, ttl_s: float) -> bool:
        return await self._call(self.sync.renew, key, owner, ttl_s)

    async def release(self, key: str, owner: str) -> None:
        await self._call(self.sync.release, key, owner)

    async def claimed(self, key: str) -> bool:
        return await self._call(self.sync.claimed, key)

    async def writable(self) -> bool:
        return await self._call(self.sync.writable)

    async def ping(self) -> bool:
        return await self._call(self.sync.ping)


class _Flight:
    """One analysis in progress in this process, and how many requests wait for it."""

    def __init__(self, task: asyncio.Task[tuple[bytes, bool]]) -> None:
        self.task = task
        self.waiters = 0


class Analyzer:
    """Identifies uploads and produces their reports; one per process."""

    def __init__(self, settings: Settings, cache: AsyncCache) -> None:
        self.settings = settings
        self.cache = cache
        # The owner identity in claims: this process, unique across restarts.
        self.owner = f"{os.uname().nodename}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.pool = WorkerPool(settings.workers, settings.max_queue, settings.worker_memory_limit_mb)
        self._flights: dict[str, _Flight] = {}
        self.computed = 0

    @property
    def ready(self) -> bool:
        return self.pool.ready

    async def start(self, wait: bool = False) -> None:
        await self.pool.start(wait=wait)

    async def stop(self) -> None:
        for flight in list(self._flights.values()):
            flight.task.cancel()
        await self.pool.stop()

    async def identify(self, upload: Upload, option_values: dict[str, Any]) -> Identified:
        """Parse and normalise the upload in a worker and hash its object id."""
        return await self.pool.run("pimech_service.tasks:identify", upload, option_values,
                                   timeout=self.settings.analysis_timeout_s)

    async def pose_errors(self, body: bytes, points: bytes, symmetries: dict[str, Any],
                          limits: Limits) -> tuple[bytes | bytearray, int]:
        """The errors of a table of estimates (:func:`pimech_service.tasks.pose_errors`) in a
        worker, within the analysis budget."""
        return await self.pool.run("pimech_service.tasks:pose_errors", body, points, symmetries, limits,
                                   timeout=self.settings.analysis_timeout_s)

    async def report(self, ident: Identified) -> tuple[bytes, bool]:
        """The report of ``ident``: ``(json, computed here)``.

        Identical concurrent requests share one computation; when every
        request waiting for it has gone (clients disconnected), it is stopped.
        """
        cached = await self.cache.get(ident.object_id)
        if cached is not None:
            await self._keep_points(ident)
            return cached, False
        flight = self._flights.get(ident.object_id)
        if flight is None:
            flight = _Flight(asyncio.ensure_future(self._claim_and_compute(ident)))
            self._flights[ident.object_id] = flight
            key = ident.object_id
            flight.task.add_done_callback(lambda _task: self._flights.pop(key, None))
            first = True
        else:
            first = False
        flight.waiters += 1
        try:
            body, computed = await asyncio.shield(flight.task)
        except asyncio.CancelledError:
            flight.waiters -= 1
            if flight.waiters == 0 and not flight.task.done():
                flight.task.cancel()  # nobody waits any more: stop the worker
            raise
        flight.waiters -= 1
        return body, computed and first

    async def _keep_points(self, ident: Identified) -> None:
        """Store the points of a cached report that lacks them (analysed before the points were
        kept, or evicted before it): an upload again is how a client gets them back."""
        key = store.points_key(ident.object_id)
        if await self.cache.has(key):  # the usual case: neither the points written out nor read back
            return
        points = store.points_npy(ident.geometry.vertices)
        if points is not None:
            await self.cache.put(key, points)

    async def _claim_and_compute(self, ident: Identified) -> tuple[bytes, bool]:
        key, ttl = ident.object_id, self.settings.claim_ttl_s
        delay = 0.05
        while True:
            if await self.cache.claim(key, self.owner, ttl):
                heartbeat = asyncio.ensure_future(self._heartbeat(key, ttl))
                try:
                    cached = await self.cache.get(key)  # finished while we were claiming
                    if cached is not None:
                        return cached, False
                    entry = await self.pool.run("pimech_service.tasks:analyze", ident.geometry, ident.options,
                                                timeout=self.settings.analysis_timeout_s)
                    for entry_key, value in entry.writes():  # store's order: only complete reports are read
                        await self.cache.put(entry_key, value)
                    self.computed += 1
                    return entry.report, True
                finally:
                    heartbeat.cancel()
                    with contextlib.suppress(CacheUnavailable, asyncio.CancelledError):
                        await asyncio.shield(self.cache.release(key, self.owner))
            # Another replica computes it: wait for its report, or for its claim
            # to vanish (it failed, or died and stopped renewing), then try again.
            while await self.cache.claimed(key):
                await asyncio.sleep(delay)
                delay = min(2 * delay, 0.5)
                cached = await self.cache.get(key)
                if cached is not None:
                    return cached, False
            cached = await self.cache.get(key)
            if cached is not None:
                return cached, False

    async def _heartbeat(self, key: str, ttl: float) -> None:
        """Renew our claim every third of its lifetime while we compute."""
        while True:
            await asyncio.sleep(ttl / 3)
            with contextlib.suppress(CacheUnavailable):
                await self.cache.renew(key, self.owner, ttl)


async def with_disconnect(is_disconnected: Callable[[], Awaitable[bool]], work: Awaitable[T],
                          poll_s: float = 0.5) -> T:
    """Await ``work``, cancelling it when the client disconnects."""
    task = asyncio.ensure_future(work)
    while True:
        done, _ = await asyncio.wait({task}, timeout=poll_s)
        if done:
            return task.result()
        if await is_disconnected():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            raise asyncio.CancelledError()
