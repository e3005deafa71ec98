"""The compiled kernels (:mod:`pimech._kernels`), for batches large enough to pay for them.

numba takes about a second to import and to load its cached kernels. A call on
a few poses (a CLI run, one annotation) must not pay that, so the kernels are
loaded here, on the first batch of :data:`COMPILED_MIN_POSES` poses or more
(or when a caller :func:`expect` s as many in smaller batches): the package's
one deliberate late import. Until then numpy converts.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Batches from this size on load the kernels: past it the load (about 0.4 s over numpy's
#: import) is paid back within a few batches.
COMPILED_MIN_POSES = 4096
#: Once loaded, batches from this size on run compiled: numpy's chain of calls costs tens of
#: microseconds per batch, a compiled call a few.
LOADED_MIN_POSES = 64

_loaded: list[ModuleType] = []


def _load() -> ModuleType | None:
    if not _loaded:
        _loaded.append(importlib.import_module("pimech._kernels"))
    return _loaded[0] if _loaded[0].AVAILABLE else None


def kernels(poses: int) -> ModuleType | None:
    """The kernels module for a batch of ``poses``, or ``None`` (small batch, or no numba)."""
    if poses < LOADED_MIN_POSES or (poses < COMPILED_MIN_POSES and not _loaded):
        return None
    return _load()


def expect(poses: int) -> None:
    """Load the kernels now if ``poses`` poses are coming in batches of any size (a scene
    converted object by object), so that every batch of them runs compiled."""
    if poses >= COMPILED_MIN_POSES:
        _load()
