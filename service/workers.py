"""A pool of analysis processes that can be stopped one task at a time.

``concurrent.futures.ProcessPoolExecutor`` cannot stop a task that runs past
its budget, nor one whose client went away; here each worker is a spawned
process (Open3D is not fork-safe) with a pipe, running one task at a time, and
a task that times out or is cancelled kills its worker, which is replaced.
Workers die with the server: a parent-death signal (Linux ``prctl``) and a
watchdog thread that exits when the parent is gone, so a ``kill -9`` of the
server leaves no orphan computing.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from pimech._open3d import load_open3d
from pimech.poseio import POSE_FORMATS, load_kernels
from pimech.process import configure_process, limit_memory, spawn_context

from .tasks import Upload, analyze, convert_poses, identify

#: What a worker can run, by name (resolved in the worker: tasks are module-level functions).
TASKS = ("pimech_service.tasks:identify", "pimech_service.tasks:analyze", "pimech_service.tasks:pose_errors")
#: A tetrahedron as an ASCII PLY file: what a fresh worker analyses before it counts as ready.
WARM_UP_PLY = (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
               b"element face 4\nproperty list uchar int vertex_indices\nend_header\n"
               b"0 0 0\n1 0 0\n0 2 0\n0 0 3\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")


class QueueFull(Exception):
    """More tasks are running and waiting than the service accepts."""


class TaskTimeout(Exception):
    """A task ran past its budget; its worker was stopped."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        super().__init__(f"stopped after {seconds:g} s")


class WorkerCrashed(Exception):
    """A worker died while running a task (e.g. out of memory)."""


#: What each task does, in the words of a problem: what needed the memory.
TASK_WORDS = {"pimech_service.tasks:identify": "reading the upload", "pimech_service.tasks:analyze": "the analysis",
              "pimech_service.tasks:pose_errors": "scoring the estimates",
              "pimech_service.tasks:convert_poses": "converting the poses"}


class OverCeiling(Exception):
    """A task needed more memory than its process's ceiling (``limit_mb``); a worker was replaced."""

    def __init__(self, limit_mb: float, task: str) -> None:
        self.limit_mb, self.task = limit_mb, task
        super().__init__(f"{TASK_WORDS.get(task, task)} needs more memory than the ceiling of {limit_mb:g} MB")


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(1.0)

    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _worker_main(conn: Connection, parent: int, memory_mb: float | None) -> None:
    """Worker process: import once, then answer ``(task, args)`` messages, within ``memory_mb``."""
    import importlib

    _die_with_parent(parent)
    limit_memory(memory_mb)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server decides when workers stop
    configure_process()
    load_open3d()  # pay the import before the first request

    # Everything a first task would pay once (task modules, lazy imports,
    # Open3D's scenes) is paid before the worker counts as ready: a task's
    # budget measures the task, not a fresh worker's start-up.
    resolved: dict[str, Any] = {}
    for task in TASKS:
        module, name = task.split(":")
        resolved[task] = getattr(importlib.import_module(module), name)
    # The warm-up is an upload through the tasks themselves: a model file's loader (trimesh,
    # loaded on first use), the analysis and the preview are all paid here.
    ident = identify(Upload("file", WARM_UP_PLY, "ply"), {})
    analyze(ident.geometry, ident.options)
    conn.send(("ready", None))
    while True:
        try:
            task, args = conn.recv()
        except (EOFError, OSError):
            return
        if task not in resolved:
            module, name = task.split(":")
            resolved[task] = getattr(importlib.import_module(module), name)
        try:
            conn.send(("ok", resolved[task](*args)))
        except BaseException as exc:  # pimech errors pickle; others are reduced to their text
            try:
                conn.send(("error", exc))
            except Exception:
                conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


@dataclass(eq=False)
class _Worker:
    process: Any
    conn: Connection


class WorkerPool:
    """``size`` worker processes, each held to ``memory_mb`` (:func:`pimech.process.limit_memory`; ``None``:
    unlimited), and at most ``max_queue`` tasks waiting for one."""

    def __init__(self, size: int, max_queue: int, memory_mb: float | None = None) -> None:
        self.size, self.max_queue, self.memory_mb = size, max_queue, memory_mb
        self._ctx = spawn_context(1)  # one thread per pool: the workers are what scales
        self._idle: asyncio.Queue[_Worker] = asyncio.Queue()
        self._workers: set[_Worker] = set()
        self._pending = 0
        self.ready = False
        self.restarts = 0
        self._stopping = False
        self._background: set[asyncio.Future[Any]] = set()  # replacements being started
        # Threads that wait on worker pipes (one per busy or starting worker),
        # apart from the default executor the routes use.
        self._waits = concurrent.futures.ThreadPoolExecutor(max_workers=2 * size + 2,
                                                            thread_name_prefix="pimech-pipe")

    async def _recv(self, worker: _Worker) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._waits, worker.conn.recv)

    def _spawn(self) -> _Worker:
        parent_conn, child_conn = self._ctx.Pipe()
        process = self._ctx.Process(target=_worker_main, args=(child_conn, os.getpid(), self.memory_mb), daemon=True,
                                    name="pimech-worker")
        process.start()
        child_conn.close()
        worker = _Worker(process, parent_conn)
        self._workers.add(worker)
        return worker

    async def _admit(self, worker: _Worker) -> None:
        """Wait for a fresh worker's import to finish, then make it available."""
        try:
            kind, _ = await self._recv(worker)
        except (EOFError, OSError):
            kind = "dead"
        if kind == "ready":
            self._idle.put_nowait(worker)
        else:  # it died starting (out of memory?): try once more, later
            self._discard(worker)
            if not self._stopping:
                await asyncio.sleep(1.0)
                await self._admit(self._spawn())

    async def start(self, wait: bool = False) -> None:
        """Start the workers; :attr:`ready` turns true once each has imported Open3D."""
        admitting = [asyncio.ensure_future(self._admit(self._spawn())) for _ in range(self.size)]

        async def mark_ready() -> None:
            await asyncio.gather(*admitting)
            self.ready = True

        task = asyncio.ensure_future(mark_ready())
        if wait:
            await task

    def _discard(self, worker: _Worker) -> None:
        self._workers.discard(worker)
        with contextlib.suppress(Exception):
            worker.process.kill()
        with contextlib.suppress(Exception):
            worker.conn.close()
        with contextlib.suppress(Exception):
            worker.process.join(timeout=5)

    def _replace(self, worker: _Worker) -> None:
        self._discard(worker)
        self.restarts += 1
        if not self._stopping:
            started = asyncio.ensure_future(self._admit(self._spawn()))
            self._background.add(started)
            started.add_done_callback(self._background.discard)

    @property
    def capacity(self) -> int:
        return self.size + self.max_queue

    async def run(self, task: str, *args: Any, timeout: float) -> Any:
        """Run ``task(*args)`` in a worker within ``timeout`` seconds.

        Raises :class:`QueueFull` at once when the pool is saturated,
        :class:`TaskTimeout`, :class:`WorkerCrashed` or :class:`OverCeiling`
        (the worker is replaced: a heap that reached its ceiling is not kept),
        or whatever the task raised. Cancelling the caller stops the task (its
        worker is replaced).
        """
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}")
        if self._pending >= self.capacity:
            raise QueueFull()
        self._pending += 1
        try:
            worker = await self._idle.get()
            try:
                worker.conn.send((task, args))
                kind, value = await asyncio.wait_for(self._recv(worker), timeout)
            except TimeoutError:
                self._replace(worker)
                raise TaskTimeout(timeout) from None
            except (EOFError, OSError, BrokenPipeError):
                self._replace(worker)
                raise WorkerCrashed() from None
            except BaseException:  # cancelled: the client is gone; stop the work
                self._replace(worker)
                raise
            if kind == "error" and isinstance(value, MemoryError):
                self._replace(worker)
                raise OverCeiling(self.memory_mb or 0.0, task) from None
            self._idle.put_nowait(worker)
        finally:
            self._pending -= 1
        if kind == "error":
            raise value
        return value

    async def stop(self) -> None:
        self._stopping = True
        self.ready = False
        for worker in list(self._workers):
            with contextlib.suppress(Exception):
                worker.process.terminate()
        deadline = time.monotonic() + 5
        for worker in list(self._workers):
            await asyncio.to_thread(worker.process.join, max(0.1, deadline - time.monotonic()))
            self._discard(worker)
        self._waits.shutdown(wait=False, cancel_futures=True)

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers if w.process.pid is not None]


def _converter_init(parent: int, memory_mb: float | None) -> None:
    _die_with_parent(parent)
    limit_memory(memory_mb)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    configure_process()
    load_kernels()  # the server's path: a large JSON body gets the bits a binary one gets


class Converter:
    """Pose bodies converted off the event loop: binary and small ones in a
    thread, large JSON ones in a spawned process — the JSON decoder and numpy's
    conversions hold the GIL for seconds on a million poses, which a thread
    would not hide from the event loop."""

    #: Bodies up to this size are converted in a thread (no inter-process copy).
    SMALL_BODY = 1 << 20
    #: The one format parsed in Python: large bodies of it go to a process.
    IN_PYTHON = POSE_FORMATS["json"].media_types

    def __init__(self, processes: int, max_queue: int, memory_mb: float | None = None) -> None:
        self.processes, self.capacity, self.memory_mb = processes, processes + max_queue, memory_mb
        self._pending = 0
        self._pool = self._new_pool()

    def _new_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=self.processes, mp_context=spawn_context(1),
            initializer=_converter_init, initargs=(os.getpid(), self.memory_mb))

    async def run(self, *args: Any) -> Any:
        """``tasks.convert_poses(*args)``; :class:`QueueFull` when saturated."""
        if self._pending >= self.capacity:
            raise QueueFull()
        self._pending += 1
        try:
            kind, body = args[0], args[1]
            # NPY and Arrow are parsed in C with the GIL released: a thread will do.
            if len(body) <= self.SMALL_BODY or kind not in self.IN_PYTHON:
                return await asyncio.to_thread(convert_poses, *args)
            try:
                return await asyncio.get_running_loop().run_in_executor(self._pool, convert_poses, *args)
            except MemoryError:  # the process's ceiling; what it allocated is freed with the task
                raise OverCeiling(self.memory_mb or 0.0, "pimech_service.tasks:convert_poses") from None
            except concurrent.futures.process.BrokenProcessPool:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                raise WorkerCrashed() from None
        finally:
            self._pending -= 1

    def stop(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
