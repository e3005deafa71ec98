"""Process-wide set-up that an application owns: the CLI, the engines' workers and
the service's workers apply the same one."""

from __future__ import annotations

import ctypes
import gc
import logging
import multiprocessing
import os
import resource
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: How an application's C heap keeps the blocks that bodies, tables and answers take. By default
#: glibc maps each block over 128 KB to itself, raising that bound only to the size of the blocks
#: freed, and gives memory back as soon as 128 KB lie free at the top of the heap: every
#: request, scene or table of some megabytes then faults its pages in afresh (about 0.7 ms per
#: MB here; 6.2 ms to join a 9.6 MB body, 0.8 ms once its pages are kept). Blocks up to 64 MB
#: now come from the heap, which grows 64 MB at a time and keeps up to 256 MB free.
HEAP = {_M_MMAP_THRESHOLD: 64 << 20, _M_TOP_PAD: 64 << 20, _M_TRIM_THRESHOLD: 256 << 20}


def configure_process() -> None:
    """Process-wide settings that an application (this CLI, a service worker) owns.

    trimesh reports texture and material problems that are not the user's
    business here; numba should prefer OpenMP (libgomp, which Open3D needs
    too) over a TBB that some machines carry and numba finds too old; the
    C heap keeps the memory of large blocks (:data:`HEAP`).
    """
    logging.getLogger("trimesh").setLevel(logging.ERROR)
    os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")
    keep_heap()


def keep_heap() -> bool:
    """Apply :data:`HEAP` to glibc's malloc; ``False`` where the C library has no ``mallopt``
    (macOS) or refuses (musl's does nothing)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all([mallopt(parameter, value) == 1 for parameter, value in HEAP.items()])


#: What a service or a command keeps for its main process beside its workers (the interpreter with
#: Open3D, ~360 MB of data, and room for the tables it gathers), in MB.
MAIN_PROCESS_MB = 1024
#: The smallest memory ceiling a process is given: a warmed analysis worker holds ~360 MB of data.
MIN_CEILING_MB = 512


def machine_memory_mb() -> int:
    """This machine's memory in MB, or its control group's limit where that is lower (a container)."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                text = fh.read().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, int(text))
    return int(total // (1 << 20))


def default_ceiling_mb(processes: int, reserved_mb: float = MAIN_PROCESS_MB) -> int:
    """Each of ``processes`` workers' share of the machine's memory once ``reserved_mb`` is kept for the
    main process: ``(memory − reserved) / processes``, so that all of them together fit the machine."""
    return max(MIN_CEILING_MB, int((machine_memory_mb() - reserved_mb) / max(processes, 1)))


def limit_memory(megabytes: float | None) -> None:
    """Hold this process (and the processes it starts, which inherit it) to ``megabytes`` of memory,
    enforced by the operating system; ``None`` leaves the limit as it is.

    The limit is ``RLIMIT_DATA``: the process's heap and private writable mappings, which is what
    numpy's arrays, Open3D's buffers and the interpreter's objects take. An allocation past it fails
    (``MemoryError`` in Python, ``std::bad_alloc`` in C++), so the process can say so and go on, where
    a control group's limit would have the kernel kill it. ``RLIMIT_AS`` would count reservations
    never used (thread stacks, the allocator's arenas: a warmed worker maps 1.3 GB, of which it holds
    360 MB of data); a control group needs a delegated hierarchy, which a worker of an unprivileged
    service or container seldom has. Applications call this; the library never does.
    """
    if megabytes is None:
        return
    limit = int(megabytes * (1 << 20))
    _, hard = resource.getrlimit(resource.RLIMIT_DATA)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_DATA, (limit, hard))


def memory_limit_mb() -> float | None:
    """The memory ceiling this process runs under (:func:`limit_memory`), in MB, or ``None``."""
    soft, _ = resource.getrlimit(resource.RLIMIT_DATA)
    return None if soft == resource.RLIM_INFINITY else soft / (1 << 20)


class _CollectionPause:
    """How many threads hold the collector paused, and whether it ran before the first did."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.holders = 0
        self.was_enabled = False


_pause = _CollectionPause()


@contextmanager
def collection_paused() -> Iterator[None]:
    """The cyclic garbage collector paused while pose records are parsed, converted and written.

    A parsed JSON document is a tree: it holds no cycle to collect, and its
    hundreds of thousands of dicts and lists make every collection that the
    conversion's own allocations trigger walk all of them again (about 40 %
    of a 10,000-record scene's conversion). Reference counting still frees
    everything; a cycle made meanwhile waits for the next collection. Threads
    share the pause: the collector runs again when the last of them is done
    (unless it was off before the first).
    """
    with _pause.lock:
        if _pause.holders == 0:
            _pause.was_enabled = gc.isenabled()
            gc.disable()
        _pause.holders += 1
    try:
        yield
    finally:
        with _pause.lock:
            _pause.holders -= 1
            if _pause.holders == 0 and _pause.was_enabled:
                gc.enable()


#: The variables that size the thread pools of OpenMP (Open3D), BLAS and numba.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def limit_open3d(o3d: Any) -> None:
    """Bound Open3D's own thread pool (oneTBB, which no variable reaches) to ``OMP_NUM_THREADS``
    when that is set: in this package's workers (:func:`spawn_context`), in a Dask nanny's
    workers (which set it to 1) and wherever a user set it.

    Unbounded, each of two workers on two cores runs its raycasting on both and
    the machine is oversubscribed; one thread costs an analysis no more CPU
    time in all (13.8 s against 14.3–14.9 s for 24 models here).
    """
    try:
        threads = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:  # unset, or not one number (OpenMP also reads lists per nesting level)
        return
    if threads >= 1 and o3d.utility.get_max_threads() != threads:
        o3d.utility.set_max_threads(threads)


_SPAWN = multiprocessing.get_context("spawn")
#: Held while this process's environment carries a starting child's thread limits.
_ENVIRONMENT = threading.Lock()
#: Where the platform has it (not on Windows): see :func:`worker_context`.
_FORKSERVER = multiprocessing.get_context("forkserver") if "forkserver" in multiprocessing.get_all_start_methods() \
    else None


class _Limited:
    """A process whose interpreter starts with ``threads`` threads per pool (the limits are in the
    environment only while it starts)."""

    threads = 1

    def start(self) -> None:
        # One start at a time: two threads starting workers would each save the other's limits as
        # the user's, and leave them set in this process.
        with _ENVIRONMENT:
            saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
            os.environ.update({name: str(self.threads) for name in THREAD_VARIABLES if saved[name] is None})
            try:
                super().start()  # type: ignore[misc]
            finally:
                for name, value in saved.items():
                    if value is None:
                        os.environ.pop(name, None)


def _limited_context(base: Any, process_type: type) -> Any:
    """A context class of ``base``'s start method whose processes (``process_type``, a
    :class:`_Limited` one) start with the thread limits that the context was made with."""

    def __init__(self: Any, threads: int) -> None:
        type(base).__init__(self)
        self.threads = threads

    def make_process(self: Any, *args: Any, **kwargs: Any) -> Any:
        process = process_type(*args, **kwargs)
        process.threads = self.threads
        return process

    return type(f"Limited{type(base).__name__}", (type(base),), {"__init__": __init__, "Process": make_process})


class _LimitedProcess(_Limited, _SPAWN.Process):  # type: ignore[name-defined]
    """A spawned process with thread limits (see :func:`spawn_context`)."""


_LimitedContext = _limited_context(_SPAWN, _LimitedProcess)

if _FORKSERVER is not None:
    class _WarmProcess(_Limited, _FORKSERVER.Process):  # type: ignore[name-defined]
        """A process forked from the fork server, whose limits are those in the environment it
        started in (see :func:`worker_context`)."""

    _WarmContext = _limited_context(_FORKSERVER, _WarmProcess)


def worker_context(threads: int, preload: Sequence[str]) -> Any:
    """A context whose workers start warm: forked from one server process that imported
    ``preload`` once, so that N workers pay those imports (1.5 CPU-s for the analysis) once,
    not N times. Spawn (:func:`spawn_context`) where the platform has no fork server.

    Forking is safe here because of what the server is: a fresh interpreter that only imports.
    OpenMP, oneTBB and numba start their thread pools on first use, which never comes in it,
    and BLAS's pool is sized by the limits below, so a fork copies no lock that another thread
    holds. (Forking the caller instead would not be: it may run Open3D's pools, a progress bar's
    thread or a service's.) The server is one per process, started by the first worker that
    needs it: it keeps that worker's thread limits and imports for every later pool of this
    process, whose workers import what else their tasks need themselves.
    """
    if _FORKSERVER is None:
        return spawn_context(threads)
    context = _WarmContext(threads)
    context.set_forkserver_preload(list(preload))
    return context


def spawn_context(threads: int) -> Any:
    """A spawn context whose children start with ``threads`` threads per pool.

    One analysis keeps ~1.4 cores busy through Open3D, BLAS and numba, at no
    less CPU time in all than on one core; several workers each
    single-threaded (or ``cores / workers``) are what scales, Open3D's pool
    included (:func:`limit_open3d` reads the same variable). The limits must be in a child's environment
    before its interpreter starts (BLAS reads them as numpy loads), so they
    are set around each start only: this process's environment is left as it
    was, and limits the user set are kept.
    """
    return _LimitedContext(threads)
