"""pimech: principal axes of inertia, rotational symmetry and canonical pose labels.

>>> import pimech
>>> report = pimech.analyze("obj_000001.ply")          # doctest: +SKIP
>>> R_pa, t_pa = report.to_principal(R, t)             # doctest: +SKIP
"""

from .errors import FormatError, GeometryError, OptionError, PimechError, PoseError
from .geometry import Geometry
from .io import FORMATS, load
from .report import Report, analyze
from .tolerance import Tolerance, tol

__version__ = "0.1.0"

__all__ = [
    "FORMATS",
    "FormatError",
    "Geometry",
    "GeometryError",
    "OptionError",
    "PimechError",
    "PoseError",
    "Report",
    "Tolerance",
    "__version__",
    "analyze",
    "load",
    "tol",
]
