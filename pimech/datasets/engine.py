"""Where batch work runs: local worker processes, or an existing Dask cluster.

Both run module-level functions on picklable arguments and hand back results
as they complete; at most a bounded number of tasks is in flight, so a
collection of a million models is never held in memory at once. Tasks carry
their input bytes, so Dask workers need no shared filesystem.
"""

from __future__ import annotations

import concurrent.futures
import importlib
import os
import socket
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol
from urllib.parse import urlsplit

from ..errors import OptionError
from ..process import configure_process, worker_context

#: How long a scheduler may take to answer before it counts as unreachable.
CONNECT_TIMEOUT_S = 20.0
#: What analysis workers import before their first task (local ones; Dask's take it as
#: ``--preload``).
ANALYSIS_PRELOAD = ("pimech.datasets.warm",)


@dataclass(frozen=True)
class NamedTask:
    """A module-level function named by its module, loaded where it runs: in a worker, or in
    this process when the engine runs tasks here (one job). Whoever only submits it, or
    submits nothing because every answer was cached, never loads that module."""

    module: str
    function: str

    def __call__(self, *args: Any) -> Any:
        return getattr(importlib.import_module(self.module), self.function)(*args)


class Engine(Protocol):
    name: str
    workers: int

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple[Any, tuple[Any, ...]]]
                      ) -> Iterator[tuple[Any, Any, BaseException | None]]:
        """``(key, result, error)`` for each ``(key, args)`` item, in completion order."""
        ...

    def close(self) -> None: ...


def _worker_init() -> None:
    configure_process()


class LocalEngine:
    """``jobs`` worker processes on this machine (1: in this process), started warm: forked from
    one process that imported ``preload``, the modules their tasks need
    (:func:`pimech.process.worker_context`)."""

    def __init__(self, jobs: int | None = None, preload: Sequence[str] = ()) -> None:
        cores = os.cpu_count() or 1
        self.workers = max(1, jobs or cores)
        self.name = f"{self.workers} local process{'es' if self.workers > 1 else ''}"
        self._pool = None if self.workers == 1 else concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=worker_context(max(1, cores // self.workers), preload),
            initializer=_worker_init)

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple[Any, tuple[Any, ...]]]
                      ) -> Iterator[tuple[Any, Any, BaseException | None]]:
        if self._pool is None:
            for key, args in items:
                try:
                    yield key, fn(*args), None
                except Exception as exc:
                    yield key, None, exc
            return
        yield from _bounded(lambda args: self._pool.submit(fn, *args), items, 2 * self.workers,  # type: ignore[union-attr]
                            concurrent.futures.wait, concurrent.futures.FIRST_COMPLETED)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def _refuse_if_nothing_listens(address: str) -> None:
    """Fail at once where a ``tcp://`` scheduler's port refuses connections: Dask's client would
    retry until its timeout (a mistyped port waits 20 s for an answer that cannot come)."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parts.port
    except ValueError:  # not a port: Dask's client says so
        return
    if parts.scheme != "tcp" or parts.hostname is None or port is None:
        return
    try:
        socket.create_connection((parts.hostname, port), timeout=CONNECT_TIMEOUT_S).close()
    except ConnectionRefusedError:
        raise OptionError("scheduler", f"cannot reach the Dask scheduler at {address}: nothing listens there "
                                       "(connection refused)") from None
    except OSError:
        return  # unreachable or slow: Dask's own connection says what it meets, within its timeout


class DaskEngine:
    """An existing Dask distributed cluster (``dask scheduler`` / ``dask worker``)."""

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise OptionError("scheduler", "Dask needs the distributed package (pip install 'pimech[dask]')") \
                from None
        _refuse_if_nothing_listens(address)
        try:
            self._client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise OptionError("scheduler", f"cannot reach the Dask scheduler at {address} "
                                             f"within {CONNECT_TIMEOUT_S:g} s ({str(exc)[:100]})") from None
        self.workers = max(1, sum(w.get("nthreads", 1) for w in self._client.scheduler_info()["workers"].values()))
        self.name = f"Dask at {address} ({self.workers} worker threads)"

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple[Any, tuple[Any, ...]]]
                      ) -> Iterator[tuple[Any, Any, BaseException | None]]:
        from distributed import wait

        def dask_wait(futures: set[Any], return_when: str) -> tuple[set[Any], set[Any]]:
            with self._client.as_current():  # this client, not a process-wide default
                done, not_done = wait(futures, return_when=return_when)
            return set(done), set(not_done)

        yield from _bounded(lambda args: self._client.submit(fn, *args, pure=False), items, 4 * self.workers,
                            dask_wait, "FIRST_COMPLETED")

    def close(self) -> None:
        self._client.close()


def _bounded(submit: Callable[[tuple[Any, ...]], Any], items: Iterable[tuple[Any, tuple[Any, ...]]], limit: int,
             wait: Callable[..., tuple[set[Any], set[Any]]], first: Any
             ) -> Iterator[tuple[Any, Any, BaseException | None]]:
    """Keep at most ``limit`` futures in flight; yield each as it completes."""
    pending: dict[Any, Any] = {}
    source = iter(items)
    exhausted = False
    while True:
        while not exhausted and len(pending) < limit:
            try:
                key, args = next(source)
            except StopIteration:
                exhausted = True
                break
            pending[submit(args)] = key
        if not pending:
            return
        done, _ = wait(set(pending), return_when=first)
        for future in done:
            key = pending.pop(future)
            try:
                yield key, future.result(), None
            except Exception as exc:
                yield key, None, exc


def open_engine(jobs: int | None = None, scheduler: str | None = None,
                preload: Sequence[str] = ANALYSIS_PRELOAD) -> Engine:
    """Where tasks run: Dask when ``scheduler`` is given, else ``jobs`` local processes
    (default: one per core) that imported ``preload`` (default: what analyses need)."""
    if scheduler:
        return DaskEngine(scheduler)
    return LocalEngine(jobs, preload)
