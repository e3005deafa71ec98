"""pimech: principal axes of inertia, rotational symmetry and canonical pose labels.

A thin facade: the names below are the public API; the modules behind them
hold one concern each (``io`` model loaders, ``poseio`` pose formats,
``mass`` models, ``frame``, ``symmetry``, ``labels``, ``canonical``,
``metrics``, ``bop``, ``store`` and ``cache``, ``preview``, ``datasets``, ``evaluation``).

>>> import pimech
>>> report = pimech.analyze("obj_000001.ply")          # doctest: +SKIP
>>> R_pa, t_pa = report.to_principal(R, t)             # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Light modules, loaded at once; ``thresholds`` is also this facade's name for the thresholds object
# (the module of the same name would shadow it once imported).
from .errors import BudgetError, FormatError, GeometryError, OptionError, PimechError, PimechWarning, PoseError
from .thresholds import ALGORITHM_VERSION, Thresholds, thresholds

if TYPE_CHECKING:
    from .analysis import analyze
    from .evaluation import evaluate
    from .formats import FORMATS
    from .geometry import Geometry
    from .io import load
    from .labels import convert
    from .operations import OPERATIONS
    from .option_table import MASS_MODELS
    from .options import AnalysisOptions
    from .poseio import load_kernels
    from .report import Report
    from .symmetry import GROUP_TYPES, SymmetryGroup

#: Each public name and the module that defines it. The facade loads a module when one of its
#: names is first used (PEP 562), so ``import pimech.cli`` or ``import pimech.tokens`` does not
#: load Open3D, trimesh and scipy for a command that never analyses a model.
EXPORTS = {
    "Geometry": "geometry", "FORMATS": "formats", "load": "io", "OPERATIONS": "operations", "convert": "labels",
    "MASS_MODELS": "option_table", "AnalysisOptions": "options", "Report": "report", "analyze": "analysis",
    "GROUP_TYPES": "symmetry", "SymmetryGroup": "symmetry", "load_kernels": "poseio", "evaluate": "evaluation",
}


def __getattr__(name: str) -> Any:
    if name not in EXPORTS:
        raise AttributeError(f"module 'pimech' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{EXPORTS[name]}", __name__), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *EXPORTS])


__version__ = "0.2.0"

__all__ = [
    "ALGORITHM_VERSION",
    "FORMATS",
    "GROUP_TYPES",
    "MASS_MODELS",
    "OPERATIONS",
    "AnalysisOptions",
    "BudgetError",
    "FormatError",
    "Geometry",
    "GeometryError",
    "OptionError",
    "PimechError",
    "PimechWarning",
    "PoseError",
    "Report",
    "SymmetryGroup",
    "Thresholds",
    "__version__",
    "analyze",
    "convert",
    "evaluate",
    "load",
    "load_kernels",
    "thresholds",
]
