"""pimech: principal axes of inertia, rotational symmetry and canonical pose labels.

A thin facade: the names below are the public API; the modules behind them
hold one concern each (``io`` model loaders, ``poseio`` pose formats,
``mass`` models, ``frame``, ``symmetry``, ``labels``, ``canonical``,
``metrics``, ``bop``, ``store`` and ``cache``, ``preview``, ``datasets``).

>>> import pimech
>>> report = pimech.analyze("obj_000001.ply")          # doctest: +SKIP
>>> R_pa, t_pa = report.to_principal(R, t)             # doctest: +SKIP
"""

from .errors import BudgetError, FormatError, GeometryError, OptionError, PimechError, PimechWarning, PoseError
from .geometry import Geometry
from .io import FORMATS, load
from .labels import OPERATIONS, convert
from .mass import MASS_MODELS
from .options import AnalysisOptions
from .report import Report, analyze
from .symmetry import GROUP_TYPES, SymmetryGroup
from .thresholds import ALGORITHM_VERSION, Thresholds, thresholds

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
    "load",
    "thresholds",
]
