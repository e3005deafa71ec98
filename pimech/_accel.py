"""The compiled kernels (:mod:`pimech._kernels`), for work large enough to pay for them.

Loading numba and its cached kernels takes 0.7–1.1 s in a fresh process here
(numba's import, which loads SciPy's BLAS, then each kernel's cached code on
its first call), while a compiled conversion saves 0.8–1.3 µs per pose over
numpy's (1M poses: 56 against 853 ms to change frame, 138 against 1472 ms to
canonicalise). A process that may end soon (a CLI run, a script, one scene of
``bop convert``) must not pay that for less than it saves, so the kernels load
once this process has converted :data:`COMPILED_MIN_POSES` poses in all, in
batches of any size; until then numpy converts. A long-lived process (the
service, a notebook) calls :func:`preload` instead: the package's one
deliberate late import.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Poses converted in this process, in all, past which the kernels load: about where the
#: load (0.7–1.1 s) is paid back by what they save (0.8–1.3 µs per pose).
COMPILED_MIN_POSES = 1_000_000
#: Once loaded, batches from this size on run compiled: numpy's chain of calls costs tens of
#: microseconds per batch, a compiled call a few.
LOADED_MIN_POSES = 64

#: JSON pose text that ``bop convert``'s scenes must total for its workers to load the kernels.
#: A BOP record is about 300 bytes, so the kernels save 2.7–4.3 ms per MB of scenes, while
#: loading them costs a process 1–1.5 s: they pay from about 350–550 MB per worker. The
#: decision is on the whole run, so that every worker takes the same path whatever ``--jobs``
#: is, and a resumed run writes the bits an uninterrupted one does; 1 GiB pays at up to two jobs.
COMPILED_MIN_JSON_BYTES = 1 << 30

_loaded: list[ModuleType] = []
#: Poses this process has asked about while the kernels were not loaded (the GIL keeps it
#: close enough: one pose more or less changes nothing).
_seen = [0]


def _load() -> ModuleType | None:
    if not _loaded:
        _loaded.append(importlib.import_module("pimech._kernels"))
    return _loaded[0] if _loaded[0].AVAILABLE else None


def _count(poses: int) -> None:
    """Count ``poses`` to convert; load the kernels once the process's total pays for them."""
    if not _loaded:
        _seen[0] += poses
        if _seen[0] >= COMPILED_MIN_POSES:
            _load()


def kernels(poses: int) -> ModuleType | None:
    """The kernels module for a batch of ``poses``, or ``None`` (small batch, not yet paid
    for, or no numba)."""
    _count(poses)
    if poses < LOADED_MIN_POSES or not _loaded:
        return None
    return _load()


def expect_json(size: int) -> None:
    """Load the kernels now if this process is about to read ``size`` bytes of JSON poses,
    enough to pay for them."""
    if size >= COMPILED_MIN_JSON_BYTES:
        _load()


def preload() -> None:
    """Load the kernels now, for a long-lived process: every batch of
    :data:`LOADED_MIN_POSES` poses or more then runs compiled."""
    _load()
