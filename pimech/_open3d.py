"""Open3D for geometry, without the web stack its Plotly drawing imports.

``import open3d`` imports ``open3d.visualization``, which imports
``draw_plotly`` and with it dash: 0.27 s of Open3D's 0.73 s import here (0.55
of 1.4 s on a busy machine), paid by every worker process, though pimech only
raycasts, samples and simplifies. Before Open3D's first import, :func:`load_open3d`
registers a stand-in for that one module: each of its functions loads the real
module on its first call, so ``open3d.visualization.draw_plotly`` still works
for whoever calls it. Where Open3D was imported before pimech, it is used as
it is.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable
from types import ModuleType
from typing import Any

#: The module of Open3D that imports dash, and the names its package takes from it.
PLOTLY_MODULE = "open3d.visualization.draw_plotly"


def load_open3d() -> Any:
    """The ``open3d`` module, its Plotly drawing loaded on first use (see the module's text)."""
    if "open3d" not in sys.modules and PLOTLY_MODULE not in sys.modules:
        sys.modules[PLOTLY_MODULE] = _StandIn(PLOTLY_MODULE)
    import open3d

    return open3d


class _StandIn(ModuleType):
    """A module whose every attribute is a function that, when called, loads the real module in
    the stand-in's place and calls the real function of that name."""

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if name.startswith("__"):
            raise AttributeError(name)

        def deferred(*args: Any, **kwargs: Any) -> Any:
            return getattr(_real(self), name)(*args, **kwargs)

        deferred.__name__ = deferred.__qualname__ = name
        return deferred


def _real(stand_in: ModuleType) -> ModuleType:
    """The real module of ``stand_in``'s name, loaded once from Open3D's own file, in its place."""
    if sys.modules.get(stand_in.__name__) is not stand_in:
        return sys.modules[stand_in.__name__]
    package = sys.modules[stand_in.__name__.rpartition(".")[0]]
    spec = importlib.machinery.PathFinder.find_spec(stand_in.__name__, package.__path__)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot find {stand_in.__name__}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[stand_in.__name__] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules[stand_in.__name__] = stand_in
        raise
    return module
