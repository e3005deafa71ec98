"""Analyses off the event loop: a spawned process pool with a bounded queue,
computed once per object within a process (single flight) and across
replicas (cache claims)."""

from __future__ import annotations

import asyncio
import json
import multiprocessing
import os
import uuid
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from pimech.errors import PimechError
from pimech.geometry import Geometry

from .cache import Cache
from .problems import Problem
from .settings import Settings


class QueueFull(Exception):
    """More analyses are waiting than the service accepts."""


class AnalysisFailed(Exception):
    """The analysis raised a pimech error (bad geometry): carries it."""

    def __init__(self, error: PimechError) -> None:
        self.error = error
        super().__init__(str(error))


def _warm() -> bool:
    import open3d  # noqa: F401  (import once per worker, before the first request)

    import pimech  # noqa: F401

    return True


def _analyze(geometry: Geometry, options: dict[str, Any]
             ) -> tuple[bytes | None, tuple[str, str, str] | None]:
    """Worker: analyse; return the report JSON or the pimech error (class, where, what)."""
    import pimech

    try:
        report = pimech.analyze(geometry, **options)
        return json.dumps(report.to_dict(), separators=(",", ":")).encode(), None
    except PimechError as exc:
        return None, (type(exc).__name__, exc.where, exc.what)


class Analyzer:
    """Runs analyses for the app; one per process."""

    def __init__(self, settings: Settings, cache: Cache) -> None:
        self.settings = settings
        self.cache = cache
        self.owner = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._pool: ProcessPoolExecutor | None = None
        self._inflight: dict[str, asyncio.Future[bytes]] = {}
        self._pending = 0
        self.ready = False
        self.computed = 0
        self._warming: asyncio.Future[None] | None = None

    async def start(self, wait: bool = False) -> None:
        """Start the workers; ``ready`` turns true once each has imported Open3D
        (``/readyz`` answers 503 until then, ``/healthz`` at once)."""
        ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(max_workers=self.settings.workers, mp_context=ctx)
        loop = asyncio.get_running_loop()
        warming = asyncio.gather(*[loop.run_in_executor(self._pool, _warm)
                                   for _ in range(self.settings.workers)])

        async def mark_ready() -> None:
            await warming
            self.ready = True

        self._warming = asyncio.ensure_future(mark_ready())
        if wait:
            await self._warming

    async def stop(self) -> None:
        self.ready = False
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    @property
    def capacity(self) -> int:
        return self.settings.workers + self.settings.max_queue

    async def report(self, object_id: str, geometry: Geometry,
                     options: dict[str, Any]) -> tuple[bytes, bool]:
        """The report of ``object_id``: ``(json, computed_here)``."""
        cached = self.cache.get(object_id)
        if cached is not None:
            return cached, False
        running = self._inflight.get(object_id)
        if running is not None:  # an identical upload is being analysed here
            return await asyncio.shield(running), False
        loop = asyncio.get_running_loop()
        future: asyncio.Future[bytes] = loop.create_future()
        self._inflight[object_id] = future
        try:
            body, computed = await self._claim_and_compute(object_id, geometry, options)
            future.set_result(body)
            return body, computed
        except BaseException as exc:
            future.set_exception(exc)
            future.exception()  # retrieved: no "never retrieved" warning when nobody waits
            raise
        finally:
            del self._inflight[object_id]

    async def _claim_and_compute(self, object_id: str, geometry: Geometry,
                                 options: dict[str, Any]) -> tuple[bytes, bool]:
        while True:
            if self.cache.claim(object_id, self.owner, self.settings.claim_ttl_s):
                try:
                    cached = self.cache.get(object_id)  # finished while we were claiming
                    if cached is not None:
                        return cached, False
                    body = await self._compute(geometry, options)
                    self.cache.put(object_id, body)
                    return body, True
                finally:
                    self.cache.release(object_id, self.owner)
            # Another replica is computing it: wait for its report, or for its
            # claim to vanish (it failed or crashed), then try again.
            while self.cache.claimed(object_id):
                await asyncio.sleep(0.05)
                cached = self.cache.get(object_id)
                if cached is not None:
                    return cached, False
            cached = self.cache.get(object_id)
            if cached is not None:
                return cached, False

    async def _compute(self, geometry: Geometry, options: dict[str, Any]) -> bytes:
        if self._pending >= self.capacity:
            raise QueueFull()
        assert self._pool is not None
        self._pending += 1
        try:
            loop = asyncio.get_running_loop()
            try:
                body, error = await loop.run_in_executor(self._pool, _analyze, geometry, options)
            except BrokenProcessPool:  # a worker died (e.g. out of memory): start afresh
                await self.stop()
                await self.start(wait=True)
                raise Problem(503, "the analysis worker stopped (out of memory?); retry later",
                              headers={"Retry-After": str(self.settings.retry_after_s)}) from None
        finally:
            self._pending -= 1
        if error is not None:
            import pimech.errors as errors

            cls = getattr(errors, error[0], PimechError)
            raise AnalysisFailed(cls(error[1], error[2]))
        assert body is not None
        self.computed += 1
        return body
