"""The compiled kernels (:mod:`pimech._kernels`), for batches large enough to pay for them.

numba takes about a second to import and to load its cached kernels. A call on
a few poses (a CLI run, one annotation) must not pay that, so the kernels are
loaded here, on the first batch of :data:`COMPILED_MIN_POSES` poses or more:
the package's one deliberate late import. Below that size numpy is as fast.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Batches from this size on run compiled (numpy's per-call overhead no longer dominates).
COMPILED_MIN_POSES = 4096


def kernels(poses: int) -> ModuleType | None:
    """The kernels module for a batch of ``poses``, or ``None`` (small batch, or no numba)."""
    if poses < COMPILED_MIN_POSES:
        return None
    module = importlib.import_module("pimech._kernels")
    return module if module.AVAILABLE else None
