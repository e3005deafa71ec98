"""What an analysis worker imports before its first task: imported once by the fork server of
the local workers (:func:`pimech.process.worker_context`), and by a Dask worker started with
``--preload pimech.datasets.warm``.

The analysis task and what its first model loads on demand: Open3D (without its Plotly
drawing, :mod:`pimech._open3d`), SciPy's spatial queries, trimesh and the preview's
simplification. About 1.5 CPU-s in a fresh process here, which every worker paid for itself.
"""

from __future__ import annotations

import fast_simplification  # noqa: F401
import scipy.spatial  # noqa: F401
import trimesh  # noqa: F401

from .._open3d import load_open3d
from . import analysis_task  # noqa: F401

load_open3d()
